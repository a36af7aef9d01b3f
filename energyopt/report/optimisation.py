"""Optimisation report: before/after plots, the Pareto front and a Markdown summary."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..optimisers.core import MOTION_BLOCK_UNITS, RESULT_WRITERS, cycle_energy
from .decisions import decision_tables
from .standby import SCHEDULE_UNITS, schedule_csv
from .plots import pyplot


def _save(fig, path: Path) -> Path:
    """Lay out, write at 110 dpi, close."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    pyplot().close(fig)
    return path


def _before_after(result, out_dir: Path) -> Path:
    plt = pyplot()
    base, opt = result.baseline, result.optimised
    names = base.axis_names
    fig, axes = plt.subplots(4, 1, figsize=(9.5, 10), sharex=True)
    for k, name in enumerate(names):
        color = f"C{k}"
        axes[0].plot(base.time_s, np.rad2deg(base.position[:, k]), color=color, ls="--", lw=1, label=f"{name} baseline")
        axes[0].plot(opt.time_s, np.rad2deg(opt.position[:, k]), color=color, label=f"{name} optimised")
        axes[1].plot(base.time_s, base.current_a[:, k], color=color, ls="--", lw=1)
        axes[1].plot(opt.time_s, opt.current_a[:, k], color=color, label=name)
    for r, ls, label in ((base, "--", "baseline"), (opt, "-", "optimised")):
        grid = np.sum([b.supply_power_w for b in r.bus_series], axis=0)
        energy = np.cumsum(grid) * r.step_s
        axes[2].plot(r.time_s, grid, color="k", ls=ls, lw=1, label=label)
        axes[3].plot(r.time_s, energy, color="k", ls=ls, lw=1, label=label)
    axes[0].set_ylabel("position [deg]")
    axes[1].set_ylabel("current [A rms]")
    axes[2].set_ylabel("grid power [W]")
    axes[3].set_ylabel("grid energy [J]")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    s = result.savings
    fig.suptitle(f"{result.study.name}: baseline (dashed) vs optimised — {s.energy_percent:.1f} % less cycle energy, "
                 f"{s.peak_supply_current_percent:.1f} % lower peak supply current")
    return _save(fig, out_dir / "before_after.png")


def _pareto(result, out_dir: Path) -> Path | None:
    if not result.pareto:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 5))
    third, label = (("hardware_price", f"hardware price [{result.study.economics.currency}]")
                    if "hardware_price" in result.pareto[0] else ("cycle_time_s", "cycle time [s]"))
    pts = np.array([[p["cycle_energy_j"], p["peak_supply_current_a"], p[third]] for p in result.pareto])
    sc = ax.scatter(pts[:, 0], pts[:, 1], c=pts[:, 2], cmap="viridis", s=40, label="front (closed loop)")
    fig.colorbar(sc, ax=ax, label=label)
    opt = result.to_dict()
    ax.scatter([opt["baseline"]["cycle_energy_j"]], [opt["baseline"]["peak_supply_current_a"]], marker="x", c="r",
               s=80, label="baseline")
    ax.set_xlabel("cycle grid energy [J]")
    ax.set_ylabel("peak supply current [A]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{result.study.name}: energy vs peak supply current vs {label.split(' [')[0]}")
    return _save(fig, out_dir / "pareto.png")


def _trajectories(result, out_dir: Path) -> Path:
    """Joint paths (position over time and, with two or more moving axes, in joint space) and motor
    torques of the baseline (dashed) and the optimum."""
    plt = pyplot()
    base, opt = result.baseline, result.optimised
    names = base.axis_names
    moving = [k for k in range(len(names)) if np.ptp(base.position[:, k]) > 1e-6 or np.ptp(opt.position[:, k]) > 1e-6]
    fig, (ax_q, ax_path, ax_tau) = plt.subplots(3, 1, figsize=(9.5, 11))
    for k in moving:
        for r, ls, label in ((base, "--", "baseline"), (opt, "-", "optimised")):
            ax_q.plot(r.time_s, np.rad2deg(r.position[:, k]), color=f"C{k}", ls=ls, lw=1, label=f"{names[k]} {label}")
            ax_tau.plot(r.time_s, r.torque_nm[:, k], color=f"C{k}", ls=ls, lw=1, label=f"{names[k]} {label}")
    if len(moving) >= 2:
        a, b = moving[:2]
        for r, ls, label in ((base, "--", "baseline"), (opt, "-", "optimised")):
            ax_path.plot(np.rad2deg(r.position[:, a]), np.rad2deg(r.position[:, b]), color="k", ls=ls, lw=1, label=label)
        ax_path.set(xlabel=f"{names[a]} [deg]", ylabel=f"{names[b]} [deg]", title="path in joint space")
    else:
        ax_path.set_visible(False)
    ax_q.set(ylabel="position [deg]", xlabel="time [s]", title="joint positions")
    ax_tau.set(ylabel="motor torque [N m]", xlabel="time [s]", title="motor torques")
    for ax in (ax_q, ax_path, ax_tau):
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="best")
    return _save(fig, out_dir / "trajectories.png")


