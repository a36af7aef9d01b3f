"""Files of the online twin: replay files (a machine's frames as rows, Parquet or CSV, docs/online.md), read
and written here only (energyopt identify reads its logs through :func:`read_rows`), and the twin's own log of
rows (:class:`ParquetLog`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from .protocol import CSP, HOLD, Frame, decode, encode

#: a replay file's command columns per axis: the frame's setpoint or target and the positioning limits
COMMAND_COLUMNS = ("setpoint_rad", "max_velocity_rad_s", "max_acceleration_rad_s2", "max_jerk_rad_s3")


class ParquetLog:
    """The twin's rows written as they come, one Parquet file per ``rows_per_file`` rows (log-00000.parquet,
    ...), each written whole under a temporary name. The rows wait in one preallocated array per column (8 bytes
    a value, not a dict per row), so memory stays flat however long the twin runs."""

    def __init__(self, folder, rows_per_file: int = 20_000):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.rows_per_file, self.files = rows_per_file, []
        self.columns: dict[str, np.ndarray] | None = None
        self.count = 0

    def add(self, row: dict) -> None:
        """Add one row of the twin's results (written to a part file when the buffer is full)."""
        if self.columns is None:
            self.columns = {key: np.empty(self.rows_per_file, dtype=bool if isinstance(value, (bool, np.bool_))
                                          else np.int64 if isinstance(value, int) else np.float64)
                            for key, value in row.items()}
        for key, column in self.columns.items():
            column[self.count] = row[key]
        self.count += 1
        if self.count == self.rows_per_file:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows as a whole part file (written aside, then renamed)."""
        import os

        import pyarrow as pa
        import pyarrow.parquet as pq
        if not self.count:
            return
        path = self.folder / f"log-{len(self.files):05d}.parquet"
        tmp = path.with_suffix(".tmp")
        pq.write_table(pa.table({key: column[:self.count] for key, column in self.columns.items()}), tmp)
        os.replace(tmp, path)
        self.files.append(path)
        self.count = 0


def _first_line(exc: Exception) -> str:
    text = str(exc).strip()
    return text.splitlines()[0][:200] if text else type(exc).__name__


class UnreadableTable(Exception):
    """A file that is neither a readable Parquet table nor a CSV one (its reason, one line)."""


def read_columns(path: Path) -> dict[str, list]:
    """The columns of a replay file or a log: Parquet values, or CSV text cells ('' where a row is short); empty
    for an empty CSV file; UnreadableTable when it is neither. The one reader of both (``energyopt online
    --replay``, ``energyopt identify --log``)."""
    import csv
    try:
        if path.suffix.lower() in (".parquet", ".pq"):
            import pyarrow as pa
            import pyarrow.parquet as pq
            try:
                return pq.read_table(path).to_pydict()
            except (pa.ArrowException, OSError) as exc:       # empty, truncated or not Parquet at all
                raise UnreadableTable(_first_line(exc)) from None
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, ValueError, UnicodeDecodeError, csv.Error) as exc:
        raise UnreadableTable(_first_line(exc)) from None
    if not rows:
        return {}
    head, body = rows[0], rows[1:]
    return {name: [r[k] if k < len(r) else "" for r in body] for k, name in enumerate(head)}


def _replay_rows(path: Path) -> list[dict]:
    """A replay file's rows, each cell a number (NaN where empty)."""
    parquet = path.suffix.lower() in (".parquet", ".pq")
    try:
        columns = read_columns(path)
    except UnreadableTable as exc:
        raise InputError(str(path), "", f"not a readable {'Parquet replay file' if parquet else 'replay file'} ({exc}); "
                         "allowed: a Parquet or CSV replay file (docs/online.md)") from None
    count = max((len(v) for v in columns.values()), default=0)
    if parquet:
        return [{k: v[r] for k, v in columns.items()} for r in range(count)]
    try:
        return [{k: float(v[r]) if v[r] not in ("", None) else math.nan for k, v in columns.items()}
                for r in range(count)]
    except (ValueError, TypeError) as exc:
        raise InputError(str(path), "", f"not a readable replay file ({_first_line(exc)}); allowed: a Parquet or CSV "
                         "file of numbers with the columns of docs/online.md") from None


