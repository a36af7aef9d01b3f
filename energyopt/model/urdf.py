"""URDF files read as data and checked before pinocchio sees them.

pinocchio's URDF parser (urdfdom) is tolerant where a simulator must not be: a ``<mass>`` or
``<inertia>`` value that does not parse makes it drop the link's whole ``<inertial>`` (the robot
then runs lighter, silently), a negative or indefinite inertia is accepted, and so are reversed
joint limits or a zero joint axis. :func:`check_urdf` reads the file with the standard library's
XML parser and rejects each of these with a message naming the URDF, the link or joint and the
attribute. It also returns what the simulator needs from the file besides pinocchio's model.

Only what changes the dynamics is judged: ``<visual>``, ``<collision>`` and ``<material>`` are geometry and
appearance, which energyopt never uses; they are left out of the XML pinocchio reads
(:meth:`UrdfInfo.pinocchio_xml`), so a mesh scale of four numbers or an odd colour neither stops nor makes
urdfdom speak. Files as published are read as pinocchio reads them: blank lines before the XML declaration, and
a revolute or prismatic joint whose ``lower`` is above its ``upper`` (some simulators' way of saying "no limit",
read so, with a warning naming the joint).
"""

from __future__ import annotations

import copy
import dataclasses
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from .schema import DECIMAL_NUMBER

#: the largest URDF file read [bytes]; robot descriptions are a few hundred kB at most
MAX_URDF_BYTES = 20_000_000
#: documented bounds of physical values (docs/study-format.md)
MAX_MASS_KG = 1e5
MAX_INERTIA_KG_M2 = 1e5
MAX_OFFSET_M = 100.0
MAX_ANGLE_RAD = 1e3
#: relative tolerance of the triangle inequality of principal moments (rounding in data files): a link whose
#: moments break I1 + I2 >= I3 by less than this share of I3 is accepted silently; beyond it, it is accepted
#: and noted (:attr:`UrdfInfo.inertia_notes`): the study warns when the link moves with a driven joint, or
#: refuses it with ``robot.strict_inertia = true`` (a negative moment: refused when the link moves)
TRIANGLE_TOLERANCE = 1e-6
#: below this every principal moment is rounding noise (1e-12 kg m^2: a gram at 30 um) [kg m^2]
ABSOLUTE_INERTIA_TOLERANCE_KG_M2 = 1e-12

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
#: URDF joint types a fixed-base machine model cannot have: they name a free body, not a drive
UNSUPPORTED_TYPES = ("floating", "planar")


@dataclass(frozen=True)
class UrdfJoint:
    """What the URDF says of one joint beyond pinocchio's model (SI units, joint side)."""

    name: str
    type: str
    parent: str
    child: str
    damping: float | None = None            # <dynamics damping> [N m s/rad or N s/m]
    friction: float | None = None           # <dynamics friction> [N m or N]
    mimic: tuple[str, float, float] | None = None   # (leader joint, multiplier, offset)
    #: ``lower > upper`` in the file: the joint has no position limit
    unlimited: bool = False


@dataclass(frozen=True)
class InertiaNote:
    """A link's inertia that no rigid body has: its principal moments [kg m^2] and by how much they miss
    (a share of the largest moment: 0.01 is 1 %)."""

    link: str
    principal_kg_m2: tuple[float, float, float]
    margin: float
    #: "triangle": I3 > I1 + I2; "indefinite": a negative principal moment (margin: its share of the largest)
    kind: str = "triangle"

    def describe(self) -> str:
        """What is wrong with the link's inertia, in a message's words."""
        moments = ", ".join(f"{p:.4g}" for p in self.principal_kg_m2)
        if self.kind == "indefinite":
            return f"principal moments {moments} kg m^2; allowed: a positive semi-definite tensor (no negative " \
                   "principal moment)"
        return (f"principal moments {moments} kg m^2 break the triangle inequality I1 + I2 >= I3 by "
                f"{100 * self.margin:.3g} % of I3")


