"""Study files: robot, axes with their drive trains, motion sequence and simulation settings.

``load_study(path, overrides)`` reads and validates a study TOML (format in docs/study-format.md)
and every data file it names, and returns an immutable :class:`Study`. Errors name the file,
the field and what is allowed.
"""

from __future__ import annotations

import copy
import math
import re
from collections import abc
from dataclasses import FrozenInstanceError, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ArgumentError, InputError
from ..frozen import freeze, thaw
from ..model.bus import Bus, read_buses
from ..model.hardware import Economics, HardwareSetup, read_economics, read_hardware
from ..motion.interpolator import Move
from ..motion.limits import MAX_ACCELERATION, MAX_JERK, MIN_ACCELERATION, MIN_JERK, MIN_VELOCITY
from ..model.mechanics import Mechanics, Payload, load_robot
from ..model.parameters import DriveTrain, check_gearbox_file, load_drive, load_gearbox, load_motor
from ..paths import PUBLISHED_PREFIX, is_shipped_name, resolve, studies_dir
from ..motion.path_moves import MAX_WAYPOINTS, TIMINGS, PathPlan
from ..motion.sequences import Sequence, schedule_cell
from ..motion.setpoints import INTERPOLATIONS, read_stream
from ..model.schema import MISSING, Table, short_text, apply_override, check_depth, check_number, cut, read_toml


@dataclass(frozen=True)
class Axis:
    """One actuated joint with its drive train, joint-side default limits and start position."""

    name: str
    joint: str
    drivetrain: DriveTrain
    initial_position: float
    max_velocity: float
    max_acceleration: float
    max_jerk: float
    velocity_limit: float = math.inf     # hard limit: min(URDF, motor max speed / N) [rad/s]
    sources: dict[str, str] = field(default_factory=dict, compare=False)


@dataclass(frozen=True)
class SimulationSettings:
    """Time grid: step [s], current-controller cycles per step, bus (command) cycle [s]."""

    step_s: float = 1e-3
    substeps: int = 8
    bus_cycle_s: float = 2e-3
    start_delay_s: float = 0.1
    initial_thermal_load: float = 0.0
    min_duration_s: float = 0.0
    enable_time_s: float = 0.0
    integrator: str = "rk4"          # plant integrator over one controller cycle: "rk4" or "rk3" (Kutta)
    #: periodic operation: the cell cycle [s] (None: one run from rest), and the most cycles run to settle
    cycle_time_s: float | None = None
    max_cycles: int = 30

    @property
    def substep_s(self) -> float:
        """The current controller's cycle [s]: the step over the substeps."""
        return self.step_s / self.substeps


@dataclass(frozen=True, eq=False, repr=False)
class Study:
    """A validated study, ready to simulate: a value. Nothing in it can be changed in place (its tables are
    read-only, its sequences tuples); :meth:`with_changes` makes a changed study, validated as a file is.

    Two studies are equal when their documents (:meth:`to_dict`: data files as absolute paths) are, wherever
    their files lie. ``path`` is the file it was read from (messages name it; relative data paths start there).
    """

    path: Path
    name: str
    description: str
    mechanics: Mechanics
    axes: tuple[Axis, ...]
    moves: tuple[Move, ...]
    simulation: SimulationSettings
    buses: tuple[Bus, ...]
    document: dict[str, Any]
    #: the cell's parallel sequences (sequences.py); empty: the moves run one after the other, once
    sequences: tuple = ()
    #: per top-level key of ``document``, the file that defined it (``extends``): relative data-file paths in it
    #: are relative to that file's folder (see :func:`portable_document`)
    origins: dict[str, Path] = field(default_factory=dict)
    #: ``[economics]``: what energy costs over the machine's life (the cost objective)
    economics: Economics = field(default_factory=Economics)
    #: ``[hardware]``: the catalogue of DC-link hardware the optimiser may choose from (None: no hardware decision)
    hardware: HardwareSetup | None = None

    def __post_init__(self) -> None:
        for name in ("document", "origins"):
            object.__setattr__(self, name, freeze(dict(getattr(self, name))))
        for name in ("axes", "moves", "buses", "sequences"):
            object.__setattr__(self, name, tuple(getattr(self, name)))

    @property
    def axis_names(self) -> list[str]:
        """The axes' names, in the simulator's order (the robot model's joint order)."""
        return [a.name for a in self.axes]

    def axis(self, name: str) -> Axis:
        """The axis called ``name``; KeyError listing the axes."""
        for a in self.axes:
            if a.name == name:
                return a
        raise KeyError(f"no axis {name!r} in study {self.name}; axes: {', '.join(self.axis_names)}")

    def with_changes(self, changes: abc.Mapping[str, Any]) -> "Study":
        """A new study: this one with ``changes`` applied, each a dotted field of the study document and its new
        value (``{"robot.payload.mass_kg": 7.0, "moves.0.dwell_s": 0.3}``; integer parts index arrays), checked
        as the file and ``--set`` are (an error names the field by its dotted path). This study is unchanged."""
        if not isinstance(changes, abc.Mapping):
            raise TypeError(f"with_changes takes a mapping of dotted field -> value, e.g. {{'moves.0.dwell_s': 0.3}}; "
                            f"got {type(changes).__name__}")
        return _changed(thaw(self.document), self.path, dict(self.origins), override_items(changes, "changes"),
                        "changes")

    def to_dict(self) -> dict[str, Any]:
        """The study document as plain dicts and lists, data files as absolute paths (shipped names as they
        are): :func:`study_from_dict` of it gives an equal study from any folder."""
        doc = portable_document(self)
        doc.setdefault("study", {}).setdefault("name", self.name)
        return doc

    def save(self, path: str | Path) -> Path:
        """Write the study as a TOML file (:meth:`to_dict`) that loads to an equal study from any folder; the
        file appears whole or not at all. Returns its path."""
        import tomli_w

        path = Path(path)
        if path.suffix != ".toml":
            raise ArgumentError("path", f"is {str(path)!r}; allowed: a file name ending in .toml")
        path.parent.mkdir(parents=True, exist_ok=True)
        text = tomli_w.dumps(self.to_dict())
        part = path.with_name(f".{path.name}.part")
        part.write_text(text)
        part.replace(path)
        return path

    def __eq__(self, other: object) -> bool:
        """Equal documents (:meth:`to_dict`) and equal parsed content (axes, moves, links, ...), wherever the files
        lie; never raises."""
        if not isinstance(other, Study):
            return NotImplemented
        return self is other or (self.to_dict() == other.to_dict() and _content(self) == _content(other))

    def __hash__(self) -> int:
        import json
        return hash(json.dumps(self.to_dict(), sort_keys=True, default=str))

    def __repr__(self) -> str:
        links = f"{len(self.buses)} DC link{'s' if len(self.buses) != 1 else ''}"
        motion = f"{len(self.sequences)} sequences, " if self.sequences else ""
        source = f"from {self.path}" if self.path.is_file() else "built in code"
        return (f"Study({self.name!r}: axes {', '.join(self.axis_names)}; {motion}{len(self.moves)} moves; {links}; "
                f"step {self.simulation.step_s * 1e3:g} ms; {source})")


