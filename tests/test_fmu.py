"""energyopt export-fmu: the drive twin as an FMI 2.0 co-simulation FMU, imported by FMPy (from PyPI, the
importing tool): FMPy's own validation; driven with a study's CSP stream it gives the numbers of
``energyopt simulate`` of that study (the same compiled arithmetic); driven with the interpolated setpoints of
the reference study's positioning moves, its energy; it runs where neither energyopt nor casadi can be imported;
instances, rewinds, bad calls, a setpoint beyond the joint limit, a study with a bad field."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from fmpy.fmi3 import FMU3Slave  # noqa: E402

import energyopt  # noqa: E402
from conftest import REFERENCE_STUDY  # noqa: E402
from energyopt.cli import main  # noqa: E402
from energyopt.fmu import export_fmu  # noqa: E402
from energyopt.sim.setup import reference_for  # noqa: E402


class Twin:
    """An FMU instance through FMPy's FMU2Slave or FMU3Slave (by the FMU's version), addressed by names."""

    def __init__(self, path: Path, name: str = "twin", unzipped: str | None = None):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.unzipped = unzipped or extract(str(path))
        self.three = self.md.fmiVersion.startswith("3")
        self.fmu = (FMU3Slave if self.three else FMU2Slave)(
            guid=self.md.guid, unzipDirectory=self.unzipped, modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name)
        self.fmu.instantiate()
        self.step_s = float(self.md.defaultExperiment.stepSize)
        self.time = 0.0

    def start(self, parameters: dict | None = None):
        if self.three:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        if parameters:
            self.set(parameters)
        self.fmu.exitInitializationMode()
        return self

    def set(self, values: dict):
        setter = self.fmu.setFloat64 if self.three else self.fmu.setReal
        setter([self.vr[k] for k in values], list(values.values()))

    def step(self, cycles: int = 1):
        self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=cycles * self.step_s)
        self.time = round((self.time + cycles * self.step_s) / self.step_s) * self.step_s

    def real(self, *names):
        getter = self.fmu.getFloat64 if self.three else self.fmu.getReal
        return np.array(getter([self.vr[n] for n in names]))

    def integer(self, *names):
        getter = self.fmu.getInt32 if self.three else self.fmu.getInteger
        return np.array(getter([self.vr[n] for n in names]))


def bus_cycle_positions(study) -> np.ndarray:
    """The study's drive-interpolated positions at every bus cycle of its moves, from the first move's start to
    the last one's end: a CSP stream of the same motion (two rows more at rest at each end)."""
    ref = reference_for(study)
    T = study.simulation.bus_cycle_s
    times = np.arange(ref.move_starts_s[0], ref.move_ends_s[-1] + T / 2, T)
    rows = ref.position[np.minimum(np.round(times / study.simulation.substep_s).astype(int), len(ref.t) - 1)]
    return np.vstack([rows[:1], rows[:1], rows, rows[-1:], rows[-1:]])


@pytest.fixture(scope="module")
def csp(tmp_path_factory):
    """A study whose move is the reference study's motion as a CSP stream; its simulation and its FMU."""
    folder = tmp_path_factory.mktemp("fmu")
    study = energyopt.load_study(REFERENCE_STUDY)
    stream = bus_cycle_positions(study)
    T = study.simulation.bus_cycle_s
    (folder / "stream.csv").write_text("time_s," + ",".join(study.axis_names) + "\n" + "".join(
        f"{k * T!r}," + ",".join(repr(float(v)) for v in row) + "\n" for k, row in enumerate(stream)))
    (folder / "csp.toml").write_text(f'extends = "{REFERENCE_STUDY}"\n[study]\nname = "pick_and_place_csp"\n'
                                     '[[moves]]\nsetpoints = "stream.csv"\ndwell_s = 0.3\n')
    study = energyopt.load_study(folder / "csp.toml")
    exported = export_fmu(study, folder / "csp.fmu")
    return study, stream, energyopt.simulate(study), exported


@pytest.fixture(scope="module")
def csp3(csp, tmp_path_factory):
    """The same study's FMU in FMI 3.0."""
    study, stream, result, _ = csp
    return study, stream, result, export_fmu(study, tmp_path_factory.mktemp("fmu3") / "csp3.fmu", fmi_version="3")