@dataclass(frozen=True)
class UrdfInfo:
    """The checked URDF: its joints by name, in file order, and the parsed document."""

    path: Path
    joints: dict[str, UrdfJoint]
    root: ET.Element | None = field(default=None, compare=False, repr=False)
    #: links whose principal moments break the triangle inequality beyond TRIANGLE_TOLERANCE: link -> note
    inertia_notes: dict[str, "InertiaNote"] = field(default_factory=dict, compare=False)

    @property
    def continuous(self) -> list[str]:
        """The continuous joints' names (no position limit; pinocchio gets them as revolute joints)."""
        return [j.name for j in self.joints.values() if j.type == "continuous"]

    @property
    def unlimited(self) -> list[str]:
        """The joints without a position limit: continuous ones and those whose file says lower > upper."""
        return [j.name for j in self.joints.values() if j.type == "continuous" or j.unlimited]

    @property
    def mimic(self) -> dict[str, tuple[str, float, float]]:
        """follower -> (leader, multiplier, offset): q_follower = multiplier * q_leader + offset."""
        return {j.name: j.mimic for j in self.joints.values() if j.mimic is not None}

    def pinocchio_xml(self) -> str:
        """The URDF as pinocchio reads it here: without its geometry and appearance (``<visual>``,
        ``<collision>``, ``<material>``: no part of the dynamics), and with every continuous joint written as
        a revolute joint (limits filled in; the caller removes them): the same dynamics with the angle as one
        coordinate, as a multi-turn encoder counts it. pinocchio's own continuous joint is (cos, sin), two
        position coordinates for one velocity."""
        root = copy.deepcopy(self.root)
        for parent in [root] + root.findall("link"):
            for element in [e for e in parent if e.tag in ("visual", "collision", "material")]:
                parent.remove(element)
        for element in root.findall("joint"):
            if element.get("type") == "continuous":
                element.set("type", "revolute")
                limit = element.find("limit")
                if limit is None:
                    limit = ET.SubElement(element, "limit", {"effort": "0", "velocity": "0"})
                limit.set("lower", "-1")
                limit.set("upper", "1")
        return ET.tostring(root, encoding="unicode")


def _where(path: Path, element: str, name: str) -> str:
    return f"{element} {name!r}"


def decimal_number(text: str | None, path: Path, where: str, attribute: str, *, default: float | None = None) -> float:
    """A URDF attribute as a finite decimal number (``default`` when missing); InputError naming the attribute."""
    if text is None:
        if default is None:
            raise InputError(str(path), f"{where}: {attribute}", "missing; allowed: a finite number")
        return default
    value = text.strip()
    if not DECIMAL_NUMBER.fullmatch(value):
        raise InputError(str(path), f"{where}: {attribute}", f"is {text!r}; allowed: a finite decimal number")
    number = float(value)
    if not np.isfinite(number):
        raise InputError(str(path), f"{where}: {attribute}", f"is {text!r}; allowed: a finite number")
    return number


def _vector(text: str | None, path: Path, where: str, attribute: str, default: tuple[float, ...],
            bound: float) -> np.ndarray:
    if text is None:
        return np.array(default, dtype=float)
    parts = text.split()
    if len(parts) != 3:
        raise InputError(str(path), f"{where}: {attribute}", f"is {text!r}; allowed: three numbers")
    values = np.array([decimal_number(p, path, where, attribute) for p in parts])
    if np.any(np.abs(values) > bound):
        raise InputError(str(path), f"{where}: {attribute}", f"is {text!r}; allowed: each |value| <= {bound:g}")
    return values


def _origin(element: ET.Element, path: Path, where: str) -> None:
    origin = element.find("origin")
    if origin is not None:
        _vector(origin.get("xyz"), path, where, "origin xyz", (0.0, 0.0, 0.0), MAX_OFFSET_M)
        _vector(origin.get("rpy"), path, where, "origin rpy", (0.0, 0.0, 0.0), MAX_ANGLE_RAD)


def _check_inertial(link: ET.Element, path: Path) -> InertiaNote | None:
    """Check a link's <inertial> as data; returns a note when its moments are not a rigid body's (the caller
    decides by where the link is, see :func:`check_urdf`)."""
    inertial = link.find("inertial")
    if inertial is None:
        return None                              # a massless frame link: allowed, pinocchio gives it no inertia
    where = _where(path, "link", link.get("name", "?"))
    _origin(inertial, path, where + " inertial")
    mass_el = inertial.find("mass")
    if mass_el is None:
        raise InputError(str(path), f"{where}: inertial mass", "missing; an <inertial> needs <mass value=...>")
    mass = decimal_number(mass_el.get("value"), path, where, "mass value")
    if not 0.0 <= mass <= MAX_MASS_KG:
        raise InputError(str(path), f"{where}: mass value", f"is {mass:g} kg; allowed: > 0 and <= {MAX_MASS_KG:g} kg, "
                         "or 0 (a frame)")
    inertia_el = inertial.find("inertia")
    if inertia_el is None:
        if mass == 0.0:
            return None                          # <mass value="0"/> alone: a frame, as URDF writers mark them
        raise InputError(str(path), f"{where}: inertial inertia", "missing; an <inertial> needs <inertia ixx=... izz=...>")
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    ixx, ixy, ixz, iyy, iyz, izz = (decimal_number(inertia_el.get(n), path, where, f"inertia {n}") for n in names)
    for n, value in zip(names, (ixx, ixy, ixz, iyy, iyz, izz)):
        if abs(value) > MAX_INERTIA_KG_M2:
            raise InputError(str(path), f"{where}: inertia {n}", f"is {value:g} kg m^2; allowed: |value| <= "
                             f"{MAX_INERTIA_KG_M2:g}")
    return inertia_note(link.get("name", "?"), np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))