def _move_content(move: Move) -> tuple[Any, ...]:
    """What a move commands, comparable with ``==`` (a stream by its values; a path move by its plan's document,
    which :meth:`Study.to_dict` holds)."""
    stream = None if move.stream is None else (move.stream.axes, move.stream.values.tobytes(), move.stream.bus_cycle_s,
                                               move.stream.interpolation)
    return (dict(move.targets), dict(move.max_velocity), dict(move.max_acceleration), dict(move.max_jerk),
            move.dwell_s, move.synchronized, move.min_dwell_s, stream, move.path is not None)


def _content(study: Study) -> tuple[Any, ...]:
    """The parsed study beyond its document (an optimiser's in-memory variant differs here, not there)."""
    return (study.simulation, study.axes, tuple(_move_content(m) for m in study.moves), study.sequences, study.buses,
            study.economics, study.hardware)


def _refuse_assignment(self: Study, name: str, value: Any = None) -> None:
    raise FrozenInstanceError(f"cannot assign to Study.{name}: a study is a value; make a changed copy with "
                              f"study.with_changes({{'<dotted field>': value}}), e.g. {{'moves.0.dwell_s': 0.3}}")


# the generated __init__ sets the fields through object.__setattr__, so only later assignments are refused
setattr(Study, "__setattr__", _refuse_assignment)
setattr(Study, "__delattr__", _refuse_assignment)


def load_study(path: str | Path, overrides: abc.Sequence[str] | abc.Mapping[str, Any] | None = None) -> Study:
    """Read a study TOML, apply overrides, validate everything; a study shipped with energyopt by its name.

    Parameters
    ----------
    path :
        The study file, or the name of a shipped study (``"pick_and_place"``, ``"dc_bus_sharing/separate"``;
        :func:`shipped_studies` lists them) when no such file exists.
    overrides :
        ``["simulation.step_s=0.0005", ...]`` (``KEY=VALUE`` as on the command line) or
        ``{"simulation.step_s": 0.0005}`` (values as Python values); an error names the field by its dotted path.
    """
    if not isinstance(path, (str, Path)):
        raise TypeError(f"load_study takes the path of a study file or a shipped study's name (a str or Path); got "
                        f"{type(path).__name__}")
    path = _study_file(Path(path))
    document, origins = read_with_base(path, ())
    return _changed(document, path, origins, override_items(overrides, "overrides"), "overrides")


def _study_file(path: Path) -> Path:
    """``path`` itself, or the shipped study it names; InputError listing the shipped studies when neither."""
    if path.exists() or path.suffix or path.is_absolute():
        return path
    shipped = shipped_study_files()
    if path.as_posix() in shipped:
        return shipped[path.as_posix()]
    raise InputError(str(path), "", f"no such file, and no shipped study of this name; allowed: a study file, or one "
                     f"of the shipped studies: {', '.join(shipped)}")


def shipped_study_files() -> dict[str, Path]:
    """The studies shipped with energyopt, by name: ``<folder>`` for a folder's ``study.toml``, ``<folder>/<stem>``
    for its other study files (those with a ``[study]`` table or an ``extends``)."""
    root = studies_dir()
    found: dict[str, Path] = {}
    for file in sorted(root.glob("*/*.toml")):
        text = file.read_text(errors="replace")
        if not re.search(r"(?m)^\s*(\[study\]|extends\s*=)", text):
            continue
        found[file.parent.name if file.stem == "study" else f"{file.parent.name}/{file.stem}"] = file
    return dict(sorted(found.items()))


def shipped_studies() -> tuple[str, ...]:
    """The names of the studies shipped with energyopt (for :func:`load_study`), e.g. ``"pick_and_place"``."""
    return tuple(shipped_study_files())


def study_from_dict(document: abc.Mapping[str, Any], base_dir: str | Path | None = None) -> Study:
    """A study from a document built in code (the same tables and fields as a study file, docs/study-format.md),
    validated as a file is. Relative data-file paths are relative to ``base_dir`` (default: the current folder);
    shipped names (``kr10_r1100_2``, ``msk050b_0600``) need none. Messages name the field by its dotted path."""
    if not isinstance(document, abc.Mapping):
        raise TypeError(f"study_from_dict takes a mapping (the study's tables), got {type(document).__name__}")
    base = Path.cwd() if base_dir is None else Path(base_dir)
    doc = thaw(dict(document))
    if "extends" in doc:
        raise ArgumentError("document", "is a whole study here; allowed: no extends (load the base study and use "
                            "Study.with_changes, or write the file and load_study it)", "extends")
    if isinstance(doc.get("study", {}), dict):
        doc.setdefault("study", {}).setdefault("name", "study")
    return study_from_document(doc, base.resolve() / "<document>")


def _changed(document: dict[str, Any], path: Path, origins: dict[str, Path], items: list[tuple[str, str]],
             parameter: str) -> Study:
    """The study of ``document`` with ``items`` (KEY, VALUE text) applied; an error a change caused names the
    change in ``parameter``'s words (``overrides``, ``changes``; the CLI says ``--set``)."""
    for key, text in items:
        apply_override(document, key, text, parameter)
    try:
        return study_from_document(document, path, origins)
    except InputError as exc:
        # a bad value that came from a change is reported as the caller wrote it there
        for key, text in items:
            if exc.file in (str(p) for p in set(origins.values()) | {path}) and _same_field(exc.field, key):
                field = re.sub(r"\[([0-9]+)\]", r".\1", exc.field)     # in the changes' own notation
                raise ArgumentError(parameter, f"{exc.problem} (from {{{{{parameter}}}}} {cut(key)}={cut(text)})",
                                    cut(field)) from None
        raise


def _same_field(field: str, dotted: str) -> bool:
    """``moves[0].dwell_s`` (a message's field) is the change's key ``moves.0.dwell_s``."""
    normalised = re.sub(r"\[([0-9]+)\]", r".\1", field)
    return normalised == dotted or normalised.startswith(dotted + ".")


#: how many files an ``extends`` chain may have
MAX_EXTENDS = 16