def read_replay(path, study) -> list[bytes]:
    """A replay file (Parquet or CSV with the frame's fields as columns: time_s, sequence, <axis>.mode,
    <axis>.toggle, <axis>.setpoint_rad, <axis>.max_velocity_rad_s, <axis>.max_acceleration_rad_s2,
    <axis>.max_jerk_rad_s3, <axis>.position_rad, <axis>.velocity_rad_s, <axis>.current_a, <bus>.voltage_v,
    <bus>.supply_current_a) as the datagrams it stands for."""
    path = Path(path)
    if not path.is_file():
        raise InputError("replay", str(path), "no such file; allowed: a Parquet or CSV replay file (docs/online.md)")
    rows = _replay_rows(path)
    names, buses = study.axis_names, [b.name for b in study.buses]
    needed = ["time_s"] + [f"{a}.setpoint_rad" for a in names]
    missing = [c for c in needed if rows and c not in rows[0]]
    if not rows or missing:
        raise InputError(str(path), missing[0] if missing else "rows", "missing; a replay file has the columns of "
                         "docs/online.md, one row per frame")
    _check_replay_times(path, rows)
    frames = []
    for k, r in enumerate(rows):
        def get(key):
            value = r.get(key, math.nan)
            return math.nan if value is None else float(value)

        def code(key, default, allowed):
            """An integer field of the frame: a missing or NaN cell is ``default``, else one of ``allowed``."""
            value = get(key)
            if not math.isfinite(value):
                return default
            if value != int(value) or not allowed[0] <= value <= allowed[1]:
                raise InputError(str(path), f"row {k + 1}: {key}", f"is {value:g}; allowed: an integer from "
                                 f"{allowed[0]} to {allowed[1]} (docs/online.md)")
            return int(value)
        frames.append(encode(Frame(code("sequence", k % 2 ** 32, (0, 2 ** 32 - 1)), get("time_s"),
                                   np.array([code(f"{a}.mode", CSP, (HOLD, CSP)) for a in names]),
                                   np.array([code(f"{a}.toggle", 0, (0, 255)) for a in names]),
                                   np.array([[get(f"{a}.{key}") for key in COMMAND_COLUMNS] for a in names]),
                                   np.array([[get(f"{a}.position_rad"), get(f"{a}.velocity_rad_s"), get(f"{a}.current_a")]
                                             for a in names]),
                                   np.array([[get(f"{b}.voltage_v"), get(f"{b}.supply_current_a")] for b in buses])
                                   .reshape(len(buses), 2))))
    return frames


def _check_replay_times(path, rows: list[dict]) -> None:
    """A replay file's time_s: finite in every row and never going back (equal times are duplicates, which the
    twin counts; a log across a restart of the machine is two files)."""
    previous = -math.inf
    for k, r in enumerate(rows):
        value = r.get("time_s")
        value = math.nan if value is None else float(value)
        if not math.isfinite(value):
            raise InputError(str(path), f"row {k + 1}: time_s", f"is {value}; allowed: a finite controller time [s]")
        if value < previous:
            raise InputError(str(path), f"row {k + 1}: time_s", f"is {value:.9g} s, before the row above it "
                             f"({previous:.9g} s); allowed: a time that never goes back (a log across a restart of the "
                             "machine: one file per run)")
        previous = value


def write_replay(path, rows: list[dict]) -> None:
    """A replay file of ``rows`` (replay_rows): Parquet for a ``.parquet`` name, else CSV, written whole or not
    at all."""
    import os
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    if path.suffix.lower() == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq
        pq.write_table(pa.Table.from_pylist(rows), tmp)
    else:
        import csv
        with tmp.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    os.replace(tmp, path)


def replay_rows(frames: list[bytes], study) -> list[dict]:
    """The replay-file rows of datagrams (their frame fields as columns; for writing a replay file)."""
    rows = []
    for data in frames:
        f = decode(data, len(study.axes), len(study.buses))
        row = {"time_s": f.time_s, "sequence": f.sequence}
        for k, a in enumerate(study.axis_names):
            row.update({f"{a}.mode": int(f.mode[k]), f"{a}.toggle": int(f.toggle[k])})
            row.update({f"{a}.{key}": f.command[k, c] for c, key in enumerate(COMMAND_COLUMNS)})
            row.update({f"{a}.position_rad": f.measured[k, 0], f"{a}.velocity_rad_s": f.measured[k, 1],
                        f"{a}.current_a": f.measured[k, 2]})
        for b, bus in enumerate(study.buses):
            row.update({f"{bus.name}.voltage_v": f.bus[b, 0], f"{bus.name}.supply_current_a": f.bus[b, 1]})
        rows.append(row)
    return rows
