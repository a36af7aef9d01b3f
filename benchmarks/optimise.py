"""Speed of the limit optimiser.

    python benchmarks/optimise.py [N_CANDIDATES]

1. Fast tier: N (default 10 000) random candidate limit sets of the reference study, each planned
   (ruckig), decoded to the study's cycle time and evaluated (inverse dynamics, losses, DC link)
   in batches as the optimiser does. Prints candidates per second and the time for N
   (target of issue 5: 10 000 in <= 60 s on this 2-core machine), and the same figure relative
   to one closed-loop simulation of the baseline in the same process.
2. The wall time of a full ``optimise`` run on its defaults (40 generations).
4. ``--trajectory``: ``--vary trajectory`` on studies/kr10_six_axis, each move's problem size (moving axes,
   intervals), ipopt's iterations, status and solve time, and the whole run's wall time (issue 21: <= 3 min).
3. Sequencing (``--vary sequence``) on studies/cell_sequencing: offset candidates per second of its fast tier
   (shifted DC power profiles and the periodic link model), in the optimiser's chunks, and relative to one
   closed-loop periodic simulation of the cell in the same process; the wall time of ``--vary sequence
   --objective peak-current``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import energyopt
from energyopt.sim.fast import FastEvaluator, study_limits
from energyopt.optimisers.core import cycle_energy, peak_supply_current
from energyopt.optimisers.limits import SearchSpace, _Problem, optimise
from energyopt.optimisers.sequence import OffsetEvaluator, optimise_sequence

REPO = Path(__file__).resolve().parent.parent


def trajectory() -> None:
    study = energyopt.load_study(REPO / "studies" / "kr10_six_axis" / "study.toml")
    t0 = time.perf_counter()
    result = energyopt.optimise(study, vary="trajectory")
    wall = time.perf_counter() - t0
    for m in result.stats.trajectory:
        axes = len(study.moves[m["move"]].targets)
        if "iterations" in m:
            print(f"move {m['move']}: {axes} axes, {m['intervals']} intervals, ipopt {m['status']} after "
                  f"{m['iterations']} iterations, {m['solve_s']:.1f} s (budget {m['budget_s']:.3f} s)")
        else:
            print(f"move {m['move']}: {axes} axes, {m['status']}: kept its {m['kept']}")
    s = result.savings
    print(f"optimise --vary trajectory ({study.name}): {wall:.1f} s wall time, chosen {result.stats.chosen}, "
          f"saving {s.energy_percent:.1f} % energy (target: <= 180 s)")


def main() -> None:
    if "--trajectory" in sys.argv:
        trajectory()
        return
    count = int(sys.argv[1]) if len(sys.argv) > 1 else 10_000
    study = energyopt.load_study(REPO / "studies" / "pick_and_place" / "study.toml")
    baseline = energyopt.simulate(study)
    t0 = time.perf_counter()
    energyopt.simulate(study)
    closed_loop_s = time.perf_counter() - t0
    space = SearchSpace(study)
    evaluator = FastEvaluator(study)
    cycle = baseline.duration_s - study.simulation.start_delay_s
    problem = _Problem(study, space, evaluator, cycle, "energy", 0.0,
                       (cycle_energy(baseline.summary()), peak_supply_current(baseline)))
    rng = np.random.default_rng(0)
    X = rng.random((space.dim, count))
    problem(X[:, :50])                               # warm-up (compiled inverse dynamics)
    t0 = time.perf_counter()
    batch = 112                                      # the optimiser's population size
    for k in range(0, count, batch):
        problem(X[:, k:k + batch])
    fast_s = time.perf_counter() - t0
    per = fast_s / count
    print(f"fast tier: {count} candidates of {study.name} in {fast_s:.1f} s = {count / fast_s:.0f} candidates/s "
          f"(target: 10 000 in <= 60 s)")
    print(f"           one candidate = {per * 1e3:.2f} ms = {per / closed_loop_s:.3f} closed-loop simulations "
          f"({closed_loop_s * 1e3:.1f} ms each)")
    fitted = sum(1 for r in problem.records[50:] if np.isfinite(r[2]))
    print(f"           {fitted} of {count} met the cycle time and were evaluated in full (the others are rejected "
          f"after planning); per fully evaluated candidate at most {fast_s / max(fitted, 1) * 1e3:.2f} ms")
    # the same number of candidates that all meet the cycle time: the baseline's neighbourhood
    x0 = space.encode(tuple(study_limits(study)))
    near = np.clip(x0[:, None] + 0.03 * rng.standard_normal((space.dim, 2000)), 0, 1)
    t0 = time.perf_counter()
    for k in range(0, near.shape[1], batch):
        problem(near[:, k:k + batch])
    near_s = time.perf_counter() - t0
    print(f"           2000 candidates near the baseline (all evaluated in full): {2000 / near_s:.0f} candidates/s")
    t0 = time.perf_counter()
    result = optimise(study)
    wall = time.perf_counter() - t0
    s = result.savings
    print(f"optimise (defaults: population {result.stats.population}, {result.stats.generations} generations, "
          f"{result.stats.candidates_evaluated} candidates): {wall:.1f} s wall time; "
          f"saving {s.energy_percent:.1f} % energy, {s.peak_supply_current_percent:.1f} % peak supply current")
    sequencing()


def sequencing() -> None:
    study = energyopt.load_study(REPO / "studies" / "cell_sequencing" / "study.toml")
    baseline = energyopt.simulate(study)
    t0 = time.perf_counter()
    energyopt.simulate(study)
    closed_loop_s = time.perf_counter() - t0
    fast = OffsetEvaluator(study, baseline, "peak-current")
    rng = np.random.default_rng(0)
    count = 20_000
    starts = np.column_stack([np.full(count, fast.base_starts[0]),
                              rng.integers(0, fast.grid_points, (count, len(study.sequences) - 1)) * fast.bus])
    fast.evaluate(starts[:64])                       # warm-up
    t0 = time.perf_counter()
    fast.evaluate(starts)
    fast_s = time.perf_counter() - t0
    print(f"sequencing fast tier ({study.name}, {len(study.sequences)} sequences, {fast.grid_points} offsets each on "
          f"the bus grid): {count / fast_s:.0f} offset candidates/s; one candidate = "
          f"{fast_s / count / closed_loop_s:.2e} closed-loop cycles ({closed_loop_s * 1e3:.0f} ms each)")
    t0 = time.perf_counter()
    result = optimise_sequence(study, objective="peak-current")
    s = result.savings
    print(f"optimise --vary sequence --objective peak-current: {time.perf_counter() - t0:.1f} s wall time, "
          f"{result.stats.fast_tier_candidates} fast-tier candidates; peak supply current "
          f"{s.peak_supply_current_percent:.1f} % lower, energy {s.energy_percent:.1f} % less")


if __name__ == "__main__":
    main()