def read_with_base(path: Path, chain: tuple[Path, ...]) -> tuple[dict[str, Any], dict[str, Path]]:
    """Read a study; ``extends = "base.toml"`` starts from the base study, and every top-level
    table (or value) the variant defines replaces the base's one whole. Returns the merged
    document and, per top-level key, the file that defined it (messages name that file, and
    relative data-file paths in it are relative to that file's folder)."""
    document = read_toml(path, "extends" if chain else "")
    if "extends" not in document:
        return document, {key: path for key in document}
    reference = document.pop("extends")
    if not isinstance(reference, str) or not reference.strip():
        raise InputError(str(path), "extends", "must be the path of a base study file (relative to this file)")
    if len(chain) + 2 > MAX_EXTENDS:     # this file is number len(chain) + 1 of the chain, its base the next
        raise InputError(str(path), "extends", f"the chain of base studies is longer than {MAX_EXTENDS} files")
    try:
        base_path = (path.parent / reference).resolve()
        exists = base_path.is_file()
    except (OSError, ValueError) as exc:
        raise InputError(str(path), "extends", f"{short_text(reference)} cannot be a file ({type(exc).__name__})") from None
    if base_path in chain or base_path == path.resolve():
        raise InputError(str(path), "extends", f"{short_text(reference)} leads back to this file (circular extends)")
    if not exists:
        raise InputError(str(path), "extends", f"base study {short_text(reference)} ({base_path}) does not exist")
    merged, origins = read_with_base(base_path, chain + (path.resolve(),))
    if "bus" in document or "buses" in document:  # a variant's DC links replace the base's in either form
        for key in ("bus", "buses"):
            merged.pop(key, None)
            origins.pop(key, None)
    merged.update(document)
    origins.update({key: path for key in document})
    return merged, origins


def override_items(overrides: Any, parameter: str = "overrides") -> list[tuple[str, str]]:
    """``overrides`` as (KEY, VALUE text) pairs: from ``["KEY=VALUE", ...]`` or ``{KEY: value}``; TypeError for
    anything else (a lone string would be read character by character)."""
    if overrides is None:
        return []
    if isinstance(overrides, abc.Mapping):
        for key in overrides:
            if not isinstance(key, str):
                raise TypeError(f"{parameter}: each key is a dotted field name (str), got {type(key).__name__}")
        return [(k, _toml_literal(v, parameter, k)) for k, v in overrides.items()]
    if isinstance(overrides, (str, bytes)) or not isinstance(overrides, abc.Iterable):
        raise TypeError(f"{parameter} takes a list of 'KEY=VALUE' strings or a dict of KEY -> value; got "
                        f"{type(overrides).__name__} (for one override: [{str(overrides)[:60]!r}])")
    items = []
    for item in overrides:
        if not isinstance(item, str):
            raise TypeError(f"{parameter}: each item is a 'KEY=VALUE' string, got {type(item).__name__}")
        if "=" not in item:
            raise ArgumentError(parameter, "must be KEY=VALUE, e.g. simulation.step_s=0.0005", cut(item))
        key, text = item.split("=", 1)
        items.append((key.strip(), text.strip()))
    return items


