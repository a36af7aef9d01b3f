"""A machine's log for identification: the online replay format (docs/online.md) or another logger's columns
mapped onto it (``--columns MAP.toml``), read and checked before anything is fitted.

Needed per row: ``time_s`` and, per axis, ``<axis>.position_rad`` and ``<axis>.current_a``; per DC link
``<link>.voltage_v`` and ``<link>.supply_current_a`` where the log has them. The velocity is derived from the
positions (signals.py); the log's own ``<axis>.velocity_rad_s`` is used only where the column map names it
(a drive's reported velocity is often noisy, and a noisy velocity biases the friction).
A column map names, per field, the logger's column and the factor to SI units::

    [columns]
    time_s = { column = "t_ms", scale = 0.001 }
    "A2.position_rad" = { column = "pos_deg_2", scale = 0.017453292519943295 }

Every failure is an InputError naming the file, the row and the column.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..model.schema import Table, read_toml

AXIS_FIELDS = ("position_rad", "current_a")
#: read where the log has it; used only where the column map names it
VELOCITY_FIELD = "velocity_rad_s"
LINK_FIELDS = ("voltage_v", "supply_current_a")
#: the fewest rows a log must have to identify anything
MIN_ROWS = 100
MAX_ROWS = 10_000_000


@dataclass(frozen=True)
class Log:
    """One recorded run: times (T,) [s]; per axis in the study's order position, velocity, current (T, n)
    [rad, rad/s, A rms]; per link voltage and supply current (T, B) [V, A], NaN where the log has none;
    ``velocity_source``: "log" where the column map names the velocity (the fit uses it), else "positions"
    (the velocity column, NaN where the log has none, is only passed on)."""

    path: Path
    time_s: np.ndarray
    position_rad: np.ndarray
    velocity_rad_s: np.ndarray
    current_a: np.ndarray
    voltage_v: np.ndarray
    supply_current_a: np.ndarray
    velocity_source: str = "positions"
    #: which part of the file this is ("" the whole; guard.py holds the last rows of a fitted log out)
    part: str = ""

    @property
    def name(self) -> str:
        """The log's name in the results: its file, and its part where it is one."""
        return f"{self.path} [{self.part}]" if self.part else str(self.path)

    def rows(self, start: int, stop: int, part: str) -> "Log":
        """Rows ``start`` to ``stop`` of this log, named ``part``."""
        cut = slice(start, stop)
        return replace(self, time_s=self.time_s[cut], position_rad=self.position_rad[cut],
                       velocity_rad_s=self.velocity_rad_s[cut], current_a=self.current_a[cut],
                       voltage_v=self.voltage_v[cut], supply_current_a=self.supply_current_a[cut], part=part)

    @property
    def step_s(self) -> float:
        """The log's row interval [s] (the median of its time steps)."""
        return float(np.median(np.diff(self.time_s)))


@dataclass(frozen=True)
class ColumnMap:
    """Field -> (the logger's column, factor to SI units)."""

    path: Path | None
    fields: dict[str, tuple[str, float]]

    def names(self, field: str) -> bool:
        """Whether the map names ``field`` (rather than leaving it to the replay format's name)."""
        return field in self.fields

    def column(self, field: str) -> tuple[str, float]:
        """The log's column and unit factor of an energyopt field (the field itself, factor 1, when not mapped)."""
        return self.fields.get(field, (field, 1.0))


def read_column_map(path: str | Path | None) -> ColumnMap:
    """Another logger's column names and units (``--columns MAP.toml``, docs/identify.md); none: the replay format."""
    if path is None:
        return ColumnMap(None, {})
    path = Path(path)
    if not path.is_file():
        raise InputError("columns", str(path), "no such file; allowed: a TOML column map (docs/identify.md)")
    top = Table(read_toml(path), path)
    table = top.table("columns")
    fields = {}
    for name in table.keys():
        entry = table.table(name)
        fields[name] = (entry.string("column"), entry.number("scale", 1.0, gt=-1e9, lt=1e9))
        if fields[name][1] == 0.0:
            raise entry.error("scale", "is 0; allowed: a non-zero factor to SI units")
        entry.finish()
    table.finish()
    top.finish()
    return ColumnMap(path, fields)


