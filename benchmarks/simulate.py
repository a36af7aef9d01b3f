"""Speed of the closed-loop simulator, as a ratio to one pinocchio ABA call (same process).

    python benchmarks/simulate.py [STUDY]

Prints the wall time per simulated step of the study (default: the reference pick-and-place
study), the time of one ``pinocchio.aba`` call on the study's full robot model (all joints,
payload included), and their ratio. Both are the best of several repeats, after a first run
that compiles the step into an empty cache (its time is the first-run time a user sees for a
new robot). Targets: the reference study <= 3 (goal <= 2), studies/kr10_six_axis <= 10 (goal <= 6);
first run of the six-axis study <= 15 s. ``--keep-cache`` uses $ENERGYOPT_CACHE_DIR instead;
``--integrator=rk3`` measures the optional third-order plant integrator (default: the study's, RK4).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np
import pinocchio as pin

import energyopt

REPO = Path(__file__).resolve().parent.parent


def aba_time(model) -> float:
    """One pinocchio.aba call on ``model`` [s] (best of 5 x 20000 calls, a random state)."""
    data = model.createData()
    rng = np.random.default_rng(0)
    q = pin.randomConfiguration(model) if np.all(np.isfinite(model.upperPositionLimit)) else pin.neutral(model)
    v = rng.standard_normal(model.nv)
    tau = rng.standard_normal(model.nv)
    calls = 20000
    return min(timeit.repeat(lambda: pin.aba(model, data, q, v, tau), number=calls, repeat=5)) / calls


def measure(study_path: Path, overrides=(), keep_cache: bool = False, repeats: int = 7) -> dict:
    """The first run (load, build and compile into an empty cache unless ``keep_cache``), the best time per
    step of ``repeats`` runs, one aba call on the study's full robot model, and their ratio."""
    if not keep_cache:
        os.environ["ENERGYOPT_CACHE_DIR"] = tempfile.mkdtemp(prefix="energyopt-bench-cache-")
    t0 = time.perf_counter()
    study = energyopt.load_study(study_path, list(overrides))
    result = energyopt.simulate(study)           # first run: load, build and compile the step, simulate
    first = time.perf_counter() - t0
    steps = len(result.time_s) - 1
    sim_times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        energyopt.simulate(study)
        sim_times.append(time.perf_counter() - t0)
    per_step = min(sim_times) / steps
    aba = aba_time(study.mechanics.full_model)
    return {"study": study.name, "axes": len(study.axes), "steps": steps, "first_run_s": first,
            "per_step_s": per_step, "aba_s": aba, "ratio": per_step / aba, "real_time_factor":
            study.simulation.step_s / per_step, "substeps": study.simulation.substeps,
            "integrator": study.simulation.integrator, "step_s": study.simulation.step_s}


def main() -> None:
    args = [a for a in sys.argv[1:] if a != "--keep-cache" and not a.startswith("--integrator=")]
    overrides = [f'simulation.integrator="{a.split("=", 1)[1]}"' for a in sys.argv[1:] if a.startswith("--integrator=")]
    study_path = Path(args[0]) if args else REPO / "studies" / "pick_and_place" / "study.toml"
    m = measure(study_path, overrides, "--keep-cache" in sys.argv)
    print(f"study                      {m['study']} ({m['axes']} axes, {m['steps']} steps of {m['step_s'] * 1e3:g} ms, "
          f"{m['substeps']} current-loop cycles per step, {m['integrator']})")
    print(f"first run (incl. compile)  {m['first_run_s']:.3f} s  ({'cache kept' if '--keep-cache' in sys.argv else 'empty cache'})")
    print(f"simulate, per step         {m['per_step_s'] * 1e6:.2f} us  (best of 7)")
    print(f"pinocchio.aba, per call    {m['aba_s'] * 1e6:.3f} us")
    six = m["axes"] >= 6
    print(f"ratio step / aba           {m['ratio']:.2f}   (target <= {10 if six else 3}, goal <= {6 if six else 2})")
    print(f"real-time factor           {m['real_time_factor']:.0f} x")

if __name__ == "__main__":
    main()
