"""Typed, path-aware reading of TOML tables.

A :class:`Table` wraps one TOML table together with the file it came from and
its dotted path, so that every error names file, field and the allowed range.
Reading a field marks it as used; :meth:`Table.finish` rejects any key that was
never read (typos must not be silently ignored).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from .errors import InputError

_MISSING = object()


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; a missing or unparsable file raises :class:`InputError`."""
    path = Path(path)
    if not path.is_file():
        raise InputError(str(path), "", "file not found")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(str(path), "", f"not valid TOML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(str(path), "", f"cannot be read ({exc})") from None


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
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, problem: str) -> InputError:
        return InputError(self.file, self.field(name), problem)

    def has(self, name: str) -> bool:
        return name in self.data

    def keys(self) -> list[str]:
        return list(self.data.keys())

    def _get(self, name: str, default: Any) -> Any:
        self._used.add(name)
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise self.error(name, "missing required field")
        return default

    # -- typed readers ---------------------------------------------------
    def number(self, name: str, default: Any = _MISSING, *, gt=None, ge=None, lt=None, le=None) -> float:
        value = self._get(name, default)
        return check_number(value, self.file, self.field(name), gt=gt, ge=ge, lt=lt, le=le)

    def integer(self, name: str, default: Any = _MISSING, *, ge=None, le=None) -> int:
        value = self._get(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {value!r}")
        if (ge is not None and value < ge) or (le is not None and value > le):
            raise self.error(name, f"is {value}; allowed: {_describe_range(ge=ge, le=le)}")
        return value

    def string(self, name: str, default: Any = _MISSING, *, choices: tuple[str, ...] | None = None) -> str:
        value = self._get(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.error(name, f"is {value!r}; allowed: {', '.join(repr(c) for c in choices)}")
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        value = self._get(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {value!r}")
        return value

    def vector(self, name: str, length: int, default: Any = _MISSING, **limits) -> tuple[float, ...]:
        value = self._get(name, default)
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise self.error(name, f"must be a list of {length} numbers, got {value!r}")
        return tuple(check_number(v, self.file, f"{self.field(name)}[{k}]", **limits) for k, v in enumerate(value))

    def table(self, name: str, default: Any = _MISSING) -> "Table":
        value = self._get(name, default)
        return Table(value, self.file, self.field(name))

    def list_of_tables(self, name: str, default: Any = _MISSING) -> list["Table"]:
        value = self._get(name, default)
        if not isinstance(value, list):
            raise self.error(name, f"must be an array of tables, got {type(value).__name__}")
        return [Table(item, self.file, f"{self.field(name)}[{k}]") for k, item in enumerate(value)]

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        return self._get(name, default)

    def finish(self) -> None:
        """Reject keys that were never read."""
        unknown = [k for k in self.data if k not in self._used]
        if unknown:
            allowed = ", ".join(sorted(self._used)) or "(none)"
            raise self.error(unknown[0], f"unknown field; allowed here: {allowed}")


def check_number(value: Any, file: str, field: str, *, gt=None, ge=None, lt=None, le=None) -> float:
    """Validate one number (not bool, finite, in range) and return it as float."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(file, field, f"must be a number, got {value!r}")
    value = float(value)
    allowed = _describe_range(gt, ge, lt, le)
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

    def table(self, name: str, default: Any = _MISSING) -> "Table":  # pragma: no cover - not used on sourced tables
        raise TypeError("SourcedTable holds parameters only")


def apply_override(data: dict[str, Any], dotted: str, value_text: str) -> None:
    """Apply one ``KEY=VALUE`` override (``--set``) to a parsed TOML document in place.

    ``KEY`` is a dotted path; integer parts index arrays (``moves.0.dwell_s``).
    ``VALUE`` is parsed as a TOML value (``1.5``, ``true``, ``[1, 2]``, ``"text"``);
    anything that does not parse is taken as a plain string.
    """
    if not dotted or any(part == "" for part in dotted.split(".")):
        raise InputError("--set", dotted, "KEY must be a dotted path such as simulation.step_s")
    try:
        value = tomllib.loads(f"v = {value_text}")["v"]
    except tomllib.TOMLDecodeError:
        value = value_text
    parts = dotted.split(".")
    node: Any = data
    for depth, part in enumerate(parts[:-1]):
        node = _child(node, part, ".".join(parts[: depth + 1]), create=True)
    last = parts[-1]
    if isinstance(node, list):
        index = _index(node, last, dotted)
        node[index] = value
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise InputError("--set", dotted, f"{'.'.join(parts[:-1])} is a value, not a table")


def _index(node: list, part: str, dotted: str) -> int:
    if not part.isdigit() or int(part) >= len(node):
        raise InputError("--set", dotted, f"index {part!r} is not in 0..{len(node) - 1}")
    return int(part)


def _child(node: Any, part: str, dotted: str, create: bool) -> Any:
    if isinstance(node, list):
        return node[_index(node, part, dotted)]
    if not isinstance(node, dict):
        raise InputError("--set", dotted, "cannot descend into a value")
    if part not in node:
        if not create:
            raise InputError("--set", dotted, "no such field")
        node[part] = {}
    return node[part]
