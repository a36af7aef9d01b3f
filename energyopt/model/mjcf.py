"""MJCF (MuJoCo XML) robot models, read through pinocchio's MJCF reader and checked as the URDF ones are.

pinocchio reads MJCF itself (``buildModelFromMJCF``: bodies, hinge and slide joints, explicit inertials or
inertia computed from the geoms' density, ``compiler angle``). Checked here, before a study uses the model:
the file is XML with a ``<mujoco>`` root and of bounded size; the joints are ones a fixed-base machine has
(hinge, slide: no free or ball joint); every body's mass, centre of mass and inertia are finite and within the
documented bounds, with the same rigid-body test as a URDF link (:func:`energyopt.model.urdf.inertia_note`).
A joint's ``damping`` and ``frictionloss`` are its viscous and Coulomb friction, as a URDF's ``<dynamics>``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import InputError
from .urdf import (MAX_INERTIA_KG_M2, MAX_MASS_KG, MAX_OFFSET_M, InertiaNote, UrdfInfo, UrdfJoint, decimal_number,
                   inertia_note, read_xml, warn_once)

#: pinocchio's joint models of MJCF hinge and slide joints (any axis)
_KINDS = {**dict.fromkeys(("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"), "revolute"),
          **dict.fromkeys(("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"),
                          "prismatic")}


def _read_xml(path: Path) -> ET.Element:
    root = read_xml(path, "MJCF file", "mujoco")
    for joint in root.iter("joint"):
        kind = joint.get("type", "hinge")
        if kind in ("free", "ball"):
            raise InputError(str(path), f"joint {joint.get('name', '?')!r}: type", f"is {kind!r}, which energyopt does "
                             "not model (a fixed-base machine); allowed: hinge, slide")
    for free in root.iter("freejoint"):
        raise InputError(str(path), f"freejoint {free.get('name', '?')!r}", "a free body is no drive; allowed: hinge "
                         "and slide joints (a fixed-base machine)")
    _check_values(root, path)
    return root


#: numeric attributes read as data: (element, attribute, count, lowest value); pinocchio's reader turns some
#: bad ones into other values silently (a negative mass becomes 0 and the centre of mass is lost)
_ATTRIBUTES = (("inertial", "mass", 1, 0.0), ("inertial", "pos", 3, None), ("inertial", "quat", 4, None),
               ("inertial", "diaginertia", 3, 0.0), ("inertial", "fullinertia", 6, None),
               ("body", "pos", 3, None), ("body", "quat", 4, None), ("joint", "range", 2, None),
               ("joint", "axis", 3, None), ("joint", "damping", 1, 0.0), ("joint", "frictionloss", 1, 0.0),
               ("joint", "armature", 1, 0.0), ("geom", "mass", 1, 0.0), ("geom", "density", 1, 0.0))


def _check_values(root: ET.Element, path: Path) -> None:
    for tag, attribute, count, lowest in _ATTRIBUTES:
        for element in root.iter(tag):
            text = element.get(attribute)
            if text is None:
                continue
            where = f"{tag} {element.get('name', '?')!r}" if tag != "inertial" else "inertial"
            parts = text.split()
            if len(parts) != count:
                raise InputError(str(path), f"{where}: {attribute}", f"is {text!r}; allowed: {count} numbers")
            values = [decimal_number(p, path, where, attribute) for p in parts]
            if lowest is not None and min(values) < lowest:
                raise InputError(str(path), f"{where}: {attribute}", f"is {text!r}; allowed: >= {lowest:g}")
            if tag == "inertial" and attribute == "mass" and values[0] > MAX_MASS_KG:
                raise InputError(str(path), f"{where}: mass", f"is {text!r}; allowed: <= {MAX_MASS_KG:g} kg")


def _check_body(model: pin.Model, jid: int, name: str, path: Path) -> InertiaNote | None:
    inertia = model.inertias[jid]
    where = f"body {name!r}"
    mass, lever, tensor = float(inertia.mass), np.array(inertia.lever), np.array(inertia.inertia)
    if not (np.isfinite(mass) and 0.0 <= mass <= MAX_MASS_KG):
        raise InputError(str(path), f"{where}: mass", f"is {mass:g} kg; allowed: >= 0 and <= {MAX_MASS_KG:g} kg")
    if not (np.all(np.isfinite(lever)) and np.max(np.abs(lever)) <= MAX_OFFSET_M):
        raise InputError(str(path), f"{where}: inertial pos", f"is {lever.tolist()}; allowed: each |value| <= "
                         f"{MAX_OFFSET_M:g} m")
    if not (np.all(np.isfinite(tensor)) and np.max(np.abs(tensor)) <= MAX_INERTIA_KG_M2):
        raise InputError(str(path), f"{where}: inertia", f"is {tensor.tolist()}; allowed: finite, each |value| <= "
                         f"{MAX_INERTIA_KG_M2:g} kg m^2")
    return inertia_note(name, tensor)


def load_mjcf(path: Path) -> tuple[pin.Model, UrdfInfo]:
    """The pinocchio model of an MJCF file and its joints' friction (as :func:`load_robot` gives for a URDF);
    :class:`InputError` naming the file, the body or joint and the value for anything a study cannot use."""
    path = Path(path)
    _read_xml(path)
    try:
        model = pin.buildModelFromMJCF(str(path))
    except Exception as exc:  # pinocchio raises ValueError/RuntimeError with long messages
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(str(path), "", f"not a valid MJCF file ({message})") from None
    bodies = {f.parentJoint: f.name for f in model.frames if f.type == pin.FrameType.BODY}
    joints: dict[str, UrdfJoint] = {}
    notes: dict[str, InertiaNote] = {}
    for jid in range(1, model.njoints):
        name, kind = model.names[jid], _KINDS.get(model.joints[jid].shortname())
        if kind is None:
            raise InputError(str(path), f"joint {name!r}", f"pinocchio reads it as {model.joints[jid].shortname()}; "
                             "allowed: hinge and slide joints")
        lo, hi = model.lowerPositionLimit[model.joints[jid].idx_q], model.upperPositionLimit[model.joints[jid].idx_q]
        if not lo <= hi:
            raise InputError(str(path), f"joint {name!r}: range", f"[{lo:g}, {hi:g}]; allowed: lower <= upper")
        idx_v = model.joints[jid].idx_v
        damping, friction = float(model.damping[idx_v]), float(model.friction[idx_v])
        if damping < 0 or friction < 0:
            raise InputError(str(path), f"joint {name!r}: damping, frictionloss", "allowed: >= 0")
        body = bodies.get(jid, name)
        joints[name] = UrdfJoint(name, kind, model.names[model.parents[jid]], body, damping, friction)
        note = _check_body(model, jid, body, path)
        if note is not None:
            notes[body] = note
    if np.any(np.asarray(model.armature) != 0.0):
        warn_once(path, "armature", "joint armature is ignored: the rotor inertia reflected through the gear comes "
                  "from the motor and gearbox files (docs/study-format.md)")
    return model, UrdfInfo(path, joints, None, notes)