def _gantt(result, out_dir: Path) -> Path:
    """The moves of every sequence over the cycle (bars) above the link's power: motoring and braking of
    the drives, what braking the others reused, and the chopper; baseline and optimum side by side."""
    plt = pyplot()
    study = result.study
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True, gridspec_kw={"height_ratios": [1, 1.4]})
    for col, (r, label) in enumerate(((result.baseline, "baseline"), (result.optimised, "optimised"))):
        ax_g, ax_p = axes[0, col], axes[1, col]
        T = r.duration_s
        for row, seq in enumerate(study.sequences):
            for k, name in zip(seq.moves, seq.names):
                t0, t1 = r.move_starts_s[k], r.move_ends_s[k]
                spans = [(t0, min(t1, T) - t0)] + ([(0.0, t1 - T)] if t1 > T else [])   # wraps into the next cycle
                ax_g.broken_barh(spans, (row - 0.4, 0.8), color=f"C{row}", alpha=0.8)
                ax_g.text(t0 + 0.01, row, name, va="center", fontsize=7, color="white")
        ax_g.set_yticks(range(len(study.sequences)), [seq.name for seq in study.sequences])
        ax_g.set_title(f"{label}: {cycle_energy_of(r):.1f} J a cycle, peak supply current "
                       f"{max(float(np.max(np.abs(b.supply_current_a))) for b in r.bus_series):.2f} A")
        p = r.power_w.sum(axis=1)
        motoring = np.clip(r.power_w, 0, None).sum(axis=1)
        braking = np.clip(-r.power_w, 0, None).sum(axis=1)
        ax_p.fill_between(r.time_s, motoring, color="tab:red", alpha=0.35, lw=0, label="drives motoring")
        ax_p.fill_between(r.time_s, -braking, color="tab:blue", alpha=0.35, lw=0, label="drives braking")
        ax_p.plot(r.time_s, np.minimum(motoring, braking), color="tab:green", lw=1, label="braking reused")
        ax_p.plot(r.time_s, np.sum([b.chopper_power_w for b in r.bus_series], axis=0), color="k", lw=1, label="chopper")
        ax_p.plot(r.time_s, p, color="tab:purple", lw=0.8, label="net")
        ax_p.set(xlabel="time in the cycle [s]", ylabel="power [W]")
        ax_p.grid(alpha=0.3)
        ax_p.legend(fontsize=7, loc="upper right")
    return _save(fig, out_dir / "sequence.png")


def cycle_energy_of(result) -> float:
    """A result's cycle energy [J] (sim.result.cycle_energy of its summary)."""
    return cycle_energy(result.summary())


def _markdown(table: dict) -> list[str]:
    return ["", f"## {table['title']}", "", "| " + " | ".join(table["columns"]) + " |",
            "|" + "---|" * len(table["columns"])] + ["| " + " | ".join(map(str, row)) + " |" for row in table["rows"]]


def write_report(result, out_dir: Path) -> list[Path]:
    """report.md and the figures of an optimisation result; returns the files. What it holds besides the
    headline and the decision tables is the kind's to say (result.report.sections, core.Report)."""
    out_dir = Path(out_dir)
    sections = result.report.sections
    figures = [_before_after(result, out_dir)]
    if result.study.sequences:
        figures.append(_gantt(result, out_dir))
    if "trajectory_moves" in sections:
        figures.append(_trajectories(result, out_dir))
    pareto = _pareto(result, out_dir)
    if pareto:
        figures.append(pareto)
    d = result.to_dict()
    lines = _headline(result, d)
    for table in decision_tables(result):
        lines += _markdown(table)
    for section in sections:
        lines += SECTIONS[section](result, d, d["solver"])
    lines += [f"![{f.stem}]({f.name})" for f in figures]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return figures + [path]


def _headline(result, d: dict) -> list[str]:
    """The report's title, objective and the baseline-against-optimum table."""
    s = d["savings"]
    return [f"# {result.report.title}: {result.study.name}", "",
            f"Objective **{result.objective}**" + (f" (weight {result.weight:g})" if result.objective == "weighted" else "")
            + f", cycle time {result.cycle_time_s:.3f} s. All numbers are closed-loop simulations.", "",
            "| | baseline | optimised | saving |", "|---|---|---|---|",
            f"| cycle grid energy [J] | {d['baseline']['cycle_energy_j']:.2f} | {d['optimised']['cycle_energy_j']:.2f} | "
            f"{s['energy_j']:.2f} J ({s['energy_percent']:.1f} %) |",
            f"| peak supply current [A] | {d['baseline']['peak_supply_current_a']:.3f} | "
            f"{d['optimised']['peak_supply_current_a']:.3f} | {s['peak_supply_current_percent']:.1f} % |",
            f"| drives' net energy [J] | {d['baseline']['total_energy_j']:.2f} | {d['optimised']['total_energy_j']:.2f} | |"]


