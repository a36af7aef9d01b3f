"""A study's data files and table names: resolving and checking the data-file references (shipped names,
paths relative to the file that wrote them, published robots), the names of axes, links and sequences, and the
portable document (every data path absolute) a study is written and compared by."""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..model.schema import MISSING, Table, short_text
from ..paths import PUBLISHED_PREFIX, is_shipped_name, resolve


class StudyTable(Table):
    """The top level of a study: each table is read with the file it came from (``extends``)."""

    def __init__(self, data: Any, file: str, origins: dict[str, Path]):
        super().__init__(data, file)
        self.origins = origins

    def file_of(self, name: str) -> str:
        """The file that defined the top-level table ``name`` (``extends``), else this one."""
        return str(self.origins.get(name, self.file))

    def base_of(self, name: str) -> Path:
        """The folder relative data-file paths in the table ``name`` start from."""
        return Path(self.file_of(name)).parent

    def table(self, name: str, default: Any = MISSING) -> Table:
        """The sub-table ``name``, read with the file that defined it (``default`` when missing)."""
        value = self._get(name, default)
        return Table(value, self.file_of(name), name)

    def list_of_tables(self, name: str, default: Any = MISSING) -> list[Table]:
        """The array of tables ``name``, each read with the file that defined it (``default`` when missing)."""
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
    tables.append((document.get("drivetrain", {}), "catalogue", "catalogue", "drivetrain"))
    for sequence in document.get("sequences", {}).values():
        tables += [(move, "setpoints", "setpoint stream", "sequences")
                   for move in (sequence.get("moves", []) if isinstance(sequence, dict) else [])]
    return [(table, key, kind, top) for table, key, kind, top in tables
            if isinstance(table, dict) and _is_path(table.get(key), kind)]


def portable_document(study: Any) -> dict[str, Any]:
    """A copy of the study's document whose data-file references are absolute paths, each resolved against the
    folder of the file that wrote it (``extends`` chains across folders): a study written anywhere from it loads
    the same files. Shipped names (``kr10_r1100_2``, ``msk050b_0600``) and ``example-robot-data:`` names stay."""
    doc = copy.deepcopy(study.document)
    for table, key, kind, top in data_file_fields(doc):
        base = study.origins.get(top, study.path).parent
        table[key] = str((base / table[key]).resolve() if kind in ("gearboxes", "setpoint stream")
                         else resolve(table[key], kind, base).resolve())
    return doc
