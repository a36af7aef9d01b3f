"""Robot files users bring (issue 31): published URDFs of two collections nobody here wrote (example-robot-data's
and gym-ignition-models', the Gazebo models), changed the ways published files differ from the URDF convention,
still load, and their dynamics are pinocchio's own model of the unchanged file. Geometry is never judged.

The four ways: a blank line before the XML declaration, a mesh ``scale`` of four numbers, a fixed joint named
like its parent link (two frames of one name; pinocchio's reduced model cannot tell them apart), and
``lower > upper`` (some simulators' "no limit"). And a locked mimic joint listed at the position its leader gives
it: accepted; at another position: refused naming both joints.
"""

from __future__ import annotations

import importlib.metadata as metadata
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

import energyopt
from energyopt.model.mechanics import load_robot
from energyopt.paths import published_robots
from published import native_inverse_dynamics, robot_study


def _gazebo_panda() -> Path | None:
    try:
        dist = metadata.distribution("gym-ignition-models")
    except metadata.PackageNotFoundError:
        return None
    return next((Path(str(dist.locate_file(f))) for f in dist.files or [] if str(f).endswith("panda/panda.urdf")), None)


def _files() -> dict[str, Path]:
    found = {"example-robot-data:ur5": published_robots().get("ur5"), "gym-ignition-models:panda": _gazebo_panda()}
    return {name: path for name, path in found.items() if path is not None}


FILES = _files()
pytestmark = pytest.mark.skipif(len(FILES) < 2, reason="example-robot-data and gym-ignition-models are in the "
                                                       "test extra")


def _blank_line(text: str) -> str:
    return "\n\n" + text if text.lstrip().startswith("<?xml") else "\n<?xml version=\"1.0\"?>\n" + text


def _mesh_scale_of_four(text: str) -> str:
    edited, n = re.subn(r"<mesh filename=\"([^\"]+)\"(\s*scale=\"[^\"]*\")?", r'<mesh filename="\1" scale="1 1 1 1"',
                        text)
    assert n > 0
    return edited


def _fixed_joint_named_like_its_parent(text: str) -> str:
    """The first fixed joint renamed after its parent link (two frames of that name)."""
    joint = re.search(r'<joint name="([^"]+)" type="fixed">.*?<parent link="([^"]+)"', text, re.S)
    return text.replace(f'<joint name="{joint.group(1)}"', f'<joint name="{joint.group(2)}"', 1)


def _reversed_limit(text: str) -> str:
    """The first revolute joint's limits written lower > upper."""
    joint = re.search(r'<joint name="[^"]+" type="revolute">.*?</joint>', text, re.S).group(0)
    limit = re.search(r'lower="([^"]+)" upper="([^"]+)"', joint)
    return text.replace(joint, joint.replace(limit.group(0), 'lower="1.0" upper="-1.0"'), 1)


CHANGES = {"blank_line": _blank_line, "mesh_scale_of_four": _mesh_scale_of_four,
           "fixed_joint_named_like_its_parent": _fixed_joint_named_like_its_parent, "lower_above_upper": _reversed_limit}


@pytest.mark.parametrize("change", sorted(CHANGES))
@pytest.mark.parametrize("name", sorted(FILES))
def test_a_published_file_changed_as_users_files_are_loads_with_pinocchios_dynamics(name, change, tmp_path, capfd,
                                                                                    monkeypatch):
    monkeypatch.setenv("ENERGYOPT_NO_COMPILE", "1")
    original = FILES[name]
    changed = tmp_path / original.name
    changed.write_text(CHANGES[change](original.read_text()))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_robot(changed)                              # first: a file's warning is said once per process
        case = robot_study(changed, tmp_path / "case")
        study = energyopt.load_study(case.study)
    quiet = capfd.readouterr()
    assert "Error" not in quiet.err and "Error" not in quiet.out       # urdfdom reads no geometry, says nothing
    _, info = load_robot(original)
    armature = {a.joint: a.drivetrain.motor.rotor_inertia_kg_m2 * a.drivetrain.gearbox.gear_ratio ** 2
                for a in study.axes}
    rng = np.random.default_rng(31)
    mech = study.mechanics
    for _ in range(3):
        q = rng.uniform(-0.5, 0.5, mech.n) + np.array([case.start[j] for j in case.driven])
        v, a = rng.normal(size=mech.n), rng.normal(size=mech.n)
        theirs = native_inverse_dynamics(original, case, info.mimic, armature, q, v, a)
        np.testing.assert_allclose(mech.inverse_dynamics(q, v, a)[0], theirs, rtol=1e-9,
                                   atol=1e-9 * max(1.0, float(np.max(np.abs(theirs)))))
    result = energyopt.simulate(study)
    assert result.ok
    if change == "lower_above_upper":
        joint = re.search(r'<joint name="([^"]+)" type="revolute">', original.read_text()).group(1)
        said = [str(w.message) for w in caught if "no position limit" in str(w.message)]
        assert said and joint in said[0]
        if joint in mech.joint_names:
            k = mech.joint_names.index(joint)
            assert mech.lower_limits[k] == -np.inf and mech.upper_limits[k] == np.inf


def _mimic_case(tmp_path: Path):
    """A published file with a mimic joint (example-robot-data's panda: finger_joint2 mimics finger_joint1), the
    fingers locked."""
    urdf = published_robots().get("panda")
    if urdf is None:
        pytest.skip("no panda in this example-robot-data")
    _, info = load_robot(urdf)
    follower, (leader, multiplier, offset) = next(iter(info.mimic.items()))
    case = robot_study(urdf, tmp_path / "case")
    assert leader in case.locked and follower not in case.locked and follower not in case.driven
    return case, follower, leader, multiplier * case.locked[leader] + offset


def test_a_locked_mimic_joint_at_its_leaders_position_is_accepted(tmp_path):
    case, follower, leader, value = _mimic_case(tmp_path)
    plain = energyopt.load_study(case.study)
    listed = plain.with_changes({f"robot.locked_configuration.{follower}": value})
    q = np.array([case.start[j] for j in case.driven])
    rng = np.random.default_rng(5)
    v, a = rng.normal(size=q.size), rng.normal(size=q.size)
    np.testing.assert_array_equal(listed.mechanics.inverse_dynamics(q, v, a)[0],
                                  plain.mechanics.inverse_dynamics(q, v, a)[0])
    assert plain.with_changes({f"robot.locked_configuration.{follower}": value + 5e-10}) is not None   # within 1e-9


def test_a_locked_mimic_joint_elsewhere_is_refused_naming_both_joints(tmp_path):
    case, follower, leader, value = _mimic_case(tmp_path)
    plain = energyopt.load_study(case.study)
    with pytest.raises(energyopt.InputError) as info:
        plain.with_changes({f"robot.locked_configuration.{follower}": value + 1e-3})
    message = str(info.value)
    assert follower in message and leader in message and f"{value:.10g}" in message
