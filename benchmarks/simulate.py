"""Speed of the closed-loop simulator, as a ratio to one pinocchio ABA call (same process).

    python benchmarks/simulate.py [STUDY]

Prints the wall time per simulated step of the study (default: the reference pick-and-place
study), the time of one ``pinocchio.aba`` call on the study's full robot model (all joints,
payload included), and their ratio. Both are the best of several repeats, after a warm-up
that compiles the step. Target of issue 2: ratio <= 10; goal: <= 3.
"""

from __future__ import annotations

import sys
import time
import timeit
from pathlib import Path

import numpy as np
import pinocchio as pin

import energyopt

REPO = Path(__file__).resolve().parent.parent


def main() -> None:
    study_path = Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "studies" / "pick_and_place" / "study.toml"
    study = energyopt.load_study(study_path)
    t0 = time.perf_counter()
    result = energyopt.simulate(study)           # warm-up: builds (or loads) the compiled step
    warm = time.perf_counter() - t0
    steps = len(result.time_s) - 1
    repeats = 7
    sim_times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        energyopt.simulate(study)
        sim_times.append(time.perf_counter() - t0)
    per_step = min(sim_times) / steps

    model = study.mechanics.full_model
    data = model.createData()
    rng = np.random.default_rng(0)
    q = pin.randomConfiguration(model) if np.all(np.isfinite(model.upperPositionLimit)) else pin.neutral(model)
    v = rng.standard_normal(model.nv)
    tau = rng.standard_normal(model.nv)
    calls = 20000
    aba = min(timeit.repeat(lambda: pin.aba(model, data, q, v, tau), number=calls, repeat=5)) / calls

    print(f"study                      {study.name} ({len(study.axes)} axes, {steps} steps of {study.simulation.step_s * 1e3:g} ms, "
          f"{study.simulation.substeps} current-loop cycles per step)")
    print(f"first run (incl. compile)  {warm:.3f} s")
    print(f"simulate, per step         {per_step * 1e6:.2f} us  (best of {repeats})")
    print(f"pinocchio.aba, per call    {aba * 1e6:.3f} us  (full model, nv = {model.nv})")
    print(f"ratio step / aba           {per_step / aba:.2f}   (target <= 10, goal <= 3)")
    print(f"real-time factor           {study.simulation.step_s / per_step:.0f} x")


if __name__ == "__main__":
    main()
