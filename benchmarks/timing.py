"""Path timing: the energy-optimal timing's solve time over TOPP-RA's time-optimal one (same path, same process).

    python benchmarks/timing.py

A 6-DoF path on the KR10 (all six axes of studies/kr10_six_axis, five waypoints from the study's start pose),
200 grid intervals, the energy-optimal timing at 1.3 x the time-optimal duration. Prints both solve times
(best of 5; the energy-optimal one includes its majorise-minimise iterations) and their ratio.
Target of issue 9: <= 20; goal: <= 5.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import energyopt
from energyopt.motion.path_moves import GRID_POINTS, path_stream, smoothing_samples
from energyopt.model.bus import regeneration_credit_and_voltage

REPO = Path(__file__).resolve().parent.parent


def measure() -> dict:
    """The two solve times (best of 5) and their ratio."""
    study = energyopt.load_study(REPO / "studies" / "kr10_six_axis" / "study.toml")
    start = np.array([a.initial_position for a in study.axes])
    offsets = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.3, -0.2, 0.05, 0.1, 0.1, 0.4], [0.7, -0.45, 0.1, 0.2, 0.25, 0.8],
                        [1.1, -0.3, 0.05, 0.25, 0.3, 1.2], [1.5708, -0.1, 0.0, 0.3, 0.3, 1.5708]])
    waypoints = start + offsets
    columns = list(range(len(study.axes)))
    args = (str(study.path), "path", study.axis_names, columns, start, waypoints)
    rest = (study.mechanics, list(study.axes), study.simulation.bus_cycle_s,
            *regeneration_credit_and_voltage(study.buses, "A1"))
    first = path_stream(*args, "time-optimal", None, *rest)[1]
    smoothing = (smoothing_samples(study.axes, study.simulation.bus_cycle_s) - 1) * study.simulation.bus_cycle_s
    duration = 1.3 * (first["time_optimal_s"] + smoothing)     # 1.3 x the time-optimal move as streamed
    toppra, energy = [], []
    for _ in range(5):
        toppra.append(path_stream(*args, "time-optimal", None, *rest)[1]["toppra_solve_s"])
        energy.append(path_stream(*args, "energy-optimal", duration, *rest)[1]["energy_solve_s"])
    return {"waypoints": len(waypoints), "time_optimal_s": first["time_optimal_s"], "duration_s": duration,
            "toppra_solve_s": min(toppra), "energy_solve_s": min(energy), "ratio": min(energy) / min(toppra)}


def main() -> None:
    m = measure()
    print(f"path                       KR10, 6 axes, {m['waypoints']} waypoints, {GRID_POINTS} grid intervals")
    print(f"time-optimal duration      {m['time_optimal_s']:.3f} s; energy-optimal at {m['duration_s']:.3f} s")
    print(f"TOPP-RA solve              {m['toppra_solve_s'] * 1e3:.1f} ms  (best of 5)")
    print(f"energy-optimal solve       {m['energy_solve_s'] * 1e3:.1f} ms  (best of 5, all iterations)")
    print(f"ratio                      {m['ratio']:.2f}   (target <= 20, goal <= 5)")

if __name__ == "__main__":
    main()
