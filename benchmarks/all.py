"""Every speed figure of issue 36 in one run, each beside its baseline measured in this same process, written
as JSON as well (docs quote its output).

    python benchmarks/all.py [--out FIGURES.json] [--repeat N] [--quick]

| figure | baseline | from |
|---|---|---|
| six-axis closed-loop step, reference step | one `pinocchio.aba` call on the study's full robot | benchmarks/simulate.py |
| first run of a new six-axis study (compile included, an empty cache) | (a wall time) | benchmarks/simulate.py |
| energy-optimal path timing | TOPP-RA's time-optimal solve of the same path and grid | benchmarks/timing.py |
| batched scenarios, per scenario-step | one `pinocchio.aba` call | benchmarks/sweep.py |
| online twin, six axes, compute per 2 ms frame | the frame period | benchmarks/online.py |
| `optimise kr10_six_axis --vary trajectory` | (a wall time) | energyopt.optimise |
| `hardware,trajectory,sequence` on cell_sequencing | (a wall time) | energyopt.optimise |

Noisy figures (the ratios, the online frame) are the median of ``--repeat`` runs (default 3); the two
optimisations run once each (``--quick`` leaves them out: the rest takes about a minute).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))

import energyopt  # noqa: E402
import online as online_bench  # noqa: E402
import simulate as simulate_bench  # noqa: E402
import sweep as sweep_bench  # noqa: E402
import timing as timing_bench  # noqa: E402

SIX_AXIS = REPO / "studies" / "kr10_six_axis" / "study.toml"
REFERENCE = REPO / "studies" / "pick_and_place" / "study.toml"
CELL = REPO / "studies" / "cell_sequencing" / "codesign.toml"
#: issue 36's targets: (name, unit, target, goal); a figure is met when it is at most its target
TARGETS = {
    "trajectory_six_axis_wall_s": ("optimise kr10_six_axis --vary trajectory, wall", "s", 30.0, 15.0),
    "path_timing_over_toppra": ("energy-optimal path timing / TOPP-RA solve", "1", 5.0, 2.0),
    "six_axis_step_over_aba": ("six-axis closed-loop step / pinocchio.aba", "1", 4.0, 3.0),
    "reference_step_over_aba": ("reference step / pinocchio.aba", "1", 1.5, 1.2),
    "six_axis_first_run_s": ("first run of a new six-axis study (compile included), wall", "s", 3.0, 2.0),
    "batched_scenario_step_over_aba": ("batched scenarios, per scenario-step / pinocchio.aba", "1", 0.4, 0.3),
    "online_six_axis_median_percent": ("online twin, six axes, compute per 2 ms frame, median", "%", 5.0, 3.0),
    "online_six_axis_p99_percent": ("online twin, six axes, compute per 2 ms frame, p99", "%", 10.0, 6.0),
    "cell_hardware_trajectory_sequence_wall_s": ("hardware,trajectory,sequence on cell_sequencing, wall", "s", 30.0,
                                                 15.0),
}


#: a new process's first run of a study: load, build and compile the step into an empty cache, simulate (the
#: imports before the clock, as benchmarks/simulate.py times it)
FIRST_RUN = """import sys, time
import energyopt
t0 = time.perf_counter()
energyopt.simulate(energyopt.load_study(sys.argv[1]))
print(time.perf_counter() - t0)
"""


def first_run_s(study: Path) -> float:
    """The first run of ``study`` in a new process with an empty compile cache [s]."""
    with tempfile.TemporaryDirectory(prefix="energyopt-bench-cache-") as cache:
        out = subprocess.run([sys.executable, "-c", FIRST_RUN, str(study)], capture_output=True, text=True, check=True,
                             env={**os.environ, "ENERGYOPT_CACHE_DIR": cache})
    return float(out.stdout.split()[-1])


def simulation_figures(repeat: int) -> dict:
    """The steps over aba (median of ``repeat`` runs, each with its own aba) and the six-axis first run (a new
    process and an empty cache every time)."""
    six = [simulate_bench.measure(SIX_AXIS, keep_cache=True) for _ in range(repeat)]
    ref = [simulate_bench.measure(REFERENCE, keep_cache=True) for _ in range(repeat)]
    first = [first_run_s(SIX_AXIS) for _ in range(repeat)]
    study = energyopt.load_study(REFERENCE)
    batched = []
    for _ in range(repeat):
        aba = simulate_bench.aba_time(study.mechanics.full_model)
        batched.append(sweep_bench.step_cost(study, 64) / aba)
    return {"six_axis_step_over_aba": statistics.median(m["ratio"] for m in six),
            "six_axis_first_run_s": statistics.median(first),
            "reference_step_over_aba": statistics.median(m["ratio"] for m in ref),
            "batched_scenario_step_over_aba": statistics.median(batched),
            "_runs": {"six_axis": six, "reference": ref, "batched_over_aba": batched, "six_axis_first_run_s": first}}


def timing_figures(repeat: int) -> dict:
    """The energy-optimal path timing over TOPP-RA's solve, median of ``repeat`` runs (each best of 5)."""
    runs = [timing_bench.measure() for _ in range(repeat)]
    return {"path_timing_over_toppra": statistics.median(m["ratio"] for m in runs), "_runs": {"timing": runs}}


