"""PNG plots of a simulation (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def pyplot():
    """matplotlib.pyplot on the Agg backend (no screen needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _mark_moves(ax, result):
    for t0, t1 in zip(result.move_starts_s, result.move_ends_s):
        ax.axvspan(t0, t1, color="0.92", zorder=0)


def plot_result(result, out_dir: Path) -> list[Path]:
    """Overview (position, torque, energy per axis, like the seed's Fig. 3), current detail and power."""
    plt = pyplot()
    out_dir = Path(out_dir)
    t = result.time_s
    n = len(result.axis_names)
    written = []

    fig, axes = plt.subplots(3, n, figsize=(4.2 * n, 7.5), sharex=True, squeeze=False)
    for k, name in enumerate(result.axis_names):
        a0, a1, a2 = axes[0, k], axes[1, k], axes[2, k]
        for ax in (a0, a1, a2):
            _mark_moves(ax, result)
            ax.grid(alpha=0.3)
        a0.plot(t, np.rad2deg(result.position_command[:, k]), "--", color="0.4", label="command")
        a0.plot(t, np.rad2deg(result.position[:, k]), color="C0", label="actual")
        a0.set_title(name)
        a0.set_ylabel("position [deg]")
        a0.legend(loc="best", fontsize=8)
        a1.plot(t, result.torque_nm[:, k], color="C1")
        a1.set_ylabel("motor torque [N m]")
        e = result.energies
        a2.plot(t, result.energy_j[:, k], color="C2", label="net DC energy (drive model)")
        a2.plot(t, e["consumed_energy_j"][:, k], ":", color="C3", label="consumed")
        a2.plot(t, -e["recovered_energy_j"][:, k], ":", color="C4", label="- recovered")
        user = (e["mechanical_energy_j"] + e["friction_loss_j"] + e["iron_loss_j"] + e["gear_loss_j"]
                + e["copper_loss_j"])[:, k]
        a2.plot(t, user, "--", color="0.3", label="user model (w tau + I^2 R)")
        a2.set_ylabel("energy [J]")
        a2.set_xlabel("time [s]")
        a2.legend(loc="best", fontsize=7)
    fig.suptitle(f"{result.study_name}: position, torque and energy per axis (moves shaded)")
    fig.tight_layout()
    path = out_dir / "overview.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    for k, name in enumerate(result.axis_names):
        axes[0].plot(t, result.current_a[:, k], label=name)
        axes[1].plot(t, result.power_w[:, k], label=name)
        axes[2].plot(t, np.rad2deg(result.following_error[:, k]), label=name)
    axes[0].set_ylabel("q current [A rms]")
    axes[1].set_ylabel("DC-side power [W]\n(> 0 drawn)")
    axes[2].set_ylabel("following error [deg]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        _mark_moves(ax, result)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(f"{result.study_name}: current, DC-side power and following error")
    fig.tight_layout()
    path = out_dir / "current_power.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    for bus in result.bus_series:
        written.append(plot_bus(result, bus, out_dir))
    return written


def plot_bus(result, bus, out_dir: Path) -> Path:
    """DC link: voltage with chopper thresholds, supply and chopper power, stacked per-axis power."""
    plt = pyplot()
    t = result.time_s
    fig, axes = plt.subplots(4, 1, figsize=(9, 9.5), sharex=True)
    axes[0].plot(t, bus.voltage_v, color="C0", label="DC-link voltage")
    if bus.chopper_on_v is not None:
        axes[0].axhline(bus.chopper_on_v, color="C3", ls="--", lw=1, label="chopper on")
        axes[0].axhline(bus.chopper_off_v, color="C3", ls=":", lw=1, label="chopper off")
    axes[0].set_ylabel("voltage [V]")
    axes[1].plot(t, bus.supply_power_w, color="C2")
    axes[1].set_ylabel(f"supply power [W]\n({bus.supply}; > 0 from grid)")
    axes[2].plot(t, bus.chopper_power_w, color="C3")
    axes[2].set_ylabel("chopper power [W]")
    names = [a for a in result.axis_names if a in bus.axes]
    idx = [result.axis_names.index(a) for a in names]
    power = result.power_w[:, idx]
    axes[3].stackplot(t, *np.clip(power, 0, None).T, labels=[f"{a} drawn" for a in names], alpha=0.8)
    axes[3].stackplot(t, *np.clip(power, None, 0).T, labels=[f"{a} braking" for a in names], alpha=0.5)
    axes[3].plot(t, power.sum(axis=1), color="k", lw=1, label="net")
    axes[3].set_ylabel("drive DC power [W]")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        _mark_moves(ax, result)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=7)
    fig.suptitle(f"{result.study_name}: DC link '{bus.name}' ({', '.join(names)})")
    fig.tight_layout()
    path = Path(out_dir) / f"bus_{bus.name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
