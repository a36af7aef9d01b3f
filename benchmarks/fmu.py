"""The exported FMU's speed (docs/fmu.md): real-time factor per instance of the six-axis study's FMU
(studies/kr10_six_axis), driven by FMPy, holding its setpoints at the start pose with the drives enabled and
following, at two communication steps: the bus cycle (one FMI call per 2 ms, as a VC tool on the fieldbus's
cycle calls it: FMPy's Python overhead included) and 0.1 s (the FMU's own compute). Median of 3.

    python benchmarks/fmu.py [STUDY]
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import energyopt  # noqa: E402
from energyopt.fmu import export_fmu  # noqa: E402


def real_time_factor(path: Path, step_s: float, seconds: float) -> float:
    """Simulated seconds per wall second of one instance, ``seconds`` simulated in steps of ``step_s``."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    steps = int(round(seconds / step_s))
    start = time.perf_counter()
    for k in range(steps):
        fmu.doStep(currentCommunicationPoint=k * step_s, communicationStepSize=step_s)
    wall = time.perf_counter() - start
    fmu.terminate()
    fmu.freeInstance()
    return seconds / wall


def main() -> None:
    study = energyopt.load_study(sys.argv[1] if len(sys.argv) > 1 else ROOT / "studies" / "kr10_six_axis" / "study.toml")
    with tempfile.TemporaryDirectory() as tmp:
        started = time.perf_counter()
        exported = export_fmu(study, Path(tmp) / "twin.fmu")
        print(f"{study.name}: {len(study.axes)} axes, exported in {time.perf_counter() - started:.2f} s")
        bus = study.simulation.bus_cycle_s
        for step, seconds in ((bus, 4.0), (0.1, 20.0)):
            factors = [real_time_factor(exported.path, step, seconds) for _ in range(3)]
            print(f"communication step {step:g} s: {statistics.median(factors):.1f} x real time per instance "
                  f"(runs: {', '.join(f'{f:.1f}' for f in factors)})")


if __name__ == "__main__":
    main()
