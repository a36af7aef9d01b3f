"""Robots users bring (issue 13): continuous joints, mimic joints, URDF joint friction, clear messages.

The UR-type robot is written by the test from UR5's published kinematic and mass data (link offsets and
masses of Universal Robots' UR5; inertias are simple estimates), with continuous joints as in UR's own
descriptions. Independent references: pinocchio's native continuous joint (cos/sin coordinates) and its
native mimic joint (``mimic=True``), against energyopt's revolute/projection treatment.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import tomli_w

import energyopt
from conftest import energy_balance_residual, write_study
from energyopt.cli import main
from energyopt.model.mechanics import load_robot


def _inertial(mass, com, diag):
    ixx, iyy, izz = diag
    return (f'<inertial><origin xyz="{com[0]} {com[1]} {com[2]}"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>')


def _joint(name, kind, parent, child, xyz, axis, rpy=(0, 0, 0), extra=""):
    limit = '<limit lower="-6.2832" upper="6.2832" effort="150" velocity="3.15"/>' if kind == "revolute" else \
        '<limit effort="28" velocity="3.2"/>'
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
            f'<axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>{limit}{extra}</joint>')


def ur_type_urdf(folder: Path, friction: bool = True) -> Path:
    """A UR5-type arm: shoulder pan and wrist 3 continuous, the rest revolute within +-2 pi."""
    half_pi = math.pi / 2
    dyn = '<dynamics damping="0.7" friction="1.5"/>' if friction else ""
    links = [
        ("base_link", None), ("shoulder_link", (3.7, (0, 0, 0), (0.0103, 0.0103, 0.0067))),
        ("upper_arm_link", (8.393, (0, 0, 0.28), (0.2269, 0.2269, 0.0151))),
        ("forearm_link", (2.275, (0, 0, 0.25), (0.0494, 0.0494, 0.0040))),
        ("wrist_1_link", (1.219, (0, 0, 0), (0.0021, 0.0021, 0.0021))),
        ("wrist_2_link", (1.219, (0, 0, 0), (0.0021, 0.0021, 0.0021))),
        ("wrist_3_link", (0.1879, (0, 0, 0), (0.00008, 0.00008, 0.00013))), ("tool0", None)]
    body = "".join(f'<link name="{n}">{_inertial(*i) if i else ""}</link>' for n, i in links)
    body += _joint("shoulder_pan_joint", "continuous", "base_link", "shoulder_link", (0, 0, 0.089159), (0, 0, 1))
    body += _joint("shoulder_lift_joint", "revolute", "shoulder_link", "upper_arm_link", (0, 0.13585, 0), (0, 1, 0),
                   (0, half_pi, 0), dyn)
    body += _joint("elbow_joint", "revolute", "upper_arm_link", "forearm_link", (0, -0.1197, 0.425), (0, 1, 0))
    body += _joint("wrist_1_joint", "revolute", "forearm_link", "wrist_1_link", (0, 0, 0.39225), (0, 1, 0),
                   (0, half_pi, 0))
    body += _joint("wrist_2_joint", "revolute", "wrist_1_link", "wrist_2_link", (0, 0.093, 0), (0, 0, 1))
    body += _joint("wrist_3_joint", "continuous", "wrist_2_link", "wrist_3_link", (0, 0, 0.09465), (0, 1, 0))
    body += ('<joint name="ee_fixed_joint" type="fixed"><parent link="wrist_3_link"/><child link="tool0"/>'
             '<origin xyz="0 0.0823 0" rpy="0 0 0"/></joint>')
    folder.mkdir(parents=True, exist_ok=True)
    urdf = folder / "robot.urdf"
    urdf.write_text(f'<?xml version="1.0"?><robot name="ur_type">{body}</robot>')
    gear = {}
    for joint in ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
                  "wrist_3_joint"):
        entry = {"gear_ratio": {"value": 100.0, "source": "test"}, "efficiency_forward": {"value": 0.9, "source": "test"},
                 "efficiency_backward": {"value": 0.85, "source": "test"}}
        if joint != "shoulder_lift_joint":          # that one takes its friction from the URDF's <dynamics>
            entry["coulomb_friction_nm"] = {"value": 0.2, "source": "test"}
        gear[joint] = entry
    (folder / "gearboxes.toml").write_text(tomli_w.dumps(gear))
    return urdf


def _axis(joint, q0, **extra):
    return {"joint": joint, "motor": "msk050b_0600", "drive": "compact_servo_400v", "initial_position_rad": q0,
            "max_velocity_rad_s": 2.5, "max_acceleration_rad_s2": 10.0, "max_jerk_rad_s3": 100.0, **extra}


def _ur_study(tmp_path: Path, urdf: Path) -> Path:
    doc = {"study": {"name": "ur_type"}, "robot": {"model": str(urdf), "locked_configuration": {
        "shoulder_pan_joint": 0.3, "elbow_joint": 1.2, "wrist_1_joint": -1.0, "wrist_2_joint": 0.5}},
           "axes": {"L": _axis("shoulder_lift_joint", -1.2), "W": _axis("wrist_3_joint", 0.0)},
           "simulation": {"start_delay_s": 0.05},
           "moves": [{"targets_rad": {"L": -1.0, "W": 7.0}, "dwell_s": 0.2},       # wrist 3 past a full turn
                     {"targets_rad": {"L": -1.2, "W": 0.5}, "dwell_s": 0.1}]}
    return write_study(tmp_path, doc)


def test_continuous_joints_load_and_simulate_as_multi_turn_axes(tmp_path):
    urdf = ur_type_urdf(tmp_path / "ur")
    study = energyopt.load_study(_ur_study(tmp_path, urdf))
    result = energyopt.simulate(study)
    summary = result.summary()
    assert summary["faults"] == []
    w = study.axis_names.index("W")
    assert result.position[np.argmax(result.time_s > result.move_ends_s[0] + 0.01), w] == pytest.approx(7.0, abs=1e-3)
    assert energy_balance_residual(study, result) <= 1e-6
    for a in summary["axes"].values():
        assert a["energy_j"] == pytest.approx(sum(a[k] for k in ("mechanical_energy_j", "copper_loss_j", "iron_loss_j",
                                                                  "friction_loss_j", "gear_loss_j", "inverter_loss_j",
                                                                  "magnetic_energy_change_j")), rel=1e-9)


def test_continuous_joint_dynamics_equal_pinocchios_own_continuous_joint(tmp_path):
    """The revolute stand-in has the same dynamics as pinocchio's (cos, sin) continuous joint."""
    urdf = ur_type_urdf(tmp_path / "ur")
    ours, _ = load_robot(urdf)
    native = pin.buildModelFromUrdf(str(urdf))
    assert native.nq == 8 and ours.nq == 6 and ours.nv == native.nv == 6
    rng = np.random.default_rng(1)
    d_ours, d_native = ours.createData(), native.createData()
    for _ in range(5):
        angles, v, a = rng.uniform(-7, 7, 6), rng.normal(size=6), rng.normal(size=6)
        q_native = []
        for jid in range(1, native.njoints):
            angle = angles[native.joints[jid].idx_v]
            q_native += [math.cos(angle), math.sin(angle)] if native.joints[jid].nq == 2 else [angle]
        q_native = np.array(q_native)
        np.testing.assert_allclose(pin.rnea(ours, d_ours, angles, v, a), pin.rnea(native, d_native, q_native, v, a),
                                   rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(pin.crba(ours, d_ours, angles), pin.crba(native, d_native, q_native), atol=1e-10)
    # no position limits on the continuous joints, the URDF's on the others
    assert np.isinf(ours.upperPositionLimit[0]) and ours.upperPositionLimit[1] == pytest.approx(6.2832)


def test_urdf_dynamics_friction_unless_the_gearbox_sets_it(tmp_path):
    urdf = ur_type_urdf(tmp_path / "ur")
    study = energyopt.load_study(_ur_study(tmp_path, urdf))
    lift = study.axes[study.axis_names.index("L")].drivetrain
    assert lift.gearbox.viscous_friction_nm_s_per_rad == 0.7 and lift.gearbox.coulomb_friction_nm == 1.5
    assert "URDF" in lift.sources["gearbox.coulomb_friction_nm"]
    wrist = study.axes[study.axis_names.index("W")].drivetrain.gearbox
    assert wrist.coulomb_friction_nm == 0.2                 # the gearboxes file wins where it sets a value
    # and it changes the physics: the same study without the URDF friction needs less energy
    (tmp_path / "plain").mkdir()
    plain = energyopt.load_study(_ur_study(tmp_path / "plain", ur_type_urdf(tmp_path / "ur_plain", friction=False)))
    e_with = energyopt.simulate(study).summary()["axes"]["L"]["friction_loss_j"]
    e_without = energyopt.simulate(plain).summary()["axes"]["L"]["friction_loss_j"]
    assert e_with > e_without + 0.1


MIMIC_URDF = """<robot name="mimic_pair">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.25 0 0"/><mass value="8"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.17" iyz="0" izz="0.17"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.2 0 0"/><mass value="4"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.06"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="100" velocity="5"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.5 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="100" velocity="5"/><mimic joint="j1" multiplier="0.5" offset="0.1"/></joint>
</robot>
"""


def _mimic_robot(tmp_path: Path) -> Path:
    folder = tmp_path / "mimic"
    folder.mkdir()
    (folder / "robot.urdf").write_text(MIMIC_URDF)
    entry = {"gear_ratio": {"value": 80.0, "source": "test"}, "efficiency_forward": {"value": 0.9, "source": "test"},
             "efficiency_backward": {"value": 0.9, "source": "test"}}
    (folder / "gearboxes.toml").write_text(tomli_w.dumps({"j1": entry, "j2": entry}))
    return folder / "robot.urdf"


def test_mimic_joint_follows_its_leader_like_pinocchios_mimic_model(tmp_path):
    urdf = _mimic_robot(tmp_path)
    doc = {"study": {"name": "mimic"}, "robot": {"model": str(urdf)}, "axes": {"A": _axis("j1", -0.3)},
           "simulation": {"start_delay_s": 0.05}, "moves": [{"targets_rad": {"A": 0.8}, "dwell_s": 0.2}]}
    study = energyopt.load_study(write_study(tmp_path, doc))
    mech = study.mechanics
    assert mech.n == 1 and mech.model.nv == 2
    native = pin.buildModelFromUrdf(str(urdf), mimic=True)
    data = native.createData()
    armature = mech.model.armature[0]
    dyn_aba, dyn_terms = mech.symbolic().functions()
    for q in (-0.3, 0.2, 0.8):
        M_native = pin.crba(native, data, np.array([q]))[0, 0] + armature
        g_native = pin.computeGeneralizedGravity(native, data, np.array([q]))[0]
        assert mech.mass_matrix(np.array([q]))[0, 0] == pytest.approx(M_native, rel=1e-10)
        assert mech.gravity_torque(np.array([q]))[0] == pytest.approx(g_native, rel=1e-10, abs=1e-10)
        M_sym, b_sym = dyn_terms([q], [0.7])
        b_native = pin.rnea(native, data, np.array([q]), np.array([0.7]), np.zeros(1))[0]
        assert float(M_sym) == pytest.approx(M_native, rel=1e-10) and float(b_sym) == pytest.approx(b_native, rel=1e-9)
    result = energyopt.simulate(study)
    assert result.summary()["faults"] == []
    assert energy_balance_residual(study, result) <= 1e-6


def test_mimic_joint_cannot_have_a_drive(tmp_path, capsys):
    urdf = _mimic_robot(tmp_path)
    doc = {"study": {"name": "mimic"}, "robot": {"model": str(urdf)}, "axes": {"A": _axis("j2", 0.0)},
           "moves": [{"targets_rad": {"A": 0.2}}]}
    study = write_study(tmp_path, doc)
    assert main(["simulate", str(study), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "j2" in err and "mimics 'j1'" in err and "Traceback" not in err


def test_floating_joint_is_named_in_the_users_words(tmp_path, capsys):
    urdf = tmp_path / "robot" / "robot.urdf"
    urdf.parent.mkdir()
    urdf.write_text(MIMIC_URDF.replace('type="revolute"><parent link="base"/>', 'type="floating"><parent link="base"/>'))
    doc = {"study": {"name": "f"}, "robot": {"model": str(urdf)}, "axes": {"A": _axis("j1", 0.0)}, "moves": []}
    assert main(["simulate", str(write_study(tmp_path, doc)), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(urdf) in err and "joint 'j1': type" in err and "floating" in err
