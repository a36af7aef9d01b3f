"""Published robot descriptions (issue 23): every URDF of example-robot-data that pinocchio reads loads in
energyopt, its dynamics equal pinocchio's own model of the same file, and a short move simulates.

Nobody here wrote these files. The references are pinocchio's own model of each file (its native continuous
joints and mimic joints as it reads them) and, for MJCF, the model MuJoCo compiles from the URDF and writes out
itself. Simulations run casadi's step without compiling it (ENERGYOPT_NO_COMPILE: the same numbers, see
test_lanes), so the 68 robots fit the CI budget.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import energyopt
from conftest import REPO, energy_balance_residual, write_study
from energyopt.cli import main
from energyopt.errors import InputError
from energyopt.model.mechanics import load_robot
from energyopt.paths import published_robots
from published import native_inverse_dynamics, pinocchio_reads, published_urdfs, robot_study

URDFS = published_urdfs()
READABLE = [f for f in URDFS if pinocchio_reads(f)]
pytestmark = pytest.mark.skipif(not URDFS, reason="example-robot-data is not installed (it is in the test extra)")


def _id(path: Path) -> str:
    return f"{path.parent.parent.name}-{path.stem}"


def _load_quietly(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return load_robot(path)


def test_every_urdf_that_pinocchio_reads_loads():
    refused = {}
    for urdf in READABLE:
        try:
            _load_quietly(urdf)
        except InputError as exc:
            refused[_id(urdf)] = str(exc)
    assert refused == {}
    assert len(READABLE) >= 68, f"example-robot-data ships {len(URDFS)} URDFs, pinocchio reads {len(READABLE)}"


def _random_state(mech, rng):
    lo, hi = mech.lower_limits, mech.upper_limits
    bounded = np.isfinite(lo) & np.isfinite(hi)
    q = rng.uniform(-4.0, 4.0, mech.n)
    q[bounded] = lo[bounded] + (hi - lo)[bounded] * rng.random(int(np.sum(bounded)))
    return q, rng.normal(size=mech.n), rng.normal(size=mech.n)


@pytest.mark.parametrize("urdf", READABLE, ids=_id)
def test_published_robot_agrees_with_pinocchio_and_simulates(urdf, tmp_path, monkeypatch):
    monkeypatch.setenv("ENERGYOPT_NO_COMPILE", "1")
    _, info = _load_quietly(urdf)
    # a link with a negative principal moment is refused where it moves (below); drive the other joints here
    indefinite = {link for link, note in info.inertia_notes.items() if note.kind == "indefinite"}
    case = robot_study(urdf, tmp_path / "case", indefinite)
    if not case.driven:
        # nothing moves in this file (a quadrotor body without joints, revolute joints with lower = upper)
        model, _ = _load_quietly(urdf)
        ranges = [model.upperPositionLimit[model.joints[j].idx_q] - model.lowerPositionLimit[model.joints[j].idx_q]
                  for j in range(1, model.njoints)]
        assert all(r <= 0.2 for r in ranges)
        pytest.skip(f"{urdf.name}: no joint can move (ranges {ranges}); loaded and checked only")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        study = energyopt.load_study(case.study)
    mech = study.mechanics
    assert tuple(mech.joint_names) == case.driven
    armature = {a.joint: a.drivetrain.motor.rotor_inertia_kg_m2 * a.drivetrain.gearbox.gear_ratio ** 2
                for a in study.axes}
    rng = np.random.default_rng(23)
    for _ in range(4):
        q, v, a = _random_state(mech, rng)
        ours = mech.inverse_dynamics(q, v, a)[0]
        theirs = native_inverse_dynamics(urdf, case, info.mimic, armature, q, v, a)
        np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-9 * max(1.0, np.max(np.abs(theirs))))
    result = energyopt.simulate(study)
    assert result.summary()["faults"] == []
    back = np.array([case.start[j] for j in case.driven])
    np.testing.assert_allclose(result.position[-1], back, atol=2e-3)
    assert energy_balance_residual(study, result) <= 1e-5


def test_moving_link_with_negative_principal_moment_is_refused_naming_it(tmp_path, capsys):
    """romeo_laas_small's hip links have a negative principal moment (-5 % of the largest): pinocchio reads the
    file, and it loads, but driving a joint that moves such a link is refused, naming the URDF and the link."""
    urdf = next((f for f in READABLE if f.stem == "romeo_laas_small"), None)
    if urdf is None:
        pytest.skip("romeo_laas_small.urdf is not in this example-robot-data")
    _, info = _load_quietly(urdf)
    link = next(k for k, n in info.inertia_notes.items() if n.kind == "indefinite")
    case = robot_study(urdf, tmp_path / "case")
    status = main(["simulate", str(case.study), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 2 and str(urdf) in err and "semi-definite" in err and "Traceback" not in err
    assert any(f"link {name!r}" in err for name, n in info.inertia_notes.items() if n.kind == "indefinite"), (link, err)
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- robots by name
def test_robot_by_name_resolves_to_the_installed_file(tmp_path):
    names = published_robots()
    assert names["ur5"].name == "ur5_robot.urdf" and names["panda"].name == "panda.urdf"
    assert len({p for p in names.values()}) == len(URDFS)          # every file has a name
    case = robot_study(names["ur5"], tmp_path / "ur5")
    doc = (case.study.read_text().replace(f'model = "{names["ur5"]}"', 'model = "example-robot-data:ur5"'))
    case.study.write_text(doc)
    study = energyopt.load_study(case.study)
    assert study.mechanics.joint_names[0] == "shoulder_pan_joint"


def test_unknown_robot_name_lists_the_names(tmp_path, capsys):
    case = robot_study(published_robots()["panda"], tmp_path / "p")
    status = main(["simulate", str(case.study), "--set", 'robot.model="example-robot-data:ur55"', "--out",
                   str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 2 and "robot.model" in err and "ur55" in err and "ur5_robot" in err and "panda" in err
    assert "Traceback" not in err


def test_published_robot_without_gearboxes_file_says_which_field(tmp_path, capsys):
    case = robot_study(published_robots()["panda"], tmp_path / "p")
    case.study.write_text(case.study.read_text().replace('gearboxes = "gearboxes.toml"\n', ""))
    status = main(["simulate", str(case.study), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 2 and "robot.gearboxes" in err and "Traceback" not in err


# --------------------------------------------------------------------------- UR5 with continuous joints
def test_ur5_with_continuous_joints_simulates_past_a_turn_and_agrees_with_pinocchio(tmp_path, monkeypatch):
    """The published UR5 with shoulder pan and wrist 3 continuous (as UR's newer descriptions have them):
    multi-turn axes, dynamics equal to pinocchio's native (cos, sin) continuous joints."""
    monkeypatch.setenv("ENERGYOPT_NO_COMPILE", "1")
    root = ET.parse(published_robots()["ur5"]).getroot()
    for joint in root.findall("joint"):
        if joint.get("name") in ("shoulder_pan_joint", "wrist_3_joint"):
            joint.set("type", "continuous")
            joint.remove(joint.find("limit"))
            ET.SubElement(joint, "limit", {"effort": "150", "velocity": "3.15"})
    urdf = tmp_path / "ur5_continuous.urdf"
    urdf.write_text(ET.tostring(root, encoding="unicode"))
    case = robot_study(urdf, tmp_path / "case")
    study = energyopt.load_study(case.study)
    mech = study.mechanics
    assert np.isinf(mech.upper_limits[0]) and np.isinf(mech.upper_limits[5])
    native = pin.buildModelFromUrdf(str(urdf))
    assert native.joints[1].nq == 2                                # pinocchio's own: cos/sin
    armature = {a.joint: a.drivetrain.motor.rotor_inertia_kg_m2 * a.drivetrain.gearbox.gear_ratio ** 2
                for a in study.axes}
    rng = np.random.default_rng(5)
    for _ in range(4):
        q, v, a = _random_state(mech, rng)
        q[0], q[5] = 7.5, -9.0                                    # beyond a full turn
        np.testing.assert_allclose(mech.inverse_dynamics(q, v, a)[0],
                                   native_inverse_dynamics(urdf, case, {}, armature, q, v, a), rtol=1e-9, atol=1e-9)
    study = energyopt.load_study(case.study, overrides=["moves.0.targets_rad.J5=6.8", "axes.J5.max_velocity_rad_s=3.0"])
    result = energyopt.simulate(study)
    assert result.summary()["faults"] == []
    w = study.axis_names.index("J5")
    assert np.max(result.position[:, w]) == pytest.approx(6.8, abs=2e-3)
    assert energy_balance_residual(study, result) <= 1e-5


# --------------------------------------------------------------------------- MJCF
def _mjcf_from_urdf(urdf: Path, out: Path) -> Path:
    """MuJoCo's own MJCF of a URDF (meshes dropped: MuJoCo would look for them; inertias as written)."""
    mujoco = pytest.importorskip("mujoco")
    root = ET.parse(urdf).getroot()
    for link in root.findall("link"):
        for kind in ("visual", "collision"):
            for element in link.findall(kind):
                link.remove(element)
    for element in root.findall("transmission"):
        root.remove(element)
    options = ET.SubElement(root, "mujoco")
    ET.SubElement(options, "compiler", {"fusestatic": "false", "discardvisual": "true", "balanceinertia": "false"})
    model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    mujoco.mj_saveLastXML(str(out), model)
    return out


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_mjcf_model_loads_and_agrees_with_pinocchio_and_with_the_urdf(name, tmp_path, monkeypatch):
    monkeypatch.setenv("ENERGYOPT_NO_COMPILE", "1")
    urdf = published_robots()[name]
    mjcf = _mjcf_from_urdf(urdf, tmp_path / f"{name}.xml")
    case = robot_study(urdf, tmp_path / "case")
    case.study.write_text(case.study.read_text().replace(f'model = "{urdf}"', f'model = "{mjcf}"'))
    study = energyopt.load_study(case.study)
    mech = study.mechanics
    own = pin.buildModelFromMJCF(str(mjcf))
    from_urdf = pin.buildModelFromUrdf(str(urdf))
    rng = np.random.default_rng(11)
    for _ in range(4):
        q, v, a = _random_state(mech, rng)
        armature = {j: float(mech.model.armature[k]) for k, j in enumerate(mech.joint_names)}
        ours = mech.inverse_dynamics(q, v, a)[0]
        np.testing.assert_allclose(ours, native_inverse_dynamics(mjcf, case, {}, armature, q, v, a, model=own),
                                   rtol=1e-9, atol=1e-9)
        # MuJoCo writes six significant digits: the URDF's own dynamics to that precision
        reference = native_inverse_dynamics(urdf, case, {}, armature, q, v, a, model=from_urdf)
        np.testing.assert_allclose(ours, reference, rtol=1e-4, atol=1e-4 * np.max(np.abs(reference)))
    result = energyopt.simulate(study)
    assert result.summary()["faults"] == [] and energy_balance_residual(study, result) <= 1e-5


MJCF_BASE = """<mujoco model="arm"><compiler angle="radian"/><worldbody><body name="b1" pos="0 0 1">
<joint name="j1" type="hinge" axis="0 1 0" range="-2 2"/>
<inertial pos="0.2 0 0" mass="3" diaginertia="0.05 0.05 0.01"/></body></worldbody></mujoco>"""


@pytest.mark.parametrize("edit, phrase", [
    (lambda t: t.replace('type="hinge"', 'type="free"'), "joint 'j1': type"),
    (lambda t: t.replace('type="hinge"', 'type="ball"'), "joint 'j1': type"),
    (lambda t: t.replace('<mujoco model="arm">', '<model name="arm">').replace("</mujoco>", "</model>"), "<mujoco>"),
    (lambda t: t.replace("<worldbody>", "<worldbody"), "XML"),
    (lambda t: t.replace('mass="3"', 'mass="-3"'), "inertial: mass"),
    (lambda t: t.replace('mass="3"', 'mass="nan"'), "inertial: mass"),
    (lambda t: t.replace('diaginertia="0.05 0.05 0.01"', 'diaginertia="0.05 0.05 0.5"'), None),
])
def test_hostile_mjcf_is_refused_naming_the_file_and_the_part(tmp_path, capsys, edit, phrase):
    model = tmp_path / "arm.xml"
    model.write_text(edit(MJCF_BASE))
    (tmp_path / "gearboxes.toml").write_text('[j1]\ngear_ratio = { value = 100.0, source = "test" }\n'
                                             'efficiency_forward = { value = 0.9, source = "test" }\n'
                                             'efficiency_backward = { value = 0.9, source = "test" }\n')
    doc = {"study": {"name": "arm"}, "robot": {"model": str(model), "strict_inertia": True},
           "axes": {"A": {"joint": "j1", "motor": "msk050b_0600", "drive": "compact_servo_400v",
                          "initial_position_rad": 0.0}},
           "moves": [{"targets_rad": {"A": 0.1}, "dwell_s": 0.05}]}
    status = main(["simulate", str(write_study(tmp_path, doc)), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 2 and str(model) in err and "Traceback" not in err, err
    assert phrase is None or phrase in err, err
    assert phrase is not None or "triangle" in err
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- the shipped cobot study
def test_ur5_cobot_study_runs_on_its_48v_bus(tmp_path):
    """studies/ur5_cobot: the published UR5 by name on a 48 V diode-type supply with a shunt resistor."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        study = energyopt.load_study(REPO / "studies" / "ur5_cobot" / "study.toml")
    result = energyopt.simulate(study)
    summary = result.summary()
    assert summary["faults"] == []
    bus = result.bus_series[0]
    assert 38.0 < np.min(bus.voltage_v) and np.max(bus.voltage_v) < 60.0       # within the drives' trip levels
    assert summary["buses"]["bus"]["grid_export_energy_j"] == 0.0                       # a switched-mode supply takes nothing back
    assert energy_balance_residual(study, result) <= 1e-5
    # the URDF's <dynamics friction="0"> and the gearbox file's value: the source says which one is used
    source = study.axes[study.axis_names.index("shoulder")].sources["gearbox.coulomb_friction_nm"]
    assert "used instead of URDF ur5_robot.urdf: <dynamics friction>" in source


def test_ruckig_boundary_profile_is_planned_just_below_the_limits():
    """0.05 rad at 10 rad/s^2 and 200 rad/s^3 reaches the acceleration limit exactly: ruckig 0.19 fails from some
    start positions ("error in step 1"); the drive's planner plans it within the limits."""
    from energyopt.motion.interpolator import Move, interpolate
    move = Move(targets={"a": 1.05}, max_velocity={"a": 1.0}, max_acceleration={"a": 10.0}, max_jerk={"a": 200.0},
                dwell_s=0.0)
    (dofs, motion), = interpolate(["a"], np.array([1.0]), [move])
    t = np.linspace(0.0, motion.duration, 2001)
    position, velocity, acceleration = motion.sample(0, t)[:3]
    assert motion.duration == pytest.approx(0.2, abs=1e-6)           # 4 jerk phases of 0.05 s: the closed form
    assert position[-1] == pytest.approx(1.05, abs=1e-12)
    assert np.max(np.abs(acceleration)) <= 10.0 and np.max(np.abs(velocity)) <= 1.0


def test_a_urdf_saved_as_xml_is_read_as_a_urdf(tmp_path):
    urdf = published_robots()["panda"]
    copy = tmp_path / "panda.urdf.xml"
    copy.write_text(urdf.read_text())
    model, _ = _load_quietly(copy)
    assert model.nq == pin.buildModelFromUrdf(str(urdf)).nq
