"""Typed, path-aware reading of TOML tables.

A :class:`Table` wraps one TOML table together with the file it came from and
its dotted path, so that every error names file, field and the allowed range.
Reading a field marks it as used; :meth:`Table.finish` rejects any key that was
never read (typos must not be silently ignored).
"""

from __future__ import annotations

import hashlib
import math
import re
import tomllib
from pathlib import Path
from typing import Any

from ..caches import remember
from ..errors import ArgumentError, InputError

MISSING = object()


#: a decimal number as data files write it: ASCII digits only, optional sign, fraction, exponent
DECIMAL_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
#: documented limits of any TOML input (docs/study-format.md): file size, nesting depth, --set key parts
MAX_TOML_BYTES = 10_000_000
MAX_DEPTH = 32
#: integers beyond this are not exact as floats; no count or index in a study comes near it
MAX_INTEGER = 2 ** 53


def read_toml(path: Path, field: str = "") -> dict[str, Any]:
    """Parse a TOML file; a missing, oversized, too deeply nested or unparsable file raises
    :class:`InputError` naming the file (``field``: the field of another file that names this one,
    added to the message)."""
    path = Path(path)
    where = f" (named by {field})" if field else ""
    try:
        size = path.stat().st_size if path.is_file() else None
    except (OSError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else type(exc).__name__
        raise InputError(str(path)[:300], "", f"cannot be read ({reason}){where}") from None
    if size is None:
        raise InputError(str(path), "", f"file not found{where}")
    if size > MAX_TOML_BYTES:
        raise InputError(str(path), "", f"is {size} bytes; allowed: at most {MAX_TOML_BYTES}{where}")
    try:
        data = path.read_bytes()
        key = (str(path.resolve()), hashlib.blake2b(data, digest_size=16).digest())
        if key in _PARSED:
            return _copy_tree(_PARSED[key])
        document = tomllib.loads(data.decode("utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(str(path), "", f"not valid TOML ({exc}){where}") from None
    except RecursionError:
        raise InputError(str(path), "", f"nested too deeply; allowed: at most {MAX_DEPTH} levels{where}") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else type(exc).__name__
        raise InputError(str(path), "", f"cannot be read ({reason}){where}") from None
    check_depth(document, str(path))
    remember(_PARSED, key, document, limit=256)
    return _copy_tree(document)


def _copy_tree(node: Any) -> Any:
    """A copy of a parsed TOML document: its tables and arrays copied, its values (str, numbers, dates:
    immutable) shared; several times faster than copy.deepcopy, which the caching above relies on."""
    if isinstance(node, dict):
        return {k: _copy_tree(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_copy_tree(v) for v in node]
    return node


#: documents parsed before, by file and content hash: a sweep loads the same motor, drive and supply files for
#: every case, and parsing them was most of a case's load time (the caller gets a copy it may change)
_PARSED: dict[tuple[str, bytes], dict[str, Any]] = {}


def check_depth(document: Any, file: str) -> None:
    """Reject documents nested deeper than :data:`MAX_DEPTH` (iteratively: no recursion limit to hit)."""
    stack = [(document, 0, "")]
    while stack:
        node, depth, where = stack.pop()
        if depth > MAX_DEPTH:
            raise InputError(file, where, f"nested too deeply; allowed: at most {MAX_DEPTH} levels of tables and arrays")
        if isinstance(node, dict):
            stack.extend((v, depth + 1, f"{where}.{k}" if where else str(k)) for k, v in node.items())
        elif isinstance(node, list):
            stack.extend((v, depth + 1, f"{where}[{k}]") for k, v in enumerate(node))


def _describe_range(gt=None, ge=None, lt=None, le=None) -> str:
    parts = []
    if gt is not None:
        parts.append(f"> {gt:g}")
    if ge is not None:
        parts.append(f">= {ge:g}")
    if lt is not None:
        parts.append(f"< {lt:g}")
    if le is not None:
        parts.append(f"<= {le:g}")
    return " and ".join(parts) if parts else "any finite number"


def short_text(value: Any, limit: int = 60) -> str:
    """repr of a value for a message, cut to ``limit`` characters."""
    return cut(repr(value), limit)


def cut(text: str, limit: int = 60) -> str:
    """``text`` for a message, cut to ``limit`` characters."""
    return text if len(text) <= limit else text[:limit] + f"... ({len(text)} characters)"


class Table:
    """One TOML table with its origin, read field by field."""

    def __init__(self, data: Any, file: str | Path, path: str = ""):
        self.file = str(file)
        self.path = path
        if not isinstance(data, dict):
            raise InputError(self.file, path or "(top level)", f"must be a table, got {type(data).__name__}")
        self.data = data
        self._used: set[str] = set()

    # -- helpers ---------------------------------------------------------
    def field(self, name: str) -> str:
        """The dotted path of ``name`` inside the file (the table's own path for an empty name)."""
        if not name:
            return self.path
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, problem: str) -> InputError:
        """An InputError naming the file, the field ``name`` and ``problem``."""
        return InputError(self.file, self.field(name), problem)

    def has(self, name: str) -> bool:
        """Whether the table has the field ``name``."""
        return name in self.data

    def keys(self) -> list[str]:
        """The table's field names, in file order."""
        return list(self.data.keys())

    def _get(self, name: str, default: Any) -> Any:
        self._used.add(name)
        if name in self.data:
            return self.data[name]
        if default is MISSING:
            raise self.error(name, "missing required field")
        return default

    # -- typed readers ---------------------------------------------------
    def number(self, name: str, default: Any = MISSING, *, gt=None, ge=None, lt=None, le=None) -> float:
        """The finite number ``name`` within the given bounds (``default`` when missing; else an error)."""
        value = self._get(name, default)
        return check_number(value, self.file, self.field(name), gt=gt, ge=ge, lt=lt, le=le)

    def integer(self, name: str, default: Any = MISSING, *, ge=None, le=None) -> int:
        """The integer ``name`` within the given bounds (``default`` when missing)."""
        value = self._get(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {short_text(value)}")
        le = MAX_INTEGER if le is None else le
        if (ge is not None and value < ge) or value > le or value < -MAX_INTEGER:
            raise self.error(name, f"is {short_text(value)}; allowed: an integer {_describe_range(ge=ge, le=le)}")
        return value

    def string(self, name: str, default: Any = MISSING, *, choices: tuple[str, ...] | None = None) -> str:
        """The string ``name``, one of ``choices`` when given (``default`` when missing)."""
        value = self._get(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {short_text(value)}")
        if choices is not None and value not in choices:
            raise self.error(name, f"is {short_text(value)}; allowed: {', '.join(repr(c) for c in choices)}")
        return value

    def boolean(self, name: str, default: Any = MISSING) -> bool:
        """The boolean ``name`` (``default`` when missing)."""
        value = self._get(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {short_text(value)}")
        return value

    def vector(self, name: str, length: int, default: Any = MISSING, **limits) -> tuple[float, ...]:
        """The list of ``length`` numbers ``name``, each within ``limits`` (``default`` when missing)."""
        value = self._get(name, default)
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise self.error(name, f"must be a list of {length} numbers, got {short_text(value)}")
        return tuple(check_number(v, self.file, f"{self.field(name)}[{k}]", **limits) for k, v in enumerate(value))

    def table(self, name: str, default: Any = MISSING) -> "Table":
        """The sub-table ``name`` as a Table of its own (``default`` when missing)."""
        value = self._get(name, default)
        return Table(value, self.file, self.field(name))

    def list_of_tables(self, name: str, default: Any = MISSING) -> list["Table"]:
        """The array of tables ``name``, each as a Table (``default`` when missing)."""
        value = self._get(name, default)
        if not isinstance(value, list):
            raise self.error(name, f"must be an array of tables, got {type(value).__name__}")
        return [Table(item, self.file, f"{self.field(name)}[{k}]") for k, item in enumerate(value)]

    def raw(self, name: str, default: Any = MISSING) -> Any:
        """The value of ``name`` unchecked (``default`` when missing); marks it read."""
        return self._get(name, default)

    def finish(self) -> None:
        """Reject keys that were never read."""
        unknown = [k for k in self.data if k not in self._used]
        if unknown:
            allowed = ", ".join(sorted(self._used)) or "(none)"
            raise self.error(unknown[0], f"unknown field; allowed here: {allowed}")


def check_number(value: Any, file: str, field: str, *, gt=None, ge=None, lt=None, le=None) -> float:
    """Validate one number (not bool, finite, in range) and return it as float."""
    allowed = _describe_range(gt, ge, lt, le)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(file, field, f"must be a number, got {short_text(value)}")
    try:
        value = float(value)
    except OverflowError:   # an integer with hundreds of digits
        raise InputError(file, field, f"is an integer of {len(str(abs(value)))} digits; allowed: {allowed}") from None
    if not math.isfinite(value):
        raise InputError(file, field, f"is {value}; allowed: {allowed}")
    if (gt is not None and not value > gt) or (ge is not None and not value >= ge) or (
        lt is not None and not value < lt) or (le is not None and not value <= le):
        raise InputError(file, field, f"is {value:g}; allowed: {allowed}")
    return value


class SourcedTable(Table):
    """A table of data-sheet parameters, each written ``name = {value = ..., source = "..."}``.

    The source is required so that every number in the data files can be traced;
    an estimate says ``"estimate: <why>"``.
    """

    def __init__(self, data: Any, file: str | Path, path: str = ""):
        super().__init__(data, file, path)
        self.sources: dict[str, str] = {}

    def _get(self, name: str, default: Any) -> Any:
        entry = super()._get(name, default)
        if entry is default and name not in self.data:
            return entry
        if not isinstance(entry, dict) or set(entry) != {"value", "source"}:
            raise self.error(name, 'must be a table {value = <number>, source = "<where it comes from>"}')
        source = entry["source"]
        if not isinstance(source, str) or not source.strip():
            raise InputError(self.file, self.field(name) + ".source", "must be a non-empty string")
        self.sources[name] = source
        return entry["value"]

    def table(self, name: str, default: Any = MISSING) -> "Table":  # pragma: no cover - not used on sourced tables
        """Not available: a sourced table holds parameters only."""
        raise TypeError("SourcedTable holds parameters only")


def _override_error(parameter: str, field: str, problem: str) -> ArgumentError:
    return ArgumentError(parameter, problem, field)


def apply_override(data: dict[str, Any], dotted: str, value_text: str, parameter: str = "overrides") -> None:
    """Apply one ``KEY=VALUE`` override to a parsed TOML document in place; errors name ``parameter``, the
    argument it came in (``overrides`` of load_study, ``changes`` of Study.with_changes; the CLI says ``--set``).

    ``KEY`` is a dotted path; integer parts index arrays (``moves.0.dwell_s``).
    ``VALUE`` is parsed as a TOML value (``1.5``, ``true``, ``[1, 2]``, ``"text"``);
    anything that does not parse is taken as a plain string.
    """
    shown = cut(dotted)
    if not dotted or any(part == "" for part in dotted.split(".")):
        raise _override_error(parameter, shown, "KEY must be a dotted path such as simulation.step_s")
    if len(dotted.split(".")) > MAX_DEPTH:
        raise _override_error(parameter, shown, f"has {len(dotted.split('.'))} parts; allowed: at most {MAX_DEPTH}")
    if any(not ch.isprintable() for ch in dotted + value_text):
        raise _override_error(parameter, shown, "KEY=VALUE must be one line of printable characters (no newline, tab or "
                         "control character)")
    try:
        parsed = tomllib.loads(f"v = {value_text}")
        value = parsed["v"]
    except tomllib.TOMLDecodeError:
        value = value_text
    except RecursionError:
        raise _override_error(parameter, shown, f"the value is nested too deeply; allowed: at most {MAX_DEPTH} levels") from None
    check_depth(value, parameter)
    parts = dotted.split(".")
    node: Any = data
    for depth, part in enumerate(parts[:-1]):
        node = _child(node, part, ".".join(parts[: depth + 1]), True, parameter)
    last = parts[-1]
    if isinstance(node, list):
        index = _index(node, last, dotted, parameter)
        node[index] = value
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise _override_error(parameter, cut(dotted), f"{'.'.join(parts[:-1])} is a value, not a table")


def _index(node: list, part: str, dotted: str, parameter: str) -> int:
    # ASCII digits only: str.isdigit() admits superscripts and other scripts' digits that int() rejects
    if not re.fullmatch("[0-9]{1,9}", part) or int(part) >= len(node):
        raise _override_error(parameter, cut(dotted), f"index {short_text(part)} is not in 0..{len(node) - 1}")
    return int(part)


def _child(node: Any, part: str, dotted: str, create: bool, parameter: str) -> Any:
    if isinstance(node, list):
        return node[_index(node, part, dotted, parameter)]
    if not isinstance(node, dict):
        raise _override_error(parameter, cut(dotted), "cannot descend into a value")
    if part not in node:
        if not create:
            raise _override_error(parameter, cut(dotted), "no such field")
        node[part] = {}
    return node[part]