def inertia_note(link: str, tensor: np.ndarray) -> InertiaNote | None:
    """Check a rotational inertia about the centre of mass [kg m^2]: a note of kind ``indefinite`` for a
    negative principal moment beyond rounding, of kind ``triangle`` for moments that break I1 + I2 >= I3 by
    more than TRIANGLE_TOLERANCE of I3; None for moments a rigid body can have. URDF and MJCF links alike."""
    principal = np.linalg.eigvalsh(tensor)
    scale = max(float(np.max(np.abs(principal))), ABSOLUTE_INERTIA_TOLERANCE_KG_M2)
    # A body of non-negative density has a positive semi-definite inertia whose principal moments
    # satisfy I_a + I_b >= I_c. Semi-definite, not definite: a point mass (all zero) or a thin rod
    # (one zero moment) is physical, and the link's mass keeps the mass matrix regular.
    moments = tuple(float(p) for p in principal)
    if principal[0] < -TRIANGLE_TOLERANCE * scale:
        return InertiaNote(link, moments, float(-principal[0] / scale), "indefinite")
    excess = principal[2] - principal[0] - principal[1]
    if excess > TRIANGLE_TOLERANCE * scale:
        return InertiaNote(link, moments, float(excess / scale), "triangle")
    return None


def _check_joint(joint: ET.Element, path: Path, links: set[str]) -> UrdfJoint:
    name = joint.get("name")
    if not name:
        raise InputError(str(path), "joint", "a <joint> without a name attribute")
    where = _where(path, "joint", name)
    kind = joint.get("type")
    if kind in UNSUPPORTED_TYPES:
        raise InputError(str(path), f"{where}: type", f"is {kind!r}, which energyopt does not model (a free body "
                         f"is no drive); allowed: {', '.join(JOINT_TYPES)}")
    if kind not in JOINT_TYPES:
        raise InputError(str(path), f"{where}: type", f"is {kind!r}; allowed: {', '.join(JOINT_TYPES)}")
    ends = {}
    for end in ("parent", "child"):
        element = joint.find(end)
        link = element.get("link") if element is not None else None
        if not link:
            raise InputError(str(path), f"{where}: {end}", f"missing; allowed: <{end} link=\"...\"/>")
        if link not in links:
            raise InputError(str(path), f"{where}: {end} link", f"{link!r} is not a link of this URDF")
        ends[end] = link
    _origin(joint, path, where)
    axis_el = joint.find("axis")
    axis = _vector(axis_el.get("xyz") if axis_el is not None else None, path, where, "axis xyz", (1.0, 0.0, 0.0), 1e6)
    if kind in ("revolute", "continuous", "prismatic") and not np.linalg.norm(axis) > 1e-9:
        raise InputError(str(path), f"{where}: axis xyz", "is the zero vector; allowed: a non-zero direction")
    _check_extras(joint, path, where)
    unlimited = _check_limits(joint, path, where, name, kind)
    damping, friction, mimic = _dynamics_and_mimic(joint, path, where)
    return UrdfJoint(name, kind, ends["parent"], ends["child"], damping, friction, mimic, unlimited)


def _check_extras(joint: ET.Element, path: Path, where: str) -> None:
    """The numbers urdfdom reads from <calibration> and <safety_controller>."""
    for element, attributes in (("calibration", ("rising", "falling")),
                                ("safety_controller", ("soft_lower_limit", "soft_upper_limit", "k_position",
                                                       "k_velocity"))):
        found = joint.find(element)
        if found is not None:
            for attribute in attributes:
                if found.get(attribute) is not None:
                    decimal_number(found.get(attribute), path, where, f"{element} {attribute}")