def _method(result, d: dict, st: dict) -> list[str]:
    """The method and the wall time."""
    return ["", f"{st.get('method', '')}; wall time {st.get('wall_time_s', float('nan')):.1f} s.", ""]


def _trajectory_moves(result, d: dict, st: dict) -> list[str]:
    """Per move: its budget, its trajectory's solve and its predicted and closed-loop energy."""
    lines = ["", "## Moves", "", f"Chosen in closed loop: **{st['chosen']}**.", "",
             "| move | present [s] | budget [s] | motion [s] | ipopt | iterations | solve [s] | predicted [J] | "
             "closed loop [J] |", "|---|---|---|---|---|---|---|---|---|"]
    return lines + [f"| {m['move']} | {m['present_duration_s']:.3f} | {m['budget_s']:.3f} | {m['motion_s']:.3f} | "
                    f"{m['status']} | {m['iterations']} | {m['solve_s']:.2f} | {m['predicted_energy_j']:.2f} | "
                    f"{m['closed_loop_energy_j']:.2f} |" if "motion_s" in m else
                    f"| {m['move']} | {m['present_duration_s']:.3f} | {m['budget_s']:.3f} | - | {m['status']} | - | - | "
                    f"- | kept its {m['kept']} |" for m in st["trajectory"]]


def _path_moves(result, d: dict, st: dict) -> list[str]:
    """Per path move: its present timing, its budget and the dwell after it."""
    lines = ["", "## Path moves", "", f"Chosen in closed loop: **{st['chosen']}**.", "",
             "| move | present timing [s] | budget [s] | dwell after [s] |", "|---|---|---|---|"]
    return lines + [f"| {m['move']} | {m['present_duration_s']:.3f} | {m['duration_s']:.3f} | {m['dwell_s']:.3f} |"
                    for m in st["path_moves"]]


def _candidates(result, d: dict, st: dict) -> list[str]:
    """The closed loop's candidates and the method."""
    lines = ["", "| candidate | cycle grid energy [J] | peak supply current [A] |", "|---|---|---|"]
    lines += [f"| {name} | {c['cycle_energy_j']:.2f} | {c['peak_supply_current_a']:.3f} |"
              for name, c in st["candidates"].items()]
    return lines + ["", f"{st['method']}; wall time {st['wall_time_s']:.1f} s.", ""]


def _sequences(result, d: dict, st: dict) -> list[str]:
    """Each sequence's start and order, the closed loop's candidates and motions, the fast tier's figures."""
    seq = st["sequence"]
    lines = ["", "## Sequences", "", f"Chosen in closed loop: **{st['chosen']}**.", "",
             "| sequence | first move at [s] (was) | moves in order |", "|---|---|---|"]
    lines += [f"| {name} | {t:.3f} ({seq['baseline_offsets_s'][name]:.3f}) | {', '.join(seq['order'][name])} |"
              for name, t in seq["offsets_s"].items()]
    lines += ["", "| candidate | cycle grid energy [J] | peak supply current [A] | chopper [J] |", "|---|---|---|---|"]
    lines += [f"| {name} | {c['cycle_energy_j']:.2f} | {c['peak_supply_current_a']:.3f} | {c['chopper_energy_j']:.2f} |"
              for name, c in st["candidates"].items()]
    if "motions" in st:
        lines += ["", f"Motion chosen in closed loop: **{st['chosen_motion']}**.", "",
                  "| motion (each sequenced) | cycle grid energy [J] | peak supply current [A] | chopper [J] |",
                  "|---|---|---|---|"]
        lines += [f"| {name} | {m['cycle_energy_j']:.2f} | {m['peak_supply_current_a']:.3f} | "
                  f"{m['chopper_energy_j']:.2f} |" if "cycle_energy_j" in m else f"| {name} | {m['refused']} | | |"
                  for name, m in st["motions"].items()]
    if "speed_factors" in st:
        lines += ["", "Speed of each sequence (its v, a, j limits times k, k², k³): "
                  + ", ".join(f"{name} {k:g}" for name, k in st["speed_factors"].items()) + "."]
    return lines + ["", f"{st['method']}; {st['fast_tier_candidates']} fast-tier candidates in "
                    f"{st['fast_tier_seconds']:.2f} s ({st['candidates_per_second']:.0f} per second); wall time "
                    f"{st['wall_time_s']:.1f} s.", ""]