def _columns(path: Path) -> dict[str, list]:
    """The file's columns as lists (online.replay.read_columns: the replay files' reader); InputError when it is
    neither CSV nor Parquet, or empty."""
    from ..online.replay import UnreadableTable, read_columns
    if not path.is_file():
        raise InputError("logs", str(path), "no such file; allowed: a CSV or Parquet log (the online replay format)")
    try:
        columns = read_columns(path)
    except UnreadableTable as exc:
        raise InputError(str(path), "", f"not a readable log ({exc}); allowed: CSV or Parquet") from None
    if not columns:
        raise InputError(str(path), "", "is empty; allowed: a header row and one row per sample")
    return columns


def _number(value, path: Path, row: int, column: str) -> float:
    try:
        x = float(value) if value not in ("", None) else math.nan
    except (TypeError, ValueError):
        raise InputError(str(path), f"row {row}: {column}", f"is {str(value)[:40]!r}; allowed: a number") from None
    return x


def read_log(path: str | Path, study, columns: ColumnMap | None = None, *, need_links: bool = False) -> Log:
    """The log at ``path`` for ``study``'s axes and links (module docstring); ``need_links``: the links'
    voltage and supply current are required (the DC-side losses are to be identified)."""
    path, columns = Path(path), columns or ColumnMap(None, {})
    data = _columns(path)
    where = f" (mapped by {columns.path})" if columns.path else ""

    def series(field: str, required: bool) -> np.ndarray:
        """The field's column in SI units; NaN throughout where the log has none and it is not required."""
        name, scale = columns.column(field)
        if name not in data:
            if required and field.endswith(LINK_FIELDS):
                raise InputError(str(path), name, f"missing{where}; {{{{what=losses}}}} needs per link "
                                 f"{', '.join(LINK_FIELDS)} (docs/identify.md)")
            if required:
                raise InputError(str(path), name, f"missing{where}; a log for identification has time_s and per axis "
                                 f"{', '.join(AXIS_FIELDS)} (and {VELOCITY_FIELD} for every axis where the column "
                                 "map names one) (docs/identify.md)")
            return np.full(len(next(iter(data.values()))), math.nan)
        values = data[name]
        if not MIN_ROWS <= len(values) <= MAX_ROWS:
            raise InputError(str(path), "rows", f"has {len(values)} rows; allowed: {MIN_ROWS} to {MAX_ROWS} (too short "
                             "to identify anything)" if len(values) < MIN_ROWS else f"has {len(values)} rows; allowed: "
                             f"at most {MAX_ROWS}")
        x = np.array([_number(v, path, k + 2, name) for k, v in enumerate(values)], dtype=float) * scale
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size and required:
            raise InputError(str(path), f"row {bad[0] + 2}: {name}", "is not a finite number; allowed: a measured "
                             "value in every row (cut the log around the gap)")
        return x

    t = series("time_s", True)
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        raise InputError(str(path), f"row {k + 3}: {columns.column('time_s')[0]}", f"is {t[k + 1]:.9g} s, not after the "
                         f"row above ({t[k]:.9g} s); allowed: strictly increasing times (one file per run)")
    axis = {f: np.column_stack([series(f"{a}.{f}", True) for a in study.axis_names]) for f in AXIS_FIELDS}
    from_log = any(columns.names(f"{a}.{VELOCITY_FIELD}") for a in study.axis_names)
    velocity = np.column_stack([series(f"{a}.{VELOCITY_FIELD}", from_log) for a in study.axis_names])
    link = {f: np.column_stack([series(f"{b.name}.{f}", need_links) for b in study.buses]) for f in LINK_FIELDS}
    return Log(path, t, axis["position_rad"], velocity, axis["current_a"], link["voltage_v"],
               link["supply_current_a"], "log" if from_log else "positions")
