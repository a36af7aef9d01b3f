"""Studies for robot descriptions nobody here wrote: the URDF files of the ``example-robot-data`` package.

``robot_study(file, folder)`` writes a study that drives up to six movable joints of the file (tree order;
mimic followers, which follow their leader, and joints without range excluded), locks the others at the
middle of their range, and moves each driven joint a little from the middle of its range and back. Drives
are the shipped 400 V estimates with a 100:1 gear (a 6 mm ball screw on a prismatic joint), enough for the gravity load of any of these robots held
on a fixed base. ``native_inverse_dynamics`` computes the driven joints' torques with pinocchio's own model of
the file (its own continuous joints, mimic joints as pinocchio reads them: independent), the reference the
tests hold energyopt's reduced, coupled model against.
"""

from __future__ import annotations

import importlib.metadata as metadata
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import tomli_w

from energyopt.model.mechanics import load_robot

GEAR_RATIO = 100.0
#: a prismatic joint's drive: a ball screw of 6 mm lead, 2 pi / 0.006 m [rad/m]
SCREW_RATIO = 1000.0
MAX_AXES = 6
#: how far each driven joint moves at most [rad or m]
STROKE = 0.05
#: the shipped motor's top speed (msk050b_0600) [rad/s]
MOTOR_SPEED_RAD_S = 628.3185307179587


def published_urdfs() -> list[Path]:
    """Every URDF of the installed example-robot-data package (empty when it is not installed)."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        return []
    return sorted(Path(str(dist.locate_file(f))) for f in dist.files or [] if str(f).endswith(".urdf"))


def pinocchio_reads(path: Path) -> bool:
    try:
        pin.buildModelFromUrdf(str(path))
        return True
    except Exception:       # what pinocchio refuses is no robot description for these tests
        return False


@dataclass(frozen=True)
class RobotCase:
    study: Path
    driven: tuple[str, ...]
    locked: dict[str, float]
    start: dict[str, float]


def _range(model: pin.Model, jid: int) -> tuple[float, float]:
    idx = model.joints[jid].idx_q
    return float(model.lowerPositionLimit[idx]), float(model.upperPositionLimit[idx])


def _middle(lo: float, hi: float) -> float:
    if math.isfinite(lo) and math.isfinite(hi):
        return 0.5 * (lo + hi)
    return min(max(0.0, lo), hi)


def _lock_position(model: pin.Model, jid: int, mimic: dict[str, tuple[str, float, float]]) -> float:
    """The middle of the joint's range, or the first of 11 positions across it that keeps every joint that
    mimics it within that joint's own range (a locked leader places its followers)."""
    lo, hi = _range(model, jid)
    name = model.names[jid]
    candidates = [_middle(lo, hi)] + ([lo + (hi - lo) * k / 10 for k in range(11)] if math.isfinite(hi - lo) else [])
    for q in candidates:
        if all(_range(model, model.getJointId(f))[0] <= m * q + o <= _range(model, model.getJointId(f))[1]
               for f, (leader, m, o) in mimic.items() if leader == name):
            return q
    return candidates[0]