def _toml_literal(value: Any, parameter: str = "overrides", key: str = "") -> str:
    """``value`` (a Python value of a change) as the TOML text an override carries."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, Path):
        return _toml_literal(str(value))
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_literal(v, parameter, key) for v in value) + "]"
    if isinstance(value, abc.Mapping):
        return "{" + ", ".join(f"{_toml_literal(str(k))} = {_toml_literal(v, parameter, key)}" for k, v in value.items()) + "}"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value)) if math.isfinite(value) else ("nan" if math.isnan(value) else
                                                                ("inf" if value > 0 else "-inf"))
    raise TypeError(f"{parameter}[{key!r}]: a value is a number, bool, str, list or dict; got {type(value).__name__}")


class _StudyTable(Table):
    """The top level of a study: each table is read with the file it came from (``extends``)."""

    def __init__(self, data: Any, file: str, origins: dict[str, Path]):
        super().__init__(data, file)
        self.origins = origins

    def file_of(self, name: str) -> str:
        return str(self.origins.get(name, self.file))

    def base_of(self, name: str) -> Path:
        return Path(self.file_of(name)).parent

    def table(self, name: str, default: Any = MISSING) -> Table:
        value = self._get(name, default)
        return Table(value, self.file_of(name), name)

    def list_of_tables(self, name: str, default: Any = MISSING) -> list[Table]:
        value = self._get(name, default)
        if not isinstance(value, list):
            raise InputError(self.file_of(name), name, f"must be an array of tables, got {type(value).__name__}")
        return [Table(item, self.file_of(name), f"{name}[{k}]") for k, item in enumerate(value)]


#: names of axes and DC links: they become CSV column prefixes and file names
NAME_PATTERN = re.compile(r"[A-Za-z_][A-Za-z0-9_-]{0,63}")
#: documented limits of a study (docs/study-format.md)
MAX_AXES = 32
MAX_MOVES = 10_000
#: moves of one sequence whose order may be free (5! = 120 orders)
MAX_FREE_ORDER = 5


def check_name(table: Table, name: str, what: str) -> str:
    """``name`` when it is a valid axis, link or sequence name; else an error naming it."""
    if not NAME_PATTERN.fullmatch(name):
        raise table.error(name if len(name) <= 64 else name[:64] + "...",
                          f"is not a valid {what} name; allowed: a letter or _, then letters, digits, _ or -, "
                          "at most 64 characters")
    return name


def data_file(table: Table, name: str, kind: str, base: Path) -> Path:
    """Resolve the data-file reference in field ``name`` and check that it exists; a message names the field."""
    reference = table.string(name)
    if not reference.strip() or len(reference) > 1000 or "\0" in reference:
        raise table.error(name, f"is {short_text(reference)}; allowed: a shipped {kind} name or a path to a file")
    try:
        local = kind in ("gearboxes", "setpoint stream")      # always a path, never a shipped name
        path = (base / reference) if local else resolve(reference, kind, base)
        exists = path.is_file()
    except LookupError as exc:          # example-robot-data:<name> (paths.published_robot)
        raise table.error(name, str(exc)) from None
    except (OSError, ValueError) as exc:
        raise table.error(name, f"{short_text(reference)} cannot be a file name ({type(exc).__name__}); allowed: a shipped "
                          f"{kind} name or a path to a file") from None
    if not exists and local:
        raise table.error(name, f"{short_text(reference)} resolves to {path}, which does not exist; allowed: the path of "
                          f"a {kind} file, relative to the study")
    if not exists:
        shipped = {"robot": "a folder of robots/", "supply": "a file of robots/supplies/",
                   "chopper": "a file of robots/supplies/", "catalogue": "a file of robots/catalogues/"}.get(
                       kind, "a file of robots/drives/")
        raise table.error(name, f"{short_text(reference)} resolves to {path}, which does not exist; allowed: a shipped "
                          f"{kind} name ({shipped}) or a path to a file")
    return path


def _is_path(reference: Any, kind: str) -> bool:
    """A data-file reference that is a path (not a shipped name nor a published robot's name)."""
    if not isinstance(reference, str) or (kind == "robot" and reference.startswith(PUBLISHED_PREFIX)):
        return False
    return kind in ("gearboxes", "setpoint stream") or not is_shipped_name(reference)


def data_file_fields(document: dict[str, Any]):
    """Every data-file reference of a (merged) study document that is a path, as (table, key, kind, top-level
    key): the robot's model and gearboxes, the axes' motor and drive files, the links' supply and chopper files,
    the moves' setpoint streams. Shipped names and ``example-robot-data:`` names are not paths."""
    robot = document.get("robot", {})
    tables = [(robot, "model", "robot", "robot"), (robot, "gearboxes", "gearboxes", "robot")]
    for axis in document.get("axes", {}).values():
        tables += [(axis, key, key, "axes") for key in ("motor", "drive")]
    for top, buses in (("bus", [document.get("bus", {})]), ("buses", list(document.get("buses", {}).values()))):
        tables += [(bus, key, key, top) for bus in buses for key in ("supply", "chopper")]
    tables += [(move, "setpoints", "setpoint stream", "moves") for move in document.get("moves", [])]
    tables.append((document.get("hardware", {}), "catalogue", "catalogue", "hardware"))
    for sequence in document.get("sequences", {}).values():
        tables += [(move, "setpoints", "setpoint stream", "sequences")
                   for move in (sequence.get("moves", []) if isinstance(sequence, dict) else [])]
    return [(table, key, kind, top) for table, key, kind, top in tables
            if isinstance(table, dict) and _is_path(table.get(key), kind)]


def portable_document(study: Study) -> dict[str, Any]:
    """A copy of the study's document whose data-file references are absolute paths, each resolved against the
    folder of the file that wrote it (``extends`` chains across folders): a study written anywhere from it loads
    the same files. Shipped names (``kr10_r1100_2``, ``msk050b_0600``) and ``example-robot-data:`` names stay."""
    doc = copy.deepcopy(study.document)
    for table, key, kind, top in data_file_fields(doc):
        base = study.origins.get(top, study.path).parent
        table[key] = str((base / table[key]).resolve() if kind in ("gearboxes", "setpoint stream")
                         else resolve(table[key], kind, base).resolve())
    return doc


@dataclass(frozen=True)
class _TimeGrid:
    """The [simulation] table as read, before the drives set the default substeps."""

    table: Table
    step_s: float
    substeps: int | None
    bus_cycle_s: float
    timing: dict[str, Any]


@dataclass(frozen=True)
class _Robot:
    """The [robot] table as read, with the parsed robot model."""

    file: Path
    gearboxes: Path
    gravity: tuple[float, float, float]
    strict_inertia: bool
    locked: dict[str, float]
    payload: Payload | None
    model: Any
    info: Any
    inertia_corrections: dict[str, tuple[float, ...]]


def study_from_document(document: dict[str, Any], path: Path, origins: dict[str, Path] | None = None) -> Study:
    """Validate a parsed study document (``path`` is used for messages and relative paths;
    ``origins``: per top-level key the file that defined it, when ``extends`` merged several). Steps, in the
    order their errors are reported: head, time grid, robot, axes, simulation settings, mechanics, DC links,
    motion."""
    check_depth(document, str(path))
    document = copy.deepcopy(document)
    top = _StudyTable(document, str(path), origins or {})
    name, description = _read_head(top, path)
    grid = _read_time_grid(top)
    robot = _read_robot(top)
    axes = _read_axes(top, robot)
    simulation = _simulation_settings(grid, axes)
    armature = {a.joint: a.drivetrain.motor.rotor_inertia_kg_m2 * a.drivetrain.gearbox.gear_ratio ** 2 for a in axes}
    mechanics = Mechanics(robot.model, [a.joint for a in axes], robot.locked, armature, robot.payload,
                          top.file_of("robot"), robot.gravity, robot.info.mimic, robot.info.inertia_notes,
                          robot.strict_inertia, str(robot.file), robot.inertia_corrections)
    # keep axes in the model's joint order: the simulator's vectors follow it
    order = {j: k for k, j in enumerate(mechanics.joint_names)}
    axes.sort(key=lambda a: order[a.joint])
    buses = read_buses(top, [a.name for a in axes], {a.name: a.drivetrain.inverter.dc_link_capacitance_f for a in axes},
                       top.base_of("bus") if top.has("bus") else top.base_of("buses"), simulation.substep_s,
                       lambda table, name, kind, base: data_file(table, name, kind, base))
    moves, sequences = _read_motion(top, grid.table, axes, mechanics, simulation, buses, str(path))
    economics = read_economics(top)
    hardware = read_hardware(top, buses, lambda table, name, kind, base: data_file(table, name, kind, base),
                             top.base_of("hardware"))
    top.finish()
    return Study(path=path, name=name, description=description, mechanics=mechanics, axes=tuple(axes), moves=moves,
                 simulation=simulation, buses=buses, document=document, sequences=sequences,
                 origins={key: Path(p) for key, p in (origins or {}).items()}, economics=economics, hardware=hardware)


def _read_head(top: _StudyTable, path: Path) -> tuple[str, str]:
    head = top.table("study", {})
    name = head.string("name", path.parent.name if path.stem == "study" else path.stem)
    if not name.strip() or len(name) > 200 or not name.isprintable():
        raise head.error("name", f"is {short_text(name)}; allowed: one line of at most 200 printable characters")
    description = head.string("description", "")
    head.finish()
    return name, description


def _read_time_grid(top: _StudyTable) -> _TimeGrid:
    sim_t = top.table("simulation", {})
    step_s = sim_t.number("step_s", 1e-3, ge=1e-5, le=0.01)
    substeps = sim_t.integer("substeps", ge=1, le=64) if sim_t.has("substeps") else None
    bus_cycle_s = sim_t.number("bus_cycle_s", 2e-3, gt=0.0, le=0.1)
    if abs(bus_cycle_s / step_s - round(bus_cycle_s / step_s)) > 1e-6 or round(bus_cycle_s / step_s) < 1:
        raise sim_t.error("bus_cycle_s", f"is {bus_cycle_s:g} s; allowed: a whole multiple of step_s ({step_s:g} s)")
    timing: dict[str, Any] = dict(
        start_delay_s=sim_t.number("start_delay_s", 0.1, ge=0.0, le=60.0),
        initial_thermal_load=sim_t.number("initial_thermal_load", 0.0, ge=0.0, lt=1.0),
        min_duration_s=sim_t.number("min_duration_s", 0.0, ge=0.0, le=3600.0),
        enable_time_s=sim_t.number("enable_time_s", 0.0, ge=0.0, le=60.0),
        integrator=sim_t.string("integrator", "rk4", choices=("rk4", "rk3")),
        cycle_time_s=sim_t.number("cycle_time_s", ge=10 * bus_cycle_s, le=3600.0) if sim_t.has("cycle_time_s") else None,
        max_cycles=sim_t.integer("max_cycles", 30, ge=2, le=10_000))
    if timing["cycle_time_s"] is not None:
        cycles = timing["cycle_time_s"] / bus_cycle_s
        if abs(cycles - round(cycles)) > 1e-6:
            raise sim_t.error("cycle_time_s", f"is {timing['cycle_time_s']:g} s; allowed: a whole multiple of bus_cycle_s "
                              f"({bus_cycle_s:g} s)")
    if timing["enable_time_s"] > timing["start_delay_s"]:
        raise sim_t.error("enable_time_s", f"is {timing['enable_time_s']:g} s; allowed: <= start_delay_s "
                          f"({timing['start_delay_s']:g} s): the drives must be enabled before the first command")
    sim_t.finish()
    return _TimeGrid(sim_t, step_s, substeps, bus_cycle_s, timing)


def _read_robot(top: _StudyTable) -> _Robot:
    robot_t = top.table("robot")
    urdf = data_file(robot_t, "model", "robot", top.base_of("robot"))
    gear_path = urdf.parent / "gearboxes.toml"
    if robot_t.has("gearboxes"):  # a path relative to the study; default: beside the URDF
        gear_path = data_file(robot_t, "gearboxes", "gearboxes", top.base_of("robot"))
    gravity = _xyz(robot_t.vector("gravity_m_s2", 3, (0.0, 0.0, -9.81), ge=-1e3, le=1e3))
    strict_inertia = robot_t.boolean("strict_inertia", False)
    locked_t = robot_t.table("locked_configuration", {})
    locked = {k: locked_t.number(k, ge=-1e3, le=1e3) for k in locked_t.keys()}
    locked_t.finish()
    payload = _read_payload(robot_t.table("payload")) if robot_t.has("payload") else None
    corrections_t = robot_t.table("inertia_corrections", {})
    corrections = {joint: corrections_t.vector(joint, 10, ge=-1e6, le=1e6) for joint in corrections_t.keys()}
    corrections_t.finish()
    robot_t.finish()
    full_model, urdf_info = load_robot(urdf)
    if not robot_t.has("gearboxes") and not gear_path.is_file():
        raise robot_t.error("gearboxes", f"missing, and {urdf.name} has no gearboxes.toml beside it; allowed: the path "
                            "of a gearboxes file (gear ratio, efficiencies, friction per driven joint), relative to "
                            "the study")
    return _Robot(urdf, gear_path, gravity, strict_inertia, locked, payload, full_model, urdf_info, corrections)


def _xyz(values: tuple[float, ...]) -> tuple[float, float, float]:
    """A vector of three read by Table.vector (which checked its length)."""
    return (values[0], values[1], values[2])


def _read_payload(pt: Table) -> Payload:
    payload = Payload(frame=pt.string("frame"), mass_kg=pt.number("mass_kg", ge=0.0, le=1e4),
                      center_of_mass_m=_xyz(pt.vector("center_of_mass_m", 3, (0.0, 0.0, 0.0), ge=-100.0, le=100.0)),
                      inertia_kg_m2=_xyz(pt.vector("inertia_kg_m2", 3, (0.0, 0.0, 0.0), ge=0.0, le=1e5)))
    moments = sorted(payload.inertia_kg_m2)
    if moments[0] + moments[1] < moments[2] * (1 - 1e-9):
        raise pt.error("inertia_kg_m2", f"is {list(payload.inertia_kg_m2)}; allowed: principal moments a rigid "
                       "body can have (I1 + I2 >= I3)")
    pt.finish()
    return payload


def _read_axes(top: _StudyTable, robot: _Robot) -> list[Axis]:
    axes_t = top.table("axes")
    if not axes_t.keys():
        raise axes_t.error("", "at least one axis is required")
    if len(axes_t.keys()) > MAX_AXES:
        raise axes_t.error("", f"has {len(axes_t.keys())} axes; allowed: at most {MAX_AXES}")
    check_gearbox_file(robot.gearboxes, [str(n) for n in list(robot.model.names)[1:]],
                       {name: j.type for name, j in robot.info.joints.items()}, str(robot.file))
    axes: list[Axis] = []
    for axis_name in axes_t.keys():
        check_name(axes_t, axis_name, "axis")
        axes.append(_read_axis(axes_t.table(axis_name), axis_name, robot, top.base_of("axes"), axes))
    axes_t.finish()
    return axes


def _read_axis(at: Table, axis_name: str, robot: _Robot, base: Path, earlier: list[Axis]) -> Axis:
    joint = at.string("joint")
    if joint in robot.locked:
        raise at.error("joint", f"{joint!r} is also in robot.locked_configuration; an axis joint cannot be locked")
    if joint in [a.joint for a in earlier]:
        raise at.error("joint", f"{joint!r} is already driven by another axis")
    motor, s_motor = load_motor(data_file(at, "motor", "motor", base),
                                at.table("motor_overrides") if at.has("motor_overrides") else None)
    inverter, controller, s_drive = load_drive(
        data_file(at, "drive", "drive", base),
        at.table("inverter_overrides") if at.has("inverter_overrides") else None,
        at.table("controller_overrides") if at.has("controller_overrides") else None)
    model, urdf = robot.model, robot.file
    if joint not in list(model.names)[1:]:
        described, movable = robot.info.joints.get(joint), ", ".join(list(model.names)[1:])
        if described is not None:
            raise at.error("joint", f"{joint!r} is a {described.type} joint in {urdf}, which has no drive; allowed: "
                           f"its movable joints: {movable}")
        raise at.error("joint", f"no such joint in {urdf}; its joints are: {movable}")
    urdf_joint = robot.info.joints.get(joint)
    friction = (urdf_joint.damping, urdf_joint.friction, urdf.name) if urdf_joint is not None else None
    gearbox, s_gear = load_gearbox(robot.gearboxes, joint,
                                   at.table("gearbox_overrides") if at.has("gearbox_overrides") else None, friction)
    drivetrain = DriveTrain(motor, inverter, controller, gearbox, {**s_motor, **s_drive, **s_gear})
    idx = model.joints[model.getJointId(joint)].idx_q
    lo, hi = float(model.lowerPositionLimit[idx]), float(model.upperPositionLimit[idx])
    v_joint_max = min(float(model.velocityLimit[idx]) or math.inf, motor.max_speed_rad_s / abs(gearbox.gear_ratio))
    q0 = at.number("initial_position_rad")
    if not lo <= q0 <= hi:
        raise at.error("initial_position_rad", f"is {q0:g} rad; allowed: within the joint limits [{lo:g}, {hi:g}] rad "
                       f"(<limit> of {joint!r} in {urdf})")
    vmax = at.number("max_velocity_rad_s", v_joint_max, ge=MIN_VELOCITY, le=v_joint_max)
    amax = at.number("max_acceleration_rad_s2", 10.0, ge=MIN_ACCELERATION, le=MAX_ACCELERATION)
    jmax = at.number("max_jerk_rad_s3", 100.0, ge=MIN_JERK, le=MAX_JERK)
    at.finish()
    return Axis(axis_name, joint, drivetrain, q0, vmax, amax, jmax, v_joint_max, drivetrain.sources)


def _simulation_settings(grid: _TimeGrid, axes: list[Axis]) -> SimulationSettings:
    """The time grid; without ``substeps`` the simulation's controller cycle is the drives' own."""
    substeps, sim_t = grid.substeps, grid.table
    if substeps is None:
        cycles = {a.drivetrain.controller.control_cycle_s for a in axes}
        if len(cycles) > 1:
            raise sim_t.error("substeps", "the drives have different control_cycle_s; allowed: set substeps "
                              "explicitly (all drives of a study run one controller cycle)")
        ratio = grid.step_s / cycles.pop()
        if abs(ratio - round(ratio)) > 1e-6 or not 1 <= round(ratio) <= 64:
            raise sim_t.error("step_s", f"is {grid.step_s:g} s; allowed: a whole multiple (1..64) of the drives' "
                              f"control_cycle_s ({grid.step_s / ratio:g} s), or set substeps explicitly")
        substeps = int(round(ratio))
    simulation = SimulationSettings(step_s=grid.step_s, substeps=substeps, bus_cycle_s=grid.bus_cycle_s, **grid.timing)
    _check_sampling(sim_t, axes, simulation)
    return simulation


def _read_motion(top: _StudyTable, sim_t: Table, axes: list[Axis], mechanics: Mechanics,
                 simulation: SimulationSettings, buses, file: str) -> tuple[tuple, tuple]:
    """The move list, or the cell's sequences; a periodic move list is one sequence."""
    if top.has("sequences"):
        if top.has("moves"):
            raise top.error("moves", "a study has either one move list (moves) or parallel sequences (sequences); "
                            "allowed: one of them")
        if simulation.cycle_time_s is None:
            raise sim_t.error("cycle_time_s", "missing; a study with sequences runs periodically and needs the cell "
                              "cycle time [s]")
        return _read_sequences(top, axes, mechanics, simulation, buses)
    moves = tuple(_read_moves(top, axes, mechanics, simulation.bus_cycle_s, buses))
    sequences: tuple[Sequence, ...] = ()
    if simulation.cycle_time_s is not None:      # periodic operation of a plain move list: one sequence
        sequences = (Sequence("moves", tuple(a.name for a in axes), simulation.start_delay_s,
                              tuple(range(len(moves))), tuple(str(k) for k in range(len(moves))),
                              (None,) * len(moves)),)
        _check_periodic(top.file_of("moves") if top.has("moves") else file, "moves", sequences[0], moves, axes)
    return moves, sequences


class _SequenceTable(Table):
    """A sequence's table, read by _read_moves like the study's top level."""

    def __init__(self, data, file: str, path: str, base: Path):
        super().__init__(data, file, path)
        self._base = base

    def file_of(self, name: str) -> str:
        return self.file

    def base_of(self, name: str) -> Path:
        return self._base


def _read_sequences(top, axes: list[Axis], mechanics: Mechanics, simulation: SimulationSettings, buses):
    """``[sequences.<name>]``: axes, offset_s and ``[[sequences.<name>.moves]]`` (moves as in the move list, plus
    ``name``, ``after = "<sequence>.<move index or name>"`` and ``after_delay_s``). Returns the flat move list
    and the sequences (sequences.py)."""
    all_t = top.table("sequences")
    if not all_t.keys():
        raise all_t.error("", "at least one sequence is required")
    names = [a.name for a in axes]
    owner: dict[str, str] = {}
    moves: list[Move] = []
    raw = []
    for seq_name in all_t.keys():
        check_name(all_t, seq_name, "sequence")
        data = all_t.raw(seq_name)
        if not isinstance(data, dict):
            raise all_t.error(seq_name, "must be a table with axes, offset_s and moves")
        st = _SequenceTable(data, top.file_of("sequences"), all_t.field(seq_name), top.base_of("sequences"))
        seq_axes = st.raw("axes")
        if not isinstance(seq_axes, list) or not seq_axes or any(a not in names for a in seq_axes) \
                or len(set(seq_axes)) != len(seq_axes):
            raise st.error("axes", f"is {short_text(seq_axes)}; allowed: a list of distinct axis names ({', '.join(names)})")
        for a in seq_axes:
            if a in owner:
                raise st.error("axes", f"axis {a} is already in sequence {owner[a]}; allowed: each axis in one sequence")
            owner[a] = seq_name
        offset = st.number("offset_s", 0.0, ge=0.0, lt=simulation.cycle_time_s)
        free_names = st.raw("free_order", [])
        links: list[tuple[str, str | None, float]] = []
        seq_moves = _read_moves(st, axes, mechanics, simulation.bus_cycle_s, buses, sequence_fields=links)
        for k, move in enumerate(seq_moves):
            strangers = [a for a in move.targets if a not in seq_axes]
            if strangers:
                raise InputError(st.file, f"{st.field('moves')}[{k}]", f"moves axis {strangers[0]}, which is not in "
                                 f"this sequence ({', '.join(seq_axes)}); allowed: the sequence's own axes")
        names_here = [l[0] for l in links]
        if not isinstance(free_names, list) or len(free_names) == 1 or len(set(map(str, free_names))) != len(free_names) \
                or any(not isinstance(f, str) or f not in names_here for f in free_names):
            raise st.error("free_order", f"is {short_text(free_names)}; allowed: two or more distinct names of this "
                           f"sequence's moves ({', '.join(names_here)})")
        if any(f.isdigit() for f in free_names):
            raise st.error("free_order", "names a move by its index; allowed: moves with a name (name = \"...\", not "
                           "digits only), which stays the same when the order changes")
        if len(free_names) > MAX_FREE_ORDER:
            raise st.error("free_order", f"has {len(free_names)} moves; allowed: at most {MAX_FREE_ORDER} "
                           f"({math.factorial(MAX_FREE_ORDER)} orders)")
        free = tuple(sorted(names_here.index(f) for f in free_names))
        st.finish()
        first = len(moves)
        moves.extend(seq_moves)
        raw.append((st, seq_name, tuple(seq_axes), offset, tuple(range(first, len(moves))), links, free))
    # resolve "after" to flat indices
    index = {}
    free_sequences = {seq_name for st, seq_name, _, _, flat, links, free in raw if free}
    for st, seq_name, _, _, flat, links, free in raw:
        for i, (k, (move_name, _, _)) in enumerate(zip(flat, links)):
            index[(seq_name, str(i))] = k
            index[(seq_name, move_name)] = k
    sequences = []
    for st, seq_name, seq_axes, offset, flat, links, free in raw:
        after: list[tuple[int, float] | None] = []
        for i, (_, text, delay) in enumerate(links):
            if text is None:
                after.append(None)
                continue
            field = f"{st.field('moves')}[{i}].after"
            seq_part, _, move_part = text.partition(".")
            if seq_part not in all_t.keys():
                raise InputError(st.file, field, f"is {short_text(text)}: no sequence {seq_part!r}; allowed: "
                                 f"\"<sequence>.<move index or name>\" of the sequences {', '.join(all_t.keys())}")
            if (seq_part, move_part) not in index:
                raise InputError(st.file, field, f"is {short_text(text)}: sequence {seq_part} has no move {move_part!r}")
            if seq_part in free_sequences and move_part.isdigit():
                raise InputError(st.file, field, f"is {short_text(text)}: sequence {seq_part} has a free order, so its moves "
                                 "are named by name, not by index; allowed: \"<sequence>.<move name>\"")
            after.append((index[(seq_part, move_part)], delay))
        sequence = Sequence(seq_name, seq_axes, offset, flat, tuple(l[0] for l in links), tuple(after), free)
        _check_periodic(st.file, st.path, sequence, moves, axes)
        sequences.append(sequence)
    all_t.finish()
    # precedence without cycles, checked now (the schedule itself needs the moves' durations: at planning)
    schedule_cell(sequences, [0.0] * len(moves), [0.0] * len(moves), simulation.bus_cycle_s, top.file_of("sequences"))
    return tuple(moves), tuple(sequences)


def _check_periodic(file: str, field: str, sequence: Sequence, moves, axes: list[Axis]) -> None:
    """A cycle that repeats: the sequence ends each of its axes where it starts."""
    position = {a.name: a.initial_position for a in axes}
    for k in sequence.moves:
        position.update(moves[k].targets)
    for a in axes:
        if a.name in sequence.axes and abs(position[a.name] - a.initial_position) > 1e-6:
            raise InputError(file, field, f"ends axis {a.name} at {position[a.name]:.6g} rad but starts it at "
                             f"{a.initial_position:.6g} rad; allowed: moves that return every axis to its start (the "
                             "cycle repeats)")


def _check_sampling(sim_t: Table, axes: list[Axis], simulation: SimulationSettings) -> None:
    """The controller cycle must resolve the loops it samples, else the closed loop (and the integrator on it)
    is unstable and the run diverges: w_c h <= 1 for the current and velocity loops, h R / L <= 1 for the
    winding (RK4 is stable to about 2.8 on the real axis, RK3 to 2.5)."""
    h = simulation.substep_s
    where = "substeps" if sim_t.has("substeps") else "step_s"
    for a in axes:
        c, m = a.drivetrain.controller, a.drivetrain.motor
        for what, rate in (("current_loop_bandwidth_hz", 2 * math.pi * c.current_loop_bandwidth_hz),
                           ("velocity_loop_bandwidth_hz", 2 * math.pi * c.velocity_loop_bandwidth_hz),
                           ("the winding's R/L", m.phase_resistance_ohm / m.phase_inductance_h)):
            if rate * h > 1.0:
                raise sim_t.error(where, f"gives a controller cycle of {h * 1e6:.4g} us, too long for axis {a.name}'s "
                                  f"{what} ({rate:.4g} 1/s): the sampled loop would be unstable; allowed: a cycle of at "
                                  f"most {1e6 / rate:.4g} us (a smaller step_s or more substeps)")


def _read_stream_move(mt: Table, axes: list[Axis], mechanics: Mechanics, bus_cycle_s: float, base: Path) -> Move:
    """A CSP move: ``setpoints`` names a CSV stream (setpoints.py), ``interpolation`` the drive's fine
    interpolation; no targets or limits (the stream is the motion)."""
    for name in ("targets_rad", "max_velocity_rad_s", "max_acceleration_rad_s2", "max_jerk_rad_s3", "synchronized"):
        if mt.has(name):
            raise mt.error(name, "a move with setpoints (CSP) is its stream; allowed: setpoints, interpolation, "
                           "dwell_s, min_dwell_s")
    path = data_file(mt, "setpoints", "setpoint stream", base)
    interpolation = mt.string("interpolation", "cubic", choices=tuple(INTERPOLATIONS))
    by_name = {a.name: a for a in axes}
    limits = {}
    for a in axes:
        k = mechanics.joint_names.index(a.joint)
        limits[a.name] = (mechanics.lower_limits[k], mechanics.upper_limits[k], a.velocity_limit)
    stream = read_stream(path, mt.field("setpoints"), mt.file, list(by_name), bus_cycle_s, interpolation, limits)
    return _move_of(mt, {name: stream.final(c) for c, name in enumerate(stream.axes)}, axes, stream=stream)


def _move_of(mt: Table, targets: dict[str, float], axes: list[Axis], **motion) -> Move:
    """The move of ``mt`` that streams (``stream`` or ``path`` in ``motion``) to ``targets``: its limits
    (unused) the axes'."""
    by_name = {a.name: a for a in axes}
    defaults = {attr: {name: getattr(by_name[name], attr) for name in targets}
                for attr in ("max_velocity", "max_acceleration", "max_jerk")}
    dwell = mt.number("dwell_s", 0.0, ge=0.0, le=3600.0)
    move = Move(targets=targets, dwell_s=dwell, min_dwell_s=mt.number("min_dwell_s", dwell, ge=0.0, le=dwell),
                max_velocity=defaults["max_velocity"], max_acceleration=defaults["max_acceleration"],
                max_jerk=defaults["max_jerk"], **motion)
    mt.finish()
    return move


def regeneration_credit_and_voltage(buses, axis_name: str) -> tuple[float, float]:
    """Share of braking energy the DC link of ``axis_name`` returns, for the energy-optimal timing: an ideal
    supply all of it, a regenerative one its efficiency, a diode supply none (what the capacitor can store
    is not counted: the timing does not rely on it); and the link's nominal voltage [V] (540 V without one)."""
    for bus in buses:
        if axis_name in bus.axes:
            return ({"ideal": 1.0, "regenerative": bus.supply.efficiency}.get(bus.supply.type, 0.0),
                    bus.supply.nominal_voltage_v)
    return 0.0, 540.0


def _read_path_move(mt: Table, axes: list[Axis], mechanics: Mechanics, bus_cycle_s: float,
                    start: np.ndarray, buses) -> Move:
    """A path move: ``path = {axes, waypoints_rad}``, timed by ``timing`` (path_moves.py) and streamed in CSP."""
    for name in ("targets_rad", "max_velocity_rad_s", "max_acceleration_rad_s2", "max_jerk_rad_s3", "synchronized",
                 "setpoints", "interpolation"):
        if mt.has(name):
            raise mt.error(name, "a path move is timed along its path; allowed: path, timing, duration_s, dwell_s, "
                           "min_dwell_s")
    names = [a.name for a in axes]
    pt = mt.table("path")
    moving = pt.raw("axes", names)
    if not isinstance(moving, list) or not moving or any(a not in names for a in moving) or len(set(moving)) != len(moving):
        raise pt.error("axes", f"is {short_text(moving)}; allowed: a list of distinct axis names ({', '.join(names)})")
    rows = pt.raw("waypoints_rad")
    if not isinstance(rows, list) or not 2 <= len(rows) <= MAX_WAYPOINTS:
        raise pt.error("waypoints_rad", f"allowed: a list of 2 to {MAX_WAYPOINTS} waypoints, each a list of "
                       f"{len(moving)} positions [rad] ({', '.join(moving)})")
    columns = [names.index(a) for a in moving]
    waypoints = np.array([_waypoint(pt, k, row, moving, columns, mechanics) for k, row in enumerate(rows)])
    pt.finish()
    timing = mt.string("timing", "time-optimal", choices=TIMINGS)
    duration = mt.number("duration_s", ge=1e-3, le=3600.0) if mt.has("duration_s") else None
    if duration is None and timing != "time-optimal":
        raise mt.error("duration_s", f"missing; a {timing} timing needs the duration [s]")
    if duration is not None and timing == "time-optimal":
        raise mt.error("duration_s", "only a uniform or energy-optimal timing takes a duration; this move's timing is "
                       "'time-optimal'")
    plan = PathPlan(mt.file, mt.field("path"), tuple(names), tuple(columns), np.array(start, dtype=float), waypoints,
                    timing, duration, mechanics, tuple(axes), bus_cycle_s, *regeneration_credit_and_voltage(buses, moving[0]))
    return _move_of(mt, dict(zip(moving, waypoints[-1].tolist())), axes, path=plan)


def _waypoint(pt: Table, k: int, row, moving: list[str], columns: list[int], mechanics: Mechanics) -> list[float]:
    field = f"{pt.field('waypoints_rad')}[{k}]"
    if not isinstance(row, list) or len(row) != len(moving):
        raise InputError(pt.file, field, f"is {short_text(row)}; allowed: {len(moving)} positions [rad] ({', '.join(moving)})")
    out = []
    for c, value in enumerate(row):
        value = check_number(value, pt.file, f"{field}[{c}]")
        lo, hi = mechanics.lower_limits[columns[c]], mechanics.upper_limits[columns[c]]
        if not lo <= value <= hi:
            raise InputError(pt.file, f"{field}[{c}]", f"is {value:g} rad; allowed: within the joint limits of "
                             f"{moving[c]} [{lo:g}, {hi:g}] rad")
        out.append(value)
    return out


def _read_moves(top: "_StudyTable | _SequenceTable", axes: list[Axis], mechanics: Mechanics, bus_cycle_s: float, buses=(),
                sequence_fields: list | None = None) -> list[Move]:
    """The move list of ``top``; ``sequence_fields``, when given, receives per move (name, after, after_delay_s),
    the fields a sequence's moves may have besides a move's."""
    by_name = {a.name: a for a in axes}
    moves = []
    tables = top.list_of_tables("moves", [])
    if len(tables) > MAX_MOVES:
        raise InputError(top.file_of("moves"), "moves", f"has {len(tables)} moves; allowed: at most {MAX_MOVES}")
    position = np.array([a.initial_position for a in axes], dtype=float)   # where each move starts
    for k, mt in enumerate(tables):
        if sequence_fields is not None:
            after = mt.string("after") if mt.has("after") else None
            delay = mt.number("after_delay_s", 0.0, ge=0.0, le=3600.0)
            if delay and after is None:
                raise mt.error("after_delay_s", "goes with after = \"<sequence>.<move>\"")
            move_name = mt.string("name", str(k))
            if not move_name or len(move_name) > 100 or not move_name.isprintable() or "." in move_name:
                raise mt.error("name", f"is {short_text(move_name)}; allowed: up to 100 printable characters without '.'")
            if move_name in [f[0] for f in sequence_fields]:     # after = "<sequence>.<name>" would be ambiguous
                raise mt.error("name", f"is {short_text(move_name)}, the name (or index) of another move of this sequence; "
                               "allowed: a name no other move of the sequence has")
            sequence_fields.append((move_name, after, delay))
        if mt.has("setpoints") or mt.has("path"):
            move = (_read_stream_move(mt, axes, mechanics, bus_cycle_s, top.base_of("moves")) if mt.has("setpoints")
                    else _read_path_move(mt, axes, mechanics, bus_cycle_s, position, buses))
            moves.append(move)
            for name, value in move.targets.items():
                position[[a.name for a in axes].index(name)] = value
            continue
        targets_t = mt.table("targets_rad")
        if not targets_t.keys():
            raise mt.error("targets_rad", "at least one axis target is required")
        targets = {}
        for axis_name in targets_t.keys():
            if axis_name not in by_name:
                raise targets_t.error(axis_name, f"unknown axis; axes are: {', '.join(by_name)}")
            value = targets_t.number(axis_name)
            k = mechanics.joint_names.index(by_name[axis_name].joint)
            lo, hi = mechanics.lower_limits[k], mechanics.upper_limits[k]
            if not lo <= value <= hi:
                raise targets_t.error(axis_name, f"is {value:g} rad; allowed: within the joint limits [{lo:g}, {hi:g}] rad")
            targets[axis_name] = value
        targets_t.finish()
        limits = {}
        for key, attr in (("max_velocity_rad_s", "max_velocity"), ("max_acceleration_rad_s2", "max_acceleration"),
                          ("max_jerk_rad_s3", "max_jerk")):
            lt = mt.table(key, {})
            values = {}
            for axis_name in targets:
                default = getattr(by_name[axis_name], attr)
                upper = by_name[axis_name].velocity_limit if attr == "max_velocity" else None
                if upper is not None:
                    values[axis_name] = lt.number(axis_name, default, ge=MIN_VELOCITY, le=upper * (1 + 1e-12))
                elif attr == "max_acceleration":
                    values[axis_name] = lt.number(axis_name, default, ge=MIN_ACCELERATION, le=MAX_ACCELERATION)
                else:
                    values[axis_name] = lt.number(axis_name, default, ge=MIN_JERK, le=MAX_JERK)
            for extra in lt.keys():
                if extra not in targets:
                    raise lt.error(extra, f"no target for this axis in this move; moving axes: {', '.join(targets)}")
            lt.finish()
            limits[attr] = values
        dwell = mt.number("dwell_s", 0.0, ge=0.0, le=3600.0)
        moves.append(Move(targets=targets, dwell_s=dwell, synchronized=mt.boolean("synchronized", True),
                          min_dwell_s=mt.number("min_dwell_s", dwell, ge=0.0, le=dwell),
                          max_velocity=limits["max_velocity"], max_acceleration=limits["max_acceleration"],
                          max_jerk=limits["max_jerk"]))
        mt.finish()
        for name, value in targets.items():
            position[[a.name for a in axes].index(name)] = value
    return moves


def bus_membership(study: Study) -> np.ndarray:
    """A[b, k] = 1 when axis k is on bus b."""
    names = study.axis_names
    A = np.zeros((len(study.buses), len(names)))
    for b, bus in enumerate(study.buses):
        for a in bus.axes:
            A[b, names.index(a)] = 1.0
    return A


def initial_positions(study: Study) -> np.ndarray:
    """The axes' start positions [rad or m], in the study's order."""
    return np.array([a.initial_position for a in study.axes], dtype=float)