@pytest.fixture(params=["2", "3"])
def both(request, csp, csp3):
    """The CSP study's FMU in FMI 2.0 and in FMI 3.0."""
    return csp if request.param == "2" else csp3


def drive(twin: Twin, study, stream: np.ndarray, cycles: int, record=()):
    """Feed ``stream`` from the study's first move's start (its first row before), one row per bus cycle;
    ``record``: the outputs read after every step."""
    T = study.simulation.bus_cycle_s
    c0 = int(round(reference_for(study).move_starts_s[0] / T))
    rows = []
    for c in range(cycles):
        row = stream[min(max(c - c0, 0), len(stream) - 1)]
        twin.set({f"{a}.position_setpoint_rad": float(x) for a, x in zip(study.axis_names, row)})
        twin.step()
        if record:
            rows.append(twin.real(*record))
    return np.array(rows)


def test_fmpy_validates_the_fmu_and_its_interface_is_documented_with_units(both):
    study, _, _, exported = both
    assert validate_fmu(str(exported.path)) == []
    md = read_model_description(str(exported.path))
    names = {v.name: v for v in md.modelVariables}
    for axis in study.axis_names:
        assert names[f"{axis}.position_setpoint_rad"].causality == "input"
        assert names[f"{axis}.position_setpoint_rad"].unit == "rad"
        assert names[f"{axis}.current_a"].unit == "A" and names[f"{axis}.fault_code"].type in ("Integer", "Int32")
    assert names["bus.voltage_v"].unit == "V" and all(v.description for v in md.modelVariables)
    assert float(md.defaultExperiment.stepSize) == study.simulation.bus_cycle_s
    assert md.fmiVersion == exported.fmi_version


def test_driven_by_its_csp_stream_the_fmu_gives_simulates_numbers(both):
    """Every bus cycle: each axis' net energy and current, and the DC-link voltage, within 1e-9 (relative to
    their peaks) of energyopt simulate of the same study; FMI 2.0 and 3.0."""
    study, stream, result, exported = both
    cycles = int(round(result.time_s[-1] / study.simulation.bus_cycle_s))
    names = [f"{a}.{q}" for q in ("consumed_energy_j", "recovered_energy_j", "current_a") for a in study.axis_names]
    out = drive(Twin(exported.path).start(), study, stream, cycles, names + ["bus.voltage_v"])
    n = len(study.axis_names)
    rows = np.arange(1, cycles + 1) * int(round(study.simulation.bus_cycle_s / study.simulation.step_s))
    energy = out[:, :n] - out[:, n:2 * n]
    for got, want in ((energy, result.energy_j[rows]), (out[:, 2 * n:3 * n], result.current_a[rows]),
                      (out[:, -1], result.bus_series[0].voltage_v[rows])):
        assert np.max(np.abs(got - want)) <= 1e-9 * np.max(np.abs(want))
    assert abs(energy[-1, 0]) > 10.0                      # it moved


def test_driven_by_the_interpolated_positioning_moves_its_energy_is_simulates_within_0_1_percent(tmp_path):
    """The reference study's own FMU, fed its drives' interpolated positions every bus cycle (what a PLC
    streaming the same profile sends): each axis' energy within 0.1 % of energyopt simulate."""
    study = energyopt.load_study(REFERENCE_STUDY)
    result = energyopt.simulate(study)
    exported = export_fmu(study, tmp_path / "reference.fmu")
    cycles = int(round(result.time_s[-1] / study.simulation.bus_cycle_s))
    twin = Twin(exported.path).start()
    drive(twin, study, bus_cycle_positions(study)[2:], cycles)
    for k, axis in enumerate(study.axis_names):
        got = twin.real(f"{axis}.consumed_energy_j")[0] - twin.real(f"{axis}.recovered_energy_j")[0]
        assert got == pytest.approx(result.energy_j[-1, k], rel=1e-3), axis


#: what FMPy needs to import an FMU (FMPy's own dependencies for reading and running one)
FMPY_PACKAGES = ("fmpy", "attr", "attrs", "numpy", "lxml")