def _check_limits(joint: ET.Element, path: Path, where: str, name: str, kind: str) -> bool:
    """A joint's <limit>: required of a revolute or prismatic joint, every number checked (urdfdom parses a
    <limit> of any joint type); True where lower > upper (read as no position limit, with a warning)."""
    unlimited = False
    if kind in ("revolute", "prismatic"):
        limit = joint.find("limit")
        if limit is None:
            raise InputError(str(path), f"{where}: limit", f"missing; a {kind} joint needs <limit lower upper effort "
                             "velocity>")
        lower = decimal_number(limit.get("lower"), path, where, "limit lower", default=0.0)
        upper = decimal_number(limit.get("upper"), path, where, "limit upper", default=0.0)
        if lower > upper:
            warn_once(path, f"limit {name}", f"joint {name!r}: limit lower = {lower:g} is above upper = {upper:g}, "
                      "read as no position limit (as some simulators write it)")
            unlimited = True
    limit = joint.find("limit")
    if limit is not None:   # urdfdom parses a <limit> of any joint type, so every one is checked
        for attribute in ("lower", "upper"):
            decimal_number(limit.get(attribute), path, where, f"limit {attribute}", default=0.0)
        for attribute in ("effort", "velocity"):
            value = decimal_number(limit.get(attribute), path, where, f"limit {attribute}", default=0.0)
            if value < 0.0:
                raise InputError(str(path), f"{where}: limit {attribute}", f"is {value:g}; allowed: >= 0 "
                                 "(0: no limit)")
    return unlimited


def _dynamics_and_mimic(joint: ET.Element, path: Path, where: str):
    """A joint's <dynamics> (damping, friction: None without one) and <mimic> (leader, multiplier, offset)."""
    damping = friction = None
    dynamics = joint.find("dynamics")
    if dynamics is not None:
        damping = decimal_number(dynamics.get("damping"), path, where, "dynamics damping", default=0.0)
        friction = decimal_number(dynamics.get("friction"), path, where, "dynamics friction", default=0.0)
        for attribute, value in (("damping", damping), ("friction", friction)):
            if value < 0.0:
                raise InputError(str(path), f"{where}: dynamics {attribute}", f"is {value:g}; allowed: >= 0")
    mimic = None
    mimic_el = joint.find("mimic")
    if mimic_el is not None:
        leader = mimic_el.get("joint")
        if not leader:
            raise InputError(str(path), f"{where}: mimic joint", "missing; allowed: the name of the leading joint")
        mimic = (leader, decimal_number(mimic_el.get("multiplier"), path, where, "mimic multiplier", default=1.0),
                 decimal_number(mimic_el.get("offset"), path, where, "mimic offset", default=0.0))
    return damping, friction, mimic


def read_xml(path: Path, kind: str, root_tag: str) -> ET.Element:
    """The root element of a robot description file of ``kind`` ("URDF", "MJCF file"), of bounded size, valid
    XML and with the ``root_tag`` root; :class:`InputError` naming the file otherwise."""
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise InputError(str(path), "", f"{kind} cannot be read ({exc.strerror or exc})") from None
    if size > MAX_URDF_BYTES:
        raise InputError(str(path), "", f"is {size} bytes; allowed: a {kind} of at most {MAX_URDF_BYTES} bytes")
    try:
        data = path.read_bytes()
        # what comes before the XML declaration: a byte-order mark and blank lines (pinocchio reads such files)
        body = data[3:] if data.startswith(b"\xef\xbb\xbf") else data
        root = ET.fromstring(body.lstrip() if body.lstrip().startswith(b"<?xml") else data)
    except ET.ParseError as exc:
        raise InputError(str(path), "", f"not a valid {kind} (XML: {exc})") from None
    except (OSError, RecursionError, ValueError) as exc:
        raise InputError(str(path), "", f"not a valid {kind} ({type(exc).__name__})") from None
    if root.tag != root_tag:
        raise InputError(str(path), "", f"not a valid {kind} (the root element is <{root.tag}>, not <{root_tag}>)")
    return root