def online_figures(repeat: int) -> dict:
    """The six-axis twin's compute per frame over the frame period, median and p99 (median of ``repeat``)."""
    runs = [online_bench.frame_shares(SIX_AXIS, 2) for _ in range(repeat)]
    return {"online_six_axis_median_percent": statistics.median(r[3] for r in runs),
            "online_six_axis_p99_percent": statistics.median(r[4] for r in runs),
            "_runs": {"online": [{"frames": r[1], "median_percent": r[3], "p99_percent": r[4]} for r in runs]}}


def optimisation_figures() -> dict:
    """The two optimisations' wall times (one run each)."""
    out = {}
    for key, path, vary in (("trajectory_six_axis_wall_s", SIX_AXIS, "trajectory"),
                            ("cell_hardware_trajectory_sequence_wall_s", CELL, "hardware,trajectory,sequence")):
        study = energyopt.load_study(path)
        energyopt.simulate(study)                   # the step compiled before the clock starts
        t0 = time.perf_counter()
        result = energyopt.optimise(study, vary=vary)
        out[key] = time.perf_counter() - t0
        out.setdefault("_runs", {})[key] = {"saved_percent": result.savings.energy_percent}
    return out


def main() -> None:
    args = sys.argv[1:]
    repeat = int(args[args.index("--repeat") + 1]) if "--repeat" in args else 3
    out = Path(args[args.index("--out") + 1]) if "--out" in args else None
    figures: dict = {}
    for part in (simulation_figures(repeat), timing_figures(repeat), online_figures(repeat),
                 {} if "--quick" in args else optimisation_figures()):
        runs = part.pop("_runs", {})
        figures.update(part)
        figures.setdefault("runs", {}).update(runs)
    print(f"{'figure':<62}{'now':>10}  {'target':>8}  {'goal':>8}  met")
    for key, (label, unit, target, goal) in TARGETS.items():
        if key not in figures:
            continue
        value = figures[key]
        print(f"{label + ' [' + unit + ']':<62}{value:>10.2f}  {target:>8g}  {goal:>8g}  "
              f"{'yes' if value <= target else 'no'}")
    if out is not None:
        out.write_text(json.dumps({"figures": {k: v for k, v in figures.items() if k != "runs"},
                                   "targets": {k: {"label": t[0], "unit": t[1], "target": t[2], "goal": t[3]}
                                               for k, t in TARGETS.items()},
                                   "runs": figures["runs"]}, indent=2, default=float) + "\n")
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
