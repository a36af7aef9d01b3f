"""Compare the three DC-link layouts of this study for the same motion.

    python studies/dc_bus_sharing/compare.py [--out DIR]

Runs the layouts of VARIANTS, each changing one thing against the one before (sharing, capacitance, supply
type), and study.toml's own, prints a Markdown table and writes comparison.png (bus voltages, grid power) to
DIR (default: this folder).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import energyopt

HERE = Path(__file__).resolve().parent
#: each row changes one thing against the row before it; the last is the study's own layout
VARIANTS = (("separate", "separate links (one compact converter per axis): 780 µF, 15 W standby"),
            ("shared_equal", "+ sharing: one link, the same 780 µF and 15 W"),
            ("shared_capacitance", "+ capacitance: 1.33 mF"),
            ("regenerative", "+ supply type: regenerative 750 V (same 1.33 mF, 15 W)"),
            ("study", "study.toml: shared diode supply module, 1.33 mF, 10 W, 33 Ω chopper"))


def run():
    results = {}
    for key, label in VARIANTS:
        study = energyopt.load_study(HERE / f"{key}.toml")
        results[key] = (label, energyopt.simulate(study))
    return results


def table(results) -> str:
    rows = ["| layout | grid import [J] | grid export [J] | left in DC links [J] | cycle energy [J] | "
            "chopper [J] | reused braking [J] | peak supply current [A] | peak grid power [W] | drives [J] |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for label, result in results.values():
        s = result.summary()
        buses = s["buses"]
        imp = sum(b["grid_import_energy_j"] for b in buses.values())
        exp = sum(b["grid_export_energy_j"] for b in buses.values())
        cap = sum(b["capacitor_energy_change_j"] for b in buses.values())
        chop = sum(b["chopper_energy_j"] for b in buses.values())
        reused = sum(b["reused_recuperation_j"] for b in buses.values())
        # the grid sees the sum of the supplies' currents at each instant
        current = np.sum([bus.supply_current_a for bus in result.bus_series], axis=0)
        power = np.sum([bus.supply_power_w for bus in result.bus_series], axis=0)
        rows.append(f"| {label} | {imp:.1f} | {exp:.1f} | {cap:.1f} | {imp - exp - cap:.1f} | {chop:.1f} | "
                    f"{reused:.1f} | {np.max(current):.2f} | {np.max(power):.0f} | {s['total_energy_j']:.1f} |")
    return "\n".join(rows)


def figure(results, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    styles = ("-", "--", ":", "-.")
    for index, (label, result) in enumerate(results.values()):
        t = result.time_s
        color = f"C{index}"
        for k, bus in enumerate(result.bus_series):
            name = label if len(result.bus_series) == 1 else f"{label}: {bus.name}"
            axes[0].plot(t, bus.voltage_v, color=color, ls=styles[k % 3], label=name)
        axes[1].plot(t, np.sum([b.supply_power_w for b in result.bus_series], axis=0), color=color, label=label)
        axes[2].plot(t, np.sum([b.chopper_power_w for b in result.bus_series], axis=0), color=color, label=label)
    axes[0].axhline(820, color="k", ls="--", lw=0.8)
    axes[0].set_ylabel("DC-link voltage [V]")
    axes[1].set_ylabel("grid power [W]\n(> 0 drawn)")
    axes[2].set_ylabel("chopper power [W]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle("dc_bus_sharing: same motion, DC-link layouts changed one thing at a time")
    fig.tight_layout()
    path = out / "comparison.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(HERE))
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = run()
    print(table(results))
    print(f"wrote {figure(results, out)}")


if __name__ == "__main__":
    main()
