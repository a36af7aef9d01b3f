"""Rigid multibody model of the machine: URDF -> pinocchio, payload, locked joints, reflected rotor inertia.

The simulator's state is the reduced model (actuated joints only, the others locked at
their given positions, their links merged into the parents by pinocchio). Rotor and gear-input inertia
reflected through the gear ((J_rotor + J_gear) * N**2) is carried as pinocchio ``armature``.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..caches import remember
from ..errors import InputError
from .mjcf import load_mjcf
from .urdf import InertiaNote, UrdfInfo, check_urdf

SUPPORTED_JOINTS = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelPX", "JointModelPY",
                    "JointModelPZ", "JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"}


@dataclass(frozen=True)
class Payload:
    """A rigid payload fixed to a frame: mass [kg], centre of mass [m] and principal inertia
    about the centre of mass [kg m^2], both in the frame's axes."""

    frame: str
    mass_kg: float
    center_of_mass_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia_kg_m2: tuple[float, float, float] = (0.0, 0.0, 0.0)


def load_urdf(path: Path) -> pin.Model:
    """Parse a URDF into a pinocchio model; parse errors become :class:`InputError`."""
    return load_robot(path)[0]


def load_robot(path: Path) -> tuple[pin.Model, UrdfInfo]:
    """The pinocchio model of a URDF (or of an MJCF ``.xml`` file, :mod:`energyopt.model.mjcf`) and what the
    file says beyond it (friction, mimic joints, inertias no rigid body has).

    The file is first checked as data (:func:`energyopt.model.urdf.check_urdf`): pinocchio's parser
    silently drops values it cannot read, so nothing reaches it unchecked. Continuous joints become
    revolute joints without position limits, and so do joints whose file gives lower > upper (see
    :meth:`UrdfInfo.pinocchio_xml`, which also leaves out the geometry)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(str(path), "", "robot model file not found")
    try:
        key = (str(path.resolve()), hashlib.blake2b(path.read_bytes(), digest_size=16).digest())
    except OSError:
        key = None
    if key is not None and key in _PARSED:      # the same file's content, parsed before: a copy of its model
        model, info = _PARSED[key]
        return pin.Model(model), info
    model, info = _parse_robot(path)
    if key is not None:
        remember(_PARSED, key, (pin.Model(model), info), limit=32)
    return model, info


#: robot files parsed in this process, by resolved path and content hash: (model, info)
_PARSED: dict = {}


def _parse_robot(path: Path) -> tuple[pin.Model, UrdfInfo]:
    """:func:`load_robot`'s work on a file not parsed before."""
    if path.suffix.lower() == ".xml" and _root_tag(path) != "robot":      # a URDF saved as .xml stays a URDF
        return _separate_frame_names(*load_mjcf(path))
    info = check_urdf(path)
    try:
        model = pin.buildModelFromXML(info.pinocchio_xml())
    except Exception as exc:  # pinocchio raises ValueError/RuntimeError with long messages
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(str(path), "", f"not a valid URDF ({message})") from None
    for name in info.unlimited:
        idx = model.joints[model.getJointId(name)].idx_q
        model.lowerPositionLimit[idx] = -np.inf
        model.upperPositionLimit[idx] = np.inf
    return _separate_frame_names(model, info)


def _root_tag(path: Path) -> str | None:
    """The root element's tag of an XML file, read from its first element only (None if it is no XML)."""
    try:
        for _, element in ET.iterparse(path, events=("start",)):
            return element.tag
    except (ET.ParseError, OSError, RecursionError, ValueError):
        return None
    return None


#: the frame name of a link that has a joint's name (URDF and MJCF allow it; pinocchio's reduced model does not)
LINK_FRAME_SUFFIX = ":link"


def _separate_frame_names(model: pin.Model, info: UrdfInfo) -> tuple[pin.Model, UrdfInfo]:
    """A link frame with a joint's name (a moving or a fixed joint's) is renamed ``<name>:link``: pinocchio's
    buildReducedModel cannot tell the two frames apart ("Several frames match the filter"). The joint's frame
    keeps the name (in a URDF it is where the joint's child link is); :func:`frame_id` finds the link by either."""
    joints = set(model.names) | {f.name for f in model.frames if f.type == pin.FrameType.FIXED_JOINT}
    renamed = {}
    for k in range(len(model.frames)):
        frame = model.frames[k]
        if frame.type == pin.FrameType.BODY and frame.name in joints:
            renamed[frame.name] = frame.name + LINK_FRAME_SUFFIX
            frame.name = renamed[frame.name]
            model.frames[k] = frame
    if renamed:
        notes = {renamed.get(link, link): dataclasses.replace(note, link=renamed.get(link, link))
                 for link, note in info.inertia_notes.items()}
        info = dataclasses.replace(info, inertia_notes=notes)
    return model, info


