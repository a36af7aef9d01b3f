"""Speed of the online twin: its compute per 2 ms frame as a share of the frame period.

    python benchmarks/online.py                  # compute per frame
    python benchmarks/online.py --memory 1000000 # resident memory over a million frames
    python benchmarks/online.py --false-alarms 1 # anomaly flags over an hour of normal frames (about 10 min)
    python benchmarks/online.py --calibrated 1   # a twin of a calibrated study beside its machine, an hour (6 min)

For the reference study and the six-axis KR10 study: frames of an emulated machine (a repeated run of the
study, CSP setpoints, noisy currents) fed to a tracking twin, one frame at a time as the listener does; prints
the median and the 99th percentile of the wall time per frame divided by the frame period (bus cycle), all
measured in this process, and the reference study again with the OPC UA server publishing every row.
Targets of issue 20: <= 10 % at the median and <= 25 % at the 99th percentile, for both studies.

``--memory N``: the reference study's twin, N frames (one emulated cycle sent over and over, its sequence
numbers and times running on) through the same path as ``energyopt online`` (the twin, its rows into the
rotating Parquet log); prints the resident memory after 100 000 frames and after N, from /proc/self/statm.
Target of issue 20: growth <= 20 MiB over 10^6 frames.
"""

from __future__ import annotations

import os
import struct
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import energyopt
from energyopt.online import ParquetLog, Twin, decode, emulated_frames, run_frames

REPO = Path(__file__).resolve().parent.parent


def share(study_path: Path, cycles: int, opcua: bool = False) -> None:
    """Compute per frame as a share of the frame period, printed; ``opcua``: with the OPC UA server publishing
    each row (energyopt.online.opcua: its own writer thread), to show the frame loop does not wait for it."""
    name, frames, period, median, p99 = frame_shares(study_path, cycles, opcua)
    print(f"{name:>18}{' + OPC UA' if opcua else '':9}: {frames} frames, compute per frame "
          f"{median:.1f} % of the {period * 1e3:g} ms period (median), {p99:.1f} % (99th "
          "percentile)   [target <= 10 % / 25 %]")


def frame_shares(study_path: Path, cycles: int, opcua: bool = False) -> tuple[str, int, float, float, float]:
    """(study, frames, period [s], median and 99th percentile of the compute per frame [% of the period])."""
    study = energyopt.load_study(study_path)
    frames = emulated_frames(study, noise_a=0.01, cycles=cycles)
    twin = Twin(study, mode="tracking", learn_frames=200)
    server = None
    if opcua:
        from energyopt.online.opcua import OpcUaPublisher
        server = OpcUaPublisher("opc.tcp://127.0.0.1:48499/energyopt/", twin)
    times = []
    try:
        for data in frames:
            t0 = time.perf_counter()
            frame = decode(data, twin.n, twin.nb)
            for row in twin.advance(frame):
                if server is not None:
                    server.publish(row)
            times.append(time.perf_counter() - t0)
    finally:
        if server is not None:
            server.close()
    period = study.simulation.bus_cycle_s
    t = np.array(times[50:]) / period * 100
    return study.name, len(frames), period, float(np.median(t)), float(np.percentile(t, 99))


def resident_mib() -> float:
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1024 ** 2


