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
from ..model.drivetrain import DrivetrainSetup, read_drivetrain
from ..model.hardware import Economics, HardwareSetup, read_economics, read_hardware
from ..model.mechanics import Mechanics
from ..model.schema import apply_override, check_depth, cut, read_toml, short_text
from ..motion.interpolator import Move
from ..paths import studies_dir
from .files import StudyTable, data_file, portable_document
from .motion import read_motion
from .parts import read_axes, read_head, read_robot, read_time_grid, simulation_settings
from .standby import Standby, read_standby
from .types import Axis, SimulationSettings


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
    #: ``[standby]``: the power-saving mode of each axis in each dwell and of each DC link (default: all hold)
    standby: Standby = field(default_factory=Standby)
    #: ``[drivetrain]``: the catalogue of motors, gearboxes and drives the optimiser may choose from (None: no
    #: drive-train decision)
    drivetrain: DrivetrainSetup | None = None

    def __post_init__(self) -> None:
        for name in ("document", "origins"):
            object.__setattr__(self, name, freeze(getattr(self, name)))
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
            study.economics, study.hardware, study.standby, study.drivetrain)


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
    merged = extended(merged, document)
    for key in set(origins) - set(merged):
        origins.pop(key)
    origins.update({key: path for key in document})
    return merged, origins


def extended(base: dict[str, Any], variant: dict[str, Any]) -> dict[str, Any]:
    """``extends``' rule: the base document with every top-level table (or value) the variant defines replacing
    the base's one whole (a variant's DC links replace the base's in either form, ``bus`` or ``buses``)."""
    merged = dict(base)
    if "bus" in variant or "buses" in variant:
        for key in ("bus", "buses"):
            merged.pop(key, None)
    merged.update({key: value for key, value in variant.items() if key != "extends"})
    return merged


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


def study_from_document(document: dict[str, Any], path: Path, origins: dict[str, Path] | None = None) -> Study:
    """Validate a parsed study document (``path`` is used for messages and relative paths;
    ``origins``: per top-level key the file that defined it, when ``extends`` merged several). Steps, in the
    order their errors are reported: head, time grid, robot, axes, simulation settings, mechanics, DC links,
    motion."""
    check_depth(document, str(path))
    document = copy.deepcopy(document)
    top = StudyTable(document, str(path), origins or {})
    name, description = read_head(top, path)
    grid = read_time_grid(top)
    robot = read_robot(top)
    axes = read_axes(top, robot)
    simulation = simulation_settings(grid, axes)
    armature = {a.joint: a.drivetrain.reflected_inertia_kg_m2 for a in axes}
    mechanics = Mechanics(robot.model, [a.joint for a in axes], robot.locked, armature, robot.payload,
                          top.file_of("robot"), robot.gravity, robot.info.mimic, robot.info.inertia_notes,
                          robot.strict_inertia, str(robot.file), robot.inertia_corrections)
    # keep axes in the model's joint order: the simulator's vectors follow it
    order = {j: k for k, j in enumerate(mechanics.joint_names)}
    axes.sort(key=lambda a: order[a.joint])
    buses = read_buses(top, [a.name for a in axes], {a.name: a.drivetrain.inverter.dc_link_capacitance_f for a in axes},
                       top.base_of("bus") if top.has("bus") else top.base_of("buses"), simulation.substep_s,
                       lambda table, name, kind, base: data_file(table, name, kind, base))
    moves, sequences = read_motion(top, grid.table, axes, mechanics, simulation, buses, str(path))
    standby = read_standby(top, axes, [b.name for b in buses])
    economics = read_economics(top)
    hardware = read_hardware(top, buses, lambda table, name, kind, base: data_file(table, name, kind, base),
                             top.base_of("hardware"))
    drivetrain = read_drivetrain(top, [a.name for a in axes], lambda table, name, kind, base: data_file(
        table, name, kind, base), top.base_of("drivetrain"))
    top.finish()
    return Study(path=path, name=name, description=description, mechanics=mechanics, axes=tuple(axes), moves=moves,
                 simulation=simulation, buses=buses, document=document, sequences=sequences,
                 origins={key: Path(p) for key, p in (origins or {}).items()}, economics=economics, hardware=hardware,
                 standby=standby, drivetrain=drivetrain)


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