def _check_locked_follower(origin: str, robot_file: str, follower: str, rule: tuple[str, float, float],
                           locked: dict[str, float], actuated: list[str]) -> None:
    """A mimic joint listed in the locked configuration: accepted where its value is the one its locked leader
    gives it (within 1e-9: it says nothing new), refused naming both joints otherwise."""
    leader, multiplier, offset = rule
    field = f"robot.locked_configuration.{follower}"
    if leader in actuated:
        raise InputError(origin, field, f"this joint mimics {leader!r} in {robot_file or 'the URDF'}, which is driven: "
                         f"its position follows {leader!r}'s; allowed: leave it out")
    expected = multiplier * locked.get(leader, 0.0) + offset
    if abs(locked[follower] - expected) > 1e-9:
        raise InputError(origin, field, f"is {locked[follower]:.10g}, but this joint mimics {leader!r} in "
                         f"{robot_file or 'the URDF'}, which puts it at {expected:.10g} ({multiplier:g} x {leader} "
                         f"{locked.get(leader, 0.0):.10g} + {offset:g}); allowed: {expected:.10g}, or leave it out")


def _checked_joints(model: pin.Model, mimic: dict, actuated_joints: list[str], locked_positions: dict[str, float],
                    origin: str, robot_file: str) -> dict[str, float]:
    """The driven and locked joints checked against the model (names, types, mimic joints); the locked positions
    without the mimic joints the study lists where their leader puts them (_check_locked_follower)."""
    for follower, (leader, _, _) in mimic.items():
        if follower in actuated_joints:
            raise InputError(origin, follower, f"this joint mimics {leader!r} in {robot_file or 'the URDF'} and "
                             f"cannot have a drive of its own; allowed: drive {leader!r}, which it follows")
        if follower in locked_positions:
            _check_locked_follower(origin, robot_file, follower, mimic[follower], locked_positions, actuated_joints)
            locked_positions = {j: v for j, v in locked_positions.items() if j != follower}
        if leader in mimic:
            raise InputError(origin, follower, f"mimics {leader!r}, which mimics {mimic[leader][0]!r} itself; "
                             "allowed: a leader that is not a mimic joint")
    names = list(model.names)
    for joint in list(actuated_joints) + list(locked_positions):
        if joint not in names or joint == "universe":
            movable = [n for n, j in zip(names[1:], list(model.joints)[1:])]
            raise InputError(origin, joint, f"no such joint in the robot; its joints are: {', '.join(movable)}")
    for jid in range(1, model.njoints):
        kind = model.joints[jid].shortname()
        if kind not in SUPPORTED_JOINTS:   # check_urdf admits only revolute, continuous, prismatic, fixed
            raise InputError(origin, model.names[jid], f"joint type {kind} is not supported; allowed: revolute, "
                             "continuous, prismatic")
    return locked_positions


def _add_payload(model: pin.Model, payload: Payload, origin: str) -> None:
    """The payload's inertia added to the body of its frame (its frame's placement applied)."""
    if not model.existFrame(payload.frame):
        frames = [f.name for f in model.frames]
        raise InputError(origin, "robot.payload.frame", f"no frame {payload.frame!r}; frames are: {', '.join(frames)}")
    frame = model.frames[frame_id(model, payload.frame)]
    inertia = pin.Inertia(payload.mass_kg, np.array(payload.center_of_mass_m, dtype=float),
                          np.diag(np.array(payload.inertia_kg_m2, dtype=float)))
    model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + frame.placement.act(inertia)


def frame_id(model: pin.Model, name: str) -> int:
    """The frame called ``name``: the link's where a fixed joint has the same name (its frame is where the joint's
    child link starts), the moving joint's where one has it (it is where its child link is), else the one frame."""
    if model.existFrame(name, pin.FrameType.FIXED_JOINT) and model.existFrame(name + LINK_FRAME_SUFFIX,
                                                                               pin.FrameType.BODY):
        return model.getFrameId(name + LINK_FRAME_SUFFIX, pin.FrameType.BODY)
    if model.existFrame(name, pin.FrameType.BODY):
        return model.getFrameId(name, pin.FrameType.BODY)
    return model.getFrameId(name)