def memory(total: int) -> None:
    study = energyopt.load_study(REPO / "studies" / "pick_and_place" / "study.toml")
    cycle = emulated_frames(study, noise_a=0.01, cycles=1)
    period, run_s = study.simulation.bus_cycle_s, len(cycle) * study.simulation.bus_cycle_s
    twin = Twin(study, mode="tracking")
    marks = {}
    with tempfile.TemporaryDirectory() as folder:
        log = ParquetLog(Path(folder) / "log")
        clock = time.perf_counter()
        for k in range(total):
            data = bytearray(cycle[k % len(cycle)])
            struct.pack_into("<Id", data, 4, k % 2 ** 32, (k // len(cycle)) * run_s + (k % len(cycle) + 1) * period)
            for row in run_frames(twin, [bytes(data)]):
                log.add(row)
            if k + 1 in (100_000, total):
                marks[k + 1] = resident_mib()
        log.flush()
        seconds = time.perf_counter() - clock
    first = marks[min(marks)]
    print(f"{total} frames in {seconds:.0f} s: resident {first:.1f} MiB after {min(marks)} frames, "
          f"{marks[total]:.1f} MiB after {total}: growth {marks[total] - first:+.1f} MiB   [target <= 20 MiB]")


def _flags(twin, frames) -> tuple[int, float]:
    """The anomaly flags a twin raises over ``frames`` (fed in chunks) and the highest score it reaches."""
    flags, highest = 0, 0.0
    for k in range(0, len(frames), 20_000):
        for row in run_frames(twin, frames[k:k + 20_000]):
            for a in twin.study.axis_names:
                flags += row[f"{a}.anomaly"]
                highest = max(highest, row[f"{a}.score"])
    return flags, highest


def false_alarms(hours: float) -> None:
    """Flags of a tracking twin beside the emulated reference machine (noise 0.01 A rms) over ``hours`` of 2 ms
    frames, with its default learning; the highest score seen."""
    study = energyopt.load_study(REPO / "studies" / "pick_and_place" / "study.toml")
    cycle_s = len(emulated_frames(study, cycles=1)) * study.simulation.bus_cycle_s
    cycles = int(np.ceil(hours * 3600.0 / cycle_s))
    frames = emulated_frames(study, noise_a=0.01, seed=7, cycles=cycles)
    twin = Twin(study, mode="tracking")
    flags, highest = _flags(twin, frames)
    print(f"{len(frames)} frames ({len(frames) * study.simulation.bus_cycle_s / 3600:.3f} h, {cycles} cycles): "
          f"{flags} flags, highest score {highest:.2f} (threshold {twin.threshold:g})   [target: 0 flags in 1 h]")


def calibrated(hours: float) -> None:
    """The twin on a calibrated study beside the machine it was calibrated to: the emulated reference machine
    with every axis' friction x 1.5, a 7 kg payload and its links 2 kg (joint_2's) and 1 kg (joint_3's) heavier
    (noise 0.01 A rms), identified from three cycles (energyopt identify, friction, payload and inertia), then
    ``hours`` of its frames fed to a tracking twin of the
    calibrated study (and, with ``--compare``, to one of the study as written); flags and the highest score."""
    import tomli_w

    from energyopt.identify import calibrated_document, identify
    from energyopt.identify.logs import read_log
    from energyopt.online import replay_rows, write_replay

    study = energyopt.load_study(REPO / "studies" / "pick_and_place" / "study.toml")
    inject = [{"axis": a, "friction": 1.5, "from_s": 0.0} for a in study.axis_names] + [
        {"payload_kg": 7.0, "from_s": 0.0}] + [
        {"joint": joint, "link_mass_kg": kg, "from_s": 0.0} for joint, kg in (("joint_2", 2.0), ("joint_3", 1.0))]
    with tempfile.TemporaryDirectory() as tmp:
        rows = replay_rows(emulated_frames(study, inject=inject, noise_a=0.01, seed=1, cycles=3), study)
        log = Path(tmp) / "fit.csv"
        write_replay(log, rows)
        ident = identify(study, [read_log(log, study)], [], ("friction", "payload", "inertia"))
        path = Path(tmp) / "calibrated_study.toml"
        path.write_text(tomli_w.dumps(calibrated_document(ident)))
        calibrated_study = energyopt.load_study(path)
    cycle_s = len(emulated_frames(study, cycles=1)) * study.simulation.bus_cycle_s
    cycles = int(np.ceil(hours * 3600.0 / cycle_s))
    frames = emulated_frames(study, inject=inject, noise_a=0.01, seed=7, cycles=cycles)
    models = [("calibrated", calibrated_study)] + ([("as written", study)] if "--compare" in sys.argv else [])
    for name, model in models:
        twin = Twin(model, mode="tracking")
        flags, highest = _flags(twin, frames)
        print(f"twin of the study {name}: {len(frames)} frames ({len(frames) * study.simulation.bus_cycle_s / 3600:.3f} h): "
              f"{flags} flags, highest score {highest:.2f} (threshold {twin.threshold:g})")


def main() -> None:
    if "--calibrated" in sys.argv:
        calibrated(float(sys.argv[sys.argv.index("--calibrated") + 1]))
        return
    if "--false-alarms" in sys.argv:
        false_alarms(float(sys.argv[sys.argv.index("--false-alarms") + 1]))
        return
    if "--memory" in sys.argv:
        memory(int(sys.argv[sys.argv.index("--memory") + 1]))
        return
    share(REPO / "studies" / "pick_and_place" / "study.toml", 3)
    share(REPO / "studies" / "pick_and_place" / "study.toml", 3, opcua=True)
    share(REPO / "studies" / "kr10_six_axis" / "study.toml", 2)


if __name__ == "__main__":
    main()
