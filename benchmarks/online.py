"""Speed of the online twin: its compute per 2 ms frame as a share of the frame period.

    python benchmarks/online.py

For the reference study and the six-axis KR10 study: frames of an emulated machine (a repeated run of the
study, CSP setpoints, noisy currents) fed to a tracking twin, one frame at a time as the listener does; prints
the median and the 99th percentile of the wall time per frame divided by the frame period (bus cycle), all
measured in this process. Target of issue 12: <= 10 % for the reference study; goal <= 10 % for six axes.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import energyopt
from energyopt.online import Twin, decode, emulated_frames

REPO = Path(__file__).resolve().parent.parent


def share(study_path: Path, cycles: int) -> None:
    study = energyopt.load_study(study_path)
    frames = emulated_frames(study, noise_a=0.01, cycles=cycles)
    twin = Twin(study, mode="tracking", learn_frames=200)
    times = []
    for data in frames:
        t0 = time.perf_counter()
        frame = decode(data, twin.n, twin.nb)
        twin.advance(frame)
        times.append(time.perf_counter() - t0)
    period = study.simulation.bus_cycle_s
    t = np.array(times[50:]) / period * 100
    print(f"{study.name:>18}: {len(frames)} frames, compute per frame {np.median(t):.1f} % of the {period * 1e3:g} ms "
          f"period (median), {np.percentile(t, 99):.1f} % (99th percentile)   [target <= 10 %]")


def main() -> None:
    share(REPO / "studies" / "pick_and_place" / "study.toml", 3)
    share(REPO / "studies" / "kr10_six_axis" / "study.toml", 2)


if __name__ == "__main__":
    main()