def check_moving_inertias(model: pin.Model, moving_ids: list[int], notes: dict[str, InertiaNote], strict: bool,
                          robot_file: str) -> None:
    """Links whose inertia no rigid body has (URDF/MJCF rounding beyond the tolerance, CAD exports), judged
    where it matters: a link that does not move with a driven joint does not enter the dynamics and is accepted.
    A moving link with a negative principal moment is refused (its mass matrix can lose definiteness); one that
    breaks the triangle inequality gets one warning (the dynamics may be unphysical), or is refused with
    ``robot.strict_inertia = true``."""
    moving = set(moving_ids)
    for link, note in notes.items():
        if not model.existFrame(link, pin.FrameType.BODY):
            continue
        joint = model.frames[model.getFrameId(link, pin.FrameType.BODY)].parentJoint
        chain = []
        while joint > 0:
            chain.append(joint)
            joint = model.parents[joint]
        driven = [model.names[j] for j in chain if j in moving]
        if not driven:
            continue
        if strict or note.kind == "indefinite":
            allowed = "" if note.kind == "indefinite" else "; allowed: moments a rigid body can have " \
                "(robot.strict_inertia = true)"
            raise InputError(robot_file, f"link {link!r}: inertia", f"{note.describe()}{allowed} (it moves with "
                             f"joint {driven[0]!r})")
        warnings.warn(f"{robot_file}: link {link!r}: {note.describe()}; it moves with joint {driven[0]!r}, so the "
                      "dynamics may be unphysical (robot.strict_inertia = true refuses it)", RuntimeWarning,
                      stacklevel=3)


def apply_inertia_correction(model: pin.Model, joint: str, change: np.ndarray, origin: str) -> None:
    """Add ``change`` (10 dynamic parameters: m, m c, I about the joint's frame, pinocchio's order) to the body
    ``joint`` moves in the reduced model (the link with the locked links and the payload it carries:
    ``robot.inertia_corrections``, written by ``energyopt identify``); the corrected body must be one a mass
    distribution can have (its pseudo-inertia positive semidefinite)."""
    field = f"robot.inertia_corrections.{joint}"
    if not model.existJointName(joint):
        raise InputError(origin, field, f"no moving joint {joint!r}; allowed: the axes' joints "
                         f"({', '.join(list(model.names)[1:])})")
    jid = model.getJointId(joint)
    total = model.inertias[jid].toDynamicParameters() + change
    m, h = total[0], total[1:4]
    I = np.array([[total[4], total[5], total[7]], [total[5], total[6], total[8]], [total[7], total[8], total[9]]])
    J = np.block([[0.5 * np.trace(I) * np.eye(3) - I, h[:, None]], [h[None, :], np.array([[m]])]])
    if not m > 0 or np.min(np.linalg.eigvalsh(J)) < -1e-9 * max(1.0, float(np.max(np.abs(J)))):
        raise InputError(origin, field, "gives the body inertial parameters no mass distribution can have (its "
                         "pseudo-inertia is not positive semidefinite); allowed: a change that keeps the body a body")
    model.inertias[jid] = pin.Inertia.FromDynamicParameters(total)


