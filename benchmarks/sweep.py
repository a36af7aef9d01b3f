"""Speed of sweeps: batched simulation and the sweep's case rate.

    python benchmarks/sweep.py

1. Batched simulation (simulate.simulate_batch) on the reference study: wall time per scenario-step of the run
   alone (no planning, no results) divided by one ``pinocchio.aba`` call on the study's robot model, measured in
   this process: casadi's compiled step for 1 scenario, and the lane-parallel run (energyopt.sim.lanes) on one lane
   for 1 scenario (what simulate runs) and on blocks of four for 4, 16 and 64. Target of issue 11: batched <= 1
   per scenario-step; goal <= 0.3.
2. Whole cases per second of ``energyopt sweep`` (load, plan, simulate, summarise, write) on a 32-case
   capacitance sweep of the reference study, with 1 and with 2 local workers.
"""

from __future__ import annotations

import tempfile
import time
import timeit
from pathlib import Path

import numpy as np
import pinocchio as pin

import energyopt
from energyopt.sim.lanes import LANES
from energyopt.sim.setup import reference_channels, reference_for, reference_matrix, step_function, study_setup
from energyopt.sim.simulate import lane_runner, run_steps
from energyopt.sweeps import read_sweep, run_sweep

REPO = Path(__file__).resolve().parent.parent
STUDY = REPO / "studies" / "pick_and_place" / "study.toml"


def step_cost(study, scenarios: int, repeats: int = 3, casadi: bool = False) -> float:
    """Seconds per scenario-step of a run without planning or results: the lane-parallel run (energyopt.sim.lanes,
    layout conversions included) on one lane for a single scenario (what simulate runs) and on blocks of four for
    several; ``casadi``: casadi's compiled step chained by run_steps instead (simulate's path without the lanes)."""
    ref = reference_for(study)
    n_steps = int(round(ref.duration_s / study.simulation.step_s))
    params, pm, x0, xb0, pbm, membership = study_setup(study)
    sim = study.simulation
    if casadi:
        ref_matrix = reference_matrix(study, ref, n_steps)
        step = step_function(study)
        def run():
            run_steps(step, x0, xb0, ref_matrix, pm, pbm, membership, sim.substep_s, n_steps)
    else:
        runner = lane_runner(study, lanes=1 if scenarios == 1 else LANES)
        channels = reference_channels(study, ref, n_steps)
        def run():
            runner.simulate([x0] * scenarios, [xb0] * scenarios, [channels] * scenarios, [pm] * scenarios,
                            [pbm] * scenarios, membership, sim.substep_s, n_steps)
    run()                                           # builds the chained functions once
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return best / (n_steps * scenarios)


def main() -> None:
    study = energyopt.load_study(STUDY)
    energyopt.simulate(study)                       # compiled step loaded
    # one aba on the full robot model at a random state, as benchmarks/simulate.py measures it
    model = study.mechanics.full_model
    data = model.createData()
    rng = np.random.default_rng(0)
    q = pin.randomConfiguration(model) if np.all(np.isfinite(model.upperPositionLimit)) else pin.neutral(model)
    v, tau = rng.standard_normal(model.nv), rng.standard_normal(model.nv)
    aba = min(timeit.repeat(lambda: pin.aba(model, data, q, v, tau), number=20000, repeat=5)) / 20000
    cost = step_cost(study, 1, casadi=True)
    print(f"casadi's step, 1 scenario: {cost * 1e6:6.1f} us per scenario-step = {cost / aba:5.2f} aba")
    for scenarios in (1, 4, 16, 64):
        cost = step_cost(study, scenarios)
        print(f"lanes, {scenarios:2d} scenario(s):  {cost * 1e6:6.1f} us per scenario-step = {cost / aba:5.2f} aba "
              f"(aba {aba * 1e6:.2f} us; target <= 1, goal <= 0.3)")
    with tempfile.TemporaryDirectory() as tmp:
        sweep_file = Path(tmp) / "sweep.toml"
        sweep_file.write_text(f'[sweep]\nstudy = "{STUDY.as_posix()}"\n[[parameters]]\npath = "bus.extra_capacitance_f"\n'
                              'range = [0.0, 0.004]\ncount = 32\n')
        sweep = read_sweep(sweep_file)
        for workers in (1, 2):
            t0 = time.perf_counter()
            run_sweep(sweep, Path(tmp) / f"out{workers}", workers=workers)
            wall = time.perf_counter() - t0
            print(f"sweep, {workers} worker(s): {len(sweep['cases'])} cases in {wall:.1f} s = "
                  f"{len(sweep['cases']) / wall:.1f} cases/s")


if __name__ == "__main__":
    main()