def fmpy_only(folder: Path) -> Path:
    """A folder holding FMPy and the packages it imports, and nothing else (links to this interpreter's copies):
    with ``python -I -S`` and only it on the path, neither energyopt nor casadi nor pinocchio exists."""
    import importlib
    folder.mkdir()
    for name in FMPY_PACKAGES:
        package = Path(importlib.import_module(name).__file__).parent
        (folder / package.name).symlink_to(package)
        libs = package.with_name(package.name + ".libs")               # numpy's bundled libraries
        if libs.exists():
            (folder / libs.name).symlink_to(libs)
    return folder


def test_the_fmu_runs_in_a_process_where_neither_energyopt_nor_casadi_can_be_imported(csp, tmp_path):
    """A fresh interpreter (isolated, no site packages) in another folder, whose path holds only FMPy and what it
    imports: energyopt, casadi and pinocchio are not importable, the FMU runs, and its energy after 400 bus
    cycles equals this process's. Its binary links no Python."""
    study, stream, result, exported = csp
    cycles = 400
    here = drive(Twin(exported.path).start(), study, stream, cycles, ["A2.consumed_energy_j"])[-1, 0]
    script = tmp_path / "vc_tool.py"
    script.write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(fmpy_only(tmp_path / "site"))!r})
        import json
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        for name in ('energyopt', 'casadi', 'pinocchio'):
            try:
                __import__(name)
                raise SystemExit(name + ' is importable')
            except ImportError:
                pass
        md = read_model_description({str(exported.path)!r})
        vr = {{v.name: v.valueReference for v in md.modelVariables}}
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract({str(exported.path)!r}),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName='vc')
        fmu.instantiate(); fmu.setupExperiment(startTime=0.0); fmu.enterInitializationMode(); fmu.exitInitializationMode()
        stream = json.loads({json.dumps(stream.tolist())!r})
        axes = {list(study.axis_names)!r}
        for c in range({cycles}):
            row = stream[min(max(c - {int(round(reference_for(study).move_starts_s[0] / study.simulation.bus_cycle_s))}, 0), len(stream) - 1)]
            fmu.setReal([vr[a + '.position_setpoint_rad'] for a in axes], row)
            fmu.doStep(currentCommunicationPoint=c * {study.simulation.bus_cycle_s!r},
                       communicationStepSize={study.simulation.bus_cycle_s!r})
        print(repr(fmu.getReal([vr['A2.consumed_energy_j']])[0]))
        """))
    done = subprocess.run([sys.executable, "-I", "-S", str(script)], capture_output=True, text=True, cwd=tmp_path,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert float(done.stdout.strip().splitlines()[-1]) == here
    unzipped = Path(extract(str(exported.path)))
    binary = next((unzipped / "binaries").rglob("*.so"))
    assert b"libpython" not in binary.read_bytes()


def test_instances_are_independent_and_a_state_rewinds_and_serialises(both):
    """Two instances in one process: one moving, one held, apart. A state taken mid-run, restored after the run
    went on, replays the same numbers; serialised and loaded into a third instance, the same again."""
    study, stream, _, exported = both
    moving, held = Twin(exported.path, "moving").start(), Twin(exported.path, "held").start()
    drive(moving, study, stream, 100)
    held.step(100)
    assert moving.real("A2.position_rad")[0] != held.real("A2.position_rad")[0]
    state = moving.fmu.getFMUState()
    serialised = moving.fmu.serializeFMUState(state)
    later = drive(moving, study, stream[50:], 60, ["A2.current_a", "A3.consumed_energy_j"])
    moving.fmu.setFMUState(state)
    moving.time = 100 * moving.step_s
    again = drive(moving, study, stream[50:], 60, ["A2.current_a", "A3.consumed_energy_j"])
    np.testing.assert_array_equal(later, again)
    third = Twin(exported.path, "third").start()
    third.fmu.setFMUState(third.fmu.deserializeFMUState(serialised))
    third.time = 100 * third.step_s
    np.testing.assert_array_equal(drive(third, study, stream[50:], 60, ["A2.current_a", "A3.consumed_energy_j"]),
                                  later)


def test_bad_calls_are_error_statuses_and_a_setpoint_beyond_the_joint_limit_is_the_drives_fault(both):
    study, stream, _, exported = both
    twin = Twin(exported.path).start()
    setter = "fmi3SetFloat64" if twin.three else "fmi2SetReal"
    with pytest.raises(FMICallException, match=setter):
        twin.set({"A2.position_setpoint_rad": float("nan")})
    with pytest.raises(FMICallException, match=setter):
        twin.set({"A2.current_a": 1.0})                         # an output
    with pytest.raises(FMICallException, match="DoStep"):
        twin.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.0013)
    with pytest.raises(FMICallException, match=setter):
        twin.set({"start_time_s": 0.5})                         # a parameter after initialisation
    # beyond the joint limit, moved to at the axis' speed: the drive's position-limit fault, the axis stopped
    upper = study.mechanics.upper_limits[0]
    q = twin.real("A2.position_rad")[0]
    twin.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.2)   # past the start time: following
    twin.time = 0.2
    for _ in range(3000):
        q = min(q + 1.0 * twin.step_s, upper + 0.2)
        twin.set({"A2.position_setpoint_rad": q})
        twin.step()
        if twin.integer("A2.drive_state")[0] == 3:
            break
    assert twin.integer("A2.drive_state", "A2.fault_code").tolist() == [3, 5]
    assert twin.real("A2.position_rad")[0] < upper + 0.05
    wrong = (FMU3Slave if twin.three else FMU2Slave)(
        guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=twin.unzipped,
        modelIdentifier=twin.md.coSimulation.modelIdentifier, instanceName="wrong")
    with pytest.raises(Exception):
        wrong.instantiate()


def test_a_study_with_a_bad_field_is_refused_at_export_naming_the_field(tmp_path, capsys):
    out = tmp_path / "bad.fmu"
    assert main(["export-fmu", str(REFERENCE_STUDY), "--set", "axes.A2.max_velocity_rad_s=-1",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "axes.A2.max_velocity_rad_s" in err and "Traceback" not in err and not out.exists()
    assert main(["export-fmu", str(REFERENCE_STUDY), "--out", str(tmp_path / "twin.zip")]) == 2
    assert ".fmu" in capsys.readouterr().err and not (tmp_path / "twin.zip").exists()


def test_a_tunable_parameter_set_at_initialisation_is_the_study_changed_the_same_way(both, tmp_path):
    """The link's capacitance set to 1 mF more at initialisation: the numbers of simulate of the study with
    1 mF more extra capacitance (1e-9); the gear's friction likewise."""
    study, stream, _, exported = both
    extra = 0.001
    friction = 1.7 * study.axes[1].drivetrain.gearbox.coulomb_friction_nm
    changed = energyopt.load_study(study.path, {"bus.extra_capacitance_f": _extra(study) + extra,
                                                "axes.A3.gearbox_overrides.coulomb_friction_nm": friction})
    result = energyopt.simulate(changed)
    twin = Twin(exported.path).start({"bus.capacitance_f": study.buses[0].capacitance_f + extra,
                                      "A3.joint_coulomb_friction_nm": friction})
    cycles = int(round(result.time_s[-1] / study.simulation.bus_cycle_s))
    drive(twin, study, stream, cycles)
    for k, axis in enumerate(study.axis_names):
        got = twin.real(f"{axis}.consumed_energy_j")[0] - twin.real(f"{axis}.recovered_energy_j")[0]
        assert got == pytest.approx(result.energy_j[-1, k], rel=1e-9), axis
    assert twin.real("bus.voltage_v")[0] == pytest.approx(result.bus_series[0].voltage_v[-1], rel=1e-9)
    unchanged = energyopt.simulate(study)
    assert abs(unchanged.energy_j[-1, 1] - result.energy_j[-1, 1]) > 1e-3 * abs(result.energy_j[-1, 1])


def _extra(study) -> float:
    """The study's own extra capacitance on its link [F] (0 unless written)."""
    return float(study.document.get("bus", {}).get("extra_capacitance_f", 0.0))