class Mechanics:
    """Reduced pinocchio model of the actuated joints, with payload and reflected rotor inertia.

    Parameters
    ----------
    full_model :
        The robot as parsed from its URDF (all joints).
    actuated_joints :
        Names of the joints that have a drive, in any order; internally they are kept in
        the model's tree order (``self.joint_names``).
    locked_positions :
        Positions of the other joints [rad or m]; missing ones are locked at 0.
    armature_kg_m2 :
        Joint-side reflected rotor inertia per actuated joint name, J_rotor * N**2.
    payload :
        Optional payload.
    origin :
        File name used in error messages.
    """

    def __init__(self, full_model: pin.Model, actuated_joints: list[str], locked_positions: dict[str, float],
                 armature_kg_m2: dict[str, float], payload: Payload | None, origin: str,
                 gravity_m_s2: tuple[float, float, float] = (0.0, 0.0, -9.81),
                 mimic: dict[str, tuple[str, float, float]] | None = None,
                 inertia_notes: dict[str, InertiaNote] | None = None, strict_inertia: bool = False,
                 robot_file: str = "", inertia_corrections: dict[str, tuple[float, ...]] | None = None):
        model = full_model.copy()
        mimic = dict(mimic or {})
        locked_positions = _checked_joints(model, mimic, actuated_joints, locked_positions, origin, robot_file)
        model.gravity = pin.Motion(np.array(gravity_m_s2, dtype=float), np.zeros(3))
        if payload is not None:
            _add_payload(model, payload, origin)
        self.full_model = model
        q_full = self._locked_configuration(model, mimic, actuated_joints, locked_positions, origin)
        self.q_full_reference = q_full
        actuated_ids = sorted(model.getJointId(j) for j in actuated_joints)
        followers = {f: m for f, m in mimic.items() if m[0] in actuated_joints}
        kept_ids = sorted(actuated_ids + [model.getJointId(f) for f in followers])
        check_moving_inertias(model, kept_ids, inertia_notes or {}, strict_inertia, robot_file or origin)
        locked_ids = [jid for jid in range(1, model.njoints) if jid not in kept_ids]
        try:
            self.model = pin.buildReducedModel(model, locked_ids, q_full) if locked_ids else model.copy()
        except (ValueError, RuntimeError) as exc:   # pinocchio's own checks, e.g. frames it cannot tell apart
            message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InputError(origin, "robot.locked_configuration", f"pinocchio cannot lock the other joints of "
                             f"this robot ({message})") from None
        self.joint_names = [model.names[jid] for jid in actuated_ids]
        for joint, change in (inertia_corrections or {}).items():   # on the moving bodies as they are here
            apply_inertia_correction(self.model, joint, np.asarray(change, dtype=float), origin)
        self.data = self.model.createData()
        kept = [model.names[jid] for jid in kept_ids]
        self._couple(kept, followers, armature_kg_m2)
        driven = [kept.index(j) for j in self.joint_names]
        self.lower_limits = np.array(self.model.lowerPositionLimit, dtype=float)[driven]
        self.upper_limits = np.array(self.model.upperPositionLimit, dtype=float)[driven]
        self.velocity_limits = np.array(self.model.velocityLimit, dtype=float)[driven]

    def _locked_configuration(self, model: pin.Model, mimic: dict, actuated_joints: list[str],
                              locked_positions: dict[str, float], origin: str) -> np.ndarray:
        """The full model's configuration with the locked joints where the study puts them, and each mimic joint
        whose leader is locked where the leader puts it (each within its limits)."""
        q_full = pin.neutral(model)
        for joint, value in locked_positions.items():
            jid = model.getJointId(joint)
            self._check_limit(model, jid, value, origin, f"robot.locked_configuration.{joint}")
            q_full[model.joints[jid].idx_q] = value
        for follower, (leader, multiplier, offset) in mimic.items():
            if leader not in actuated_joints:
                value = multiplier * q_full[model.joints[model.getJointId(leader)].idx_q] + offset
                self._check_limit(model, model.getJointId(follower), value, origin,
                                  f"robot.locked_configuration.{leader} (joint {follower!r} mimics it)")
                q_full[model.joints[model.getJointId(follower)].idx_q] = value
        return q_full

    def _couple(self, kept: list[str], followers: dict, armature_kg_m2: dict[str, float]) -> None:
        """Driven coordinates -> model coordinates, q_model = selection q + offset (identity without mimic
        joints), and each kept joint's armature."""
        self.selection = np.zeros((len(kept), len(self.joint_names)))
        self.offset = np.zeros(len(kept))
        for row, joint in enumerate(kept):
            if joint in followers:
                leader, multiplier, offset = followers[joint]
                self.selection[row, self.joint_names.index(leader)] = multiplier
                self.offset[row] = offset
            else:
                self.selection[row, self.joint_names.index(joint)] = 1.0
            self.model.armature[row] = float(armature_kg_m2.get(joint, 0.0))
        self.coupled = bool(followers)

    @staticmethod
    def _check_limit(model: pin.Model, jid: int, value: float, origin: str, field: str) -> None:
        idx = model.joints[jid].idx_q
        lo, hi = model.lowerPositionLimit[idx], model.upperPositionLimit[idx]
        if not lo <= value <= hi:
            raise InputError(origin, field, f"is {value:g}; allowed: within the joint limits [{lo:g}, {hi:g}]")

    @property
    def n(self) -> int:
        """Number of driven coordinates (axes)."""
        return len(self.joint_names)

    @functools.cached_property
    def fingerprint(self) -> str:
        """A hash of everything the dynamics depend on (tree, joint kinds and axes, placements, inertias,
        armature, gravity, the mimic coupling): two mechanics with equal fingerprints move alike."""
        return self._hash(armature=True)

    @functools.cached_property
    def rigid_fingerprint(self) -> str:
        """:attr:`fingerprint` without the armature: the compiled step takes the reflected rotors as a
        parameter, so mechanics that differ only in their motors or gears share one step."""
        return self._hash(armature=False)

    def _hash(self, armature: bool) -> str:
        from .symbolic_dynamics import joint_axis_and_kind

        model = self.model
        parts = [repr(model.nq), repr(list(model.names)),
                 repr(np.array(model.armature).tolist()) if armature else "rigid",
                 repr(np.array(model.gravity.linear).tolist()), repr(self.selection.tolist()),
                 repr(self.offset.tolist()), repr(list(model.parents))]
        for jid in range(1, model.njoints):
            parts.append(model.joints[jid].shortname())
            axis, kind = joint_axis_and_kind(model.joints[jid])     # an unaligned joint's axis is not in its name
            parts.append(repr((kind, np.asarray(axis, dtype=float).round(15).tolist())))
            parts.append(repr(np.array(model.jointPlacements[jid].homogeneous).round(15).tolist()))
            inertia = model.inertias[jid]
            parts.append(repr([inertia.mass, np.array(inertia.lever).tolist(), np.array(inertia.inertia).tolist()]))
        return hashlib.sha256("|".join(parts).encode()).hexdigest()

    def symbolic(self):
        """The casadi dynamics of these mechanics (driven coordinates, mimic joints following)."""
        from .symbolic_dynamics import SymbolicDynamics
        return SymbolicDynamics(self.model, self.selection if self.coupled else None, self.offset)

    def model_coordinates(self, q: np.ndarray) -> np.ndarray:
        """Positions of the model's joints (mimic joints included) for driven positions q."""
        return self.selection @ np.asarray(q, dtype=float) + self.offset

    # -- numeric helpers (reference implementations with pinocchio, driven coordinates) ---------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q) including armature [kg m^2 or kg]."""
        M = pin.crba(self.model, self.data, self.model_coordinates(q))
        M = np.triu(M) + np.triu(M, 1).T
        return self.selection.T @ M @ self.selection

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Kinetic energy of links and rotors 0.5 v^T M(q) v for samples (N, n) [J]."""
        q = np.atleast_2d(q)
        v = np.atleast_2d(v)
        return np.array([0.5 * vk @ self.mass_matrix(qk) @ vk for qk, vk in zip(q, v)])

    def potential_energy(self, q: np.ndarray) -> np.ndarray:
        """Gravitational potential energy for samples (N, n) [J] (pinocchio)."""
        q = np.atleast_2d(q)
        return np.array([pin.computePotentialEnergy(self.model, self.data, self.model_coordinates(qk)) for qk in q])

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Joint torques (N, n) from pinocchio RNEA (which includes armature * a) [N m or N]."""
        q, v, a = (np.atleast_2d(x) for x in (q, v, a))
        S = self.selection
        out = np.empty_like(q)
        for k in range(q.shape[0]):
            out[k] = S.T @ pin.rnea(self.model, self.data, self.model_coordinates(q[k]), S @ v[k], S @ a[k])
        return out

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """Static joint torque that holds the machine at q [N m]."""
        return self.selection.T @ pin.computeGeneralizedGravity(self.model, self.data, self.model_coordinates(q))

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint accelerations (pinocchio ABA; with mimic joints M(q)^-1 (tau - b) of the coupled system)."""
        q, v, tau = (np.asarray(x, float) for x in (q, v, tau))
        if not self.coupled:
            return pin.aba(self.model, self.data, q, v, tau).copy()
        bias = self.selection.T @ pin.rnea(self.model, self.data, self.model_coordinates(q), self.selection @ v,
                                           np.zeros(self.model.nv))
        return np.linalg.solve(self.mass_matrix(q), tau - bias)