def check_urdf(path: Path) -> UrdfInfo:
    """Read a URDF as data and check every value the dynamics use; raise :class:`InputError` naming the
    URDF, the link or joint and the attribute. Returns the joints' extra data (dynamics, mimic)."""
    path = Path(path)
    root = read_xml(path, "URDF", "robot")
    links: set[str] = set()
    notes: dict[str, InertiaNote] = {}
    for link in root.findall("link"):
        name = link.get("name")
        if not name:
            raise InputError(str(path), "link", "a <link> without a name attribute")
        if name in links:
            raise InputError(str(path), _where(path, "link", name), "defined twice")
        links.add(name)
        note = _check_inertial(link, path)
        if note is not None:
            notes[name] = note
    joints: dict[str, UrdfJoint] = {}
    children: set[str] = set()
    for element in root.findall("joint"):
        joint = _check_joint(element, path, links)
        if joint.name in joints:
            raise InputError(str(path), _where(path, "joint", joint.name), "defined twice")
        # a joint may have a link's name (URDF keeps them apart, and so does pinocchio's frame types;
        # a payload frame of that name is the link, see Mechanics)
        if joint.child in children:
            raise InputError(str(path), f"{_where(path, 'joint', joint.name)}: child link",
                             f"{joint.child!r} is the child of two joints; a URDF is a tree")
        children.add(joint.child)
        joints[joint.name] = joint
    roots = sorted(links - children)
    if len(roots) != 1:
        raise InputError(str(path), "link", f"the URDF has {len(roots)} root links ({', '.join(roots[:5]) or 'none'}); "
                         "allowed: exactly one link that is no joint's child (a URDF is one tree)")
    reached, frontier = {roots[0]}, [roots[0]]
    below: dict[str, list[str]] = {}
    for joint in joints.values():
        below.setdefault(joint.parent, []).append(joint.child)
    while frontier:
        for child in below.get(frontier.pop(), []):
            if child not in reached:
                reached.add(child)
                frontier.append(child)
    if reached != links:
        _raise_loop(path, joints, sorted(links - reached)[0], roots[0])
    for name, joint in list(joints.items()):
        if joint.mimic is None:
            continue
        if joint.type == "fixed" or joints.get(joint.mimic[0], joint).type == "fixed":
            joints[name] = dataclasses.replace(joint, mimic=None)     # nothing moves: a <mimic> there says nothing
        elif joint.mimic[0] not in joints:
            # pinocchio reads such a file and moves the joint on its own; so does energyopt, saying so
            warn_once(path, f"mimic {name}", f"joint {name!r} mimics {joint.mimic[0]!r}, which is not a joint of this "
                      "URDF: it is treated as a joint of its own")
            joints[name] = dataclasses.replace(joint, mimic=None)
    if root.find("transmission") is not None:
        warn_once(path, "transmission", "<transmission> elements are ignored: gear ratios, efficiencies and joint "
                  "friction come from the gearboxes file (docs/study-format.md)")
    return UrdfInfo(path, joints, root, notes)


def _raise_loop(path: Path, joints: dict[str, UrdfJoint], unreached: str, root: str) -> None:
    """The links the root does not reach hang in a loop (each link has one parent joint): walk up from
    ``unreached`` until a link repeats and name the loop's joints and the one that closes it."""
    parent_joint = {joint.child: joint for joint in joints.values()}
    seen: list[str] = []
    link = unreached
    while link not in seen:
        seen.append(link)
        link = parent_joint[link].parent
    loop = seen[seen.index(link):]                  # the links of the loop, each the child of the next one's joint
    names = [parent_joint[child].name for child in loop]
    # the joint that closes it: one whose parent link hangs from a joint the file lists later or is itself (files
    # list joints from the root outwards; around a loop the file order must fall somewhere)
    order = {name: k for k, name in enumerate(joints)}
    closing = next(parent_joint[child] for child in loop      # (a joint that is its own parent's: a loop of one)
                   if order[parent_joint[parent_joint[child].parent].name] >= order[parent_joint[child].name])
    how = (f"its parent and child are one link, {closing.child!r}" if closing.child == closing.parent else
           f"its child link {closing.child!r} is an ancestor of its parent link {closing.parent!r}")
    raise InputError(str(path), _where(path, "joint", closing.name), f"closes a kinematic loop: {how} (the joints "
                     f"{', '.join(repr(n) for n in reversed(names))} form a loop the root link {root!r} does not reach); "
                     "allowed: a tree (a closed chain is not supported: remove the joint that closes it or make the "
                     "loop's last link a link of its own)")


_WARNED: set[tuple[str, str]] = set()


def warn_once(path: Path, what: str, message: str) -> None:
    """A RuntimeWarning for a URDF part that is ignored by design, once per file and kind."""
    key = (str(path), what)
    if key not in _WARNED:
        if len(_WARNED) >= 10_000:            # a long process over many files: bounded
            _WARNED.clear()
        _WARNED.add(key)
        warnings.warn(f"{path}: {message}", RuntimeWarning, stacklevel=3)