def robot_study(urdf: Path, folder: Path, avoid_links: set[str] = frozenset()) -> RobotCase:
    """A study of ``urdf`` in ``folder`` (see the module docstring); ``driven`` is empty when no joint can
    move (none, or each with an empty range). Joints that move one of ``avoid_links`` are not driven (a link
    the loader refuses to move, see the tests)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model, info = load_robot(urdf)
    followers = set(info.mimic)
    below: dict[int, set[str]] = {}
    for frame in model.frames:
        if frame.type == pin.FrameType.BODY:
            joint = frame.parentJoint
            while joint > 0:
                below.setdefault(joint, set()).add(frame.name)
                joint = model.parents[joint]
    driven, locked, start, speed, ratio = [], {}, {}, {}, {}
    for jid in range(1, model.njoints):
        name = model.names[jid]
        lo, hi = _range(model, jid)
        movable = hi - lo > 4 * STROKE and name not in followers and not (below.get(jid, set()) & avoid_links)
        if movable and len(driven) < MAX_AXES:
            driven.append(name)
            start[name] = _middle(lo, hi)
            limit = float(model.velocityLimit[model.joints[jid].idx_v]) or math.inf
            ratio[name] = SCREW_RATIO if model.joints[jid].shortname().startswith("JointModelP") else GEAR_RATIO
            speed[name] = min(1.0, 0.9 * limit, 0.9 * MOTOR_SPEED_RAD_S / ratio[name])
        elif name not in followers:
            locked[name] = _lock_position(model, jid, info.mimic)
    folder.mkdir(parents=True, exist_ok=True)
    gear = {j: {"gear_ratio": {"value": ratio[j], "source": "test"},
                "efficiency_forward": {"value": 0.9, "source": "test"},
                "efficiency_backward": {"value": 0.9, "source": "test"}} for j in driven}
    (folder / "gearboxes.toml").write_text(tomli_w.dumps(gear))
    axes = {f"J{k}": {"joint": j, "motor": "msk050b_0600", "drive": "compact_servo_400v",
                      "initial_position_rad": start[j], "max_velocity_rad_s": speed[j], "max_acceleration_rad_s2": 10.0,
                      "max_jerk_rad_s3": 200.0} for k, j in enumerate(driven)}
    # a joint the URDF lets move slowly moves less, so that every move is short
    out = {f"J{k}": start[j] + min(STROKE, 0.1 * speed[j]) for k, j in enumerate(driven)}
    back = {f"J{k}": start[j] for k, j in enumerate(driven)}
    doc = {"study": {"name": urdf.stem}, "robot": {"model": str(urdf), "gearboxes": "gearboxes.toml",
                                                  "locked_configuration": locked},
           "axes": axes, "simulation": {"start_delay_s": 0.02},
           "moves": [{"targets_rad": out, "dwell_s": 0.03}, {"targets_rad": back, "dwell_s": 0.03}]}
    study = folder / "study.toml"
    study.write_text(tomli_w.dumps(doc))
    return RobotCase(study, tuple(driven), locked, start)


def native_inverse_dynamics(urdf: Path, case: RobotCase, mimic: dict[str, tuple[str, float, float]],
                            armature: dict[str, float], q: np.ndarray, v: np.ndarray, a: np.ndarray,
                            model: pin.Model | None = None) -> np.ndarray:
    """Driven joints' torques from pinocchio's own model of ``urdf`` (or ``model``): every joint at its locked,
    driven or mimic position (continuous joints as pinocchio's cos/sin pair), the torque of a mimic follower
    added to its leader's times the multiplier, plus armature * a."""
    model = model if model is not None else pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    values = {**case.locked, **dict(zip(case.driven, q))}
    rates = dict(zip(case.driven, v))
    accels = dict(zip(case.driven, a))
    for follower, (leader, m, o) in mimic.items():
        values[follower] = m * values.get(leader, 0.0) + o
        rates[follower], accels[follower] = m * rates.get(leader, 0.0), m * accels.get(leader, 0.0)
    qf, vf, af = pin.neutral(model), np.zeros(model.nv), np.zeros(model.nv)
    for jid in range(1, model.njoints):
        joint, name = model.joints[jid], model.names[jid]
        if joint.nq == 2:                                   # pinocchio's continuous joint: (cos, sin)
            qf[joint.idx_q:joint.idx_q + 2] = (math.cos(values.get(name, 0.0)), math.sin(values.get(name, 0.0)))
        else:
            qf[joint.idx_q] = values.get(name, 0.0)
        vf[joint.idx_v], af[joint.idx_v] = rates.get(name, 0.0), accels.get(name, 0.0)
    tau = pin.rnea(model, data, qf, vf, af)
    out = np.array([tau[model.joints[model.getJointId(j)].idx_v] for j in case.driven])
    for follower, (leader, m, _) in mimic.items():
        if leader in case.driven:
            out[case.driven.index(leader)] += m * tau[model.joints[model.getJointId(follower)].idx_v]
    return out + np.array([armature[j] for j in case.driven]) * np.asarray(a)