def _limits(result, d: dict, st: dict) -> list[str]:
    """The deployable limits against the study's, the solver's figures and the Pareto front."""
    lines = ["", "## Limits (deployable parameter set)", "",
             "| move | axis | v [rad/s] (was) | a [rad/s²] (was) | j [rad/s³] (was) | dwell after [s] (was) |",
             "|---|---|---|---|---|---|"]
    for new, old in zip(d["limits"], d["baseline_limits"]):
        for axis, lim in new["axes"].items():
            o = old["axes"][axis]
            lines.append(f"| {new['move']} | {axis} | {lim['max_velocity_rad_s']:.3f} ({o['max_velocity_rad_s']:.3f}) | "
                         f"{lim['max_acceleration_rad_s2']:.3f} ({o['max_acceleration_rad_s2']:.3f}) | "
                         f"{lim['max_jerk_rad_s3']:.2f} ({o['max_jerk_rad_s3']:.2f}) | "
                         f"{new['dwell_s']:.3f} ({old['dwell_s']:.3f}) |")
    lines += ["", "## Solver", "",
              f"{st['method']}, seed {st['seed']}, population {st['population']}, {st['generations']} generations, "
              f"{st['candidates_evaluated']} candidates in the fast tier ({st['fast_tier_seconds']:.1f} s), "
              f"{st['closed_loop_candidates']} re-simulated in closed loop; wall time {st['wall_time_s']:.1f} s.", ""]
    if result.pareto:
        lines += ["## Pareto front (closed loop)", "", "| cycle time [s] | cycle energy [J] | peak supply current [A] |",
                  "|---|---|---|"]
        lines += [f"| {p['cycle_time_s']:.3f} | {p['cycle_energy_j']:.2f} | {p['peak_supply_current_a']:.3f} |"
                  for p in result.pareto]
        lines.append("")
    return lines


def _standby(result, d: dict, st: dict) -> list[str]:
    """The modes chosen and how the 24 V side is counted (the tables come with the decision tables)."""
    chosen = st.get("standby", {}).get("axes", {})
    modes = "; ".join(f"{axis}: {', '.join(m)}" for axis, m in chosen.items()) or "every axis holds in every dwell"
    return ["", "## Power-saving modes", "", f"Chosen per axis and dwell: {modes}. The cycle grid energy counts the "
            "brake coils from the mains through the 24 V supply; the drives' electronics are reported beside it "
            "(docs/standby.md).", ""]


#: the report sections a kind may name (core.Report.sections), each rendered from the result's statistics
SECTIONS = {"method": _method, "trajectory_moves": _trajectory_moves, "path_moves": _path_moves,
            "candidates": _candidates, "sequences": _sequences, "limits": _limits, "standby": _standby}


def write_result(result, out_dir: Path, html: bool = True) -> list[Path]:
    """Every file of an optimisation result (docs/optimise.md): optimisation.json, optimised_study.toml (and the
    setpoint files it names), motion_blocks.csv/.json, report.md with its figures and, with ``html``,
    report.html. The optimisers return results; this is where they become files."""
    import tomli_w

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    path = out_dir / "optimisation.json"
    path.write_text(json.dumps(result.to_dict(), indent=2) + "\n")
    written.append(path)
    path = out_dir / "optimised_study.toml"
    path.write_text("# Written by energyopt optimise: the optimum as a study; `energyopt simulate` runs it unchanged.\n"
                    + tomli_w.dumps(result.optimised_document))
    written.append(path)
    for name, text in result.extra_files.items():
        path = out_dir / name
        path.write_text(text)
        written.append(path)
    blocks = result.motion_blocks()
    if blocks:
        path = out_dir / "motion_blocks.csv"
        columns = list(blocks[0])
        path.write_text(",".join(columns) + "\n" + "".join(
            ",".join(repr(b[c]) if isinstance(b[c], float) else str(b[c]) for c in columns) + "\n" for b in blocks))
        written.append(path)
        path = out_dir / "motion_blocks.json"
        path.write_text(json.dumps({"units": MOTION_BLOCK_UNITS, "blocks": blocks}, indent=2) + "\n")
        written.append(path)
    if "schedule" in result.stats:
        path = out_dir / "standby_schedule.csv"
        path.write_text(schedule_csv(result.stats["schedule"]))
        written.append(path)
        path = out_dir / "standby_schedule.json"
        path.write_text(json.dumps({"units": SCHEDULE_UNITS, "rests": result.stats["schedule"]}, indent=2) + "\n")
        written.append(path)
    written.extend(write_report(result, out_dir))
    if html:
        from .html import optimisation_page, write_report as write_html
        written.append(write_html(optimisation_page(result, blocks), out_dir))
    return written


RESULT_WRITERS["optimisation"] = write_result     # OptimisationResult.save writes through this
