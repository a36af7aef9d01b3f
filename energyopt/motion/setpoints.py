"""Cyclic synchronous position (CSP): a stream of position setpoints, one per bus cycle, and the
drive's fine interpolation between them.

In CSP mode the command side (a PLC or robot controller running its own path planner) sends a joint
position every bus cycle; the drive interpolates between the setpoints at its controller cycle and
derives velocity and acceleration feed-forward from the interpolant. A drive can only interpolate
toward setpoints it has received, so it runs behind the stream:

- ``linear``: between the last two setpoints, position linear, velocity their difference over the
  bus cycle, no acceleration feed-forward; one bus cycle behind.
- ``cubic``: cubic Hermite between the last two setpoints with slopes from central differences
  (one-sided at the stream's ends), so position and velocity are continuous and the acceleration
  feed-forward is piecewise linear; the slope at a setpoint needs the next one, so two bus cycles
  behind.

Streams are CSV files (docs/study-format.md): a ``time_s`` column from 0 in steps of the bus cycle,
and one column per moving axis [rad, joint side].
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..model.schema import DECIMAL_NUMBER

INTERPOLATIONS = {"linear": 1, "cubic": 2}      # -> latency in bus cycles
#: the longest stream read [rows]
MAX_ROWS = 2_000_000


@dataclass(frozen=True, eq=False)
class Stream:
    """Setpoints ``values`` (rows = bus cycles, columns = ``axes``) [rad], the bus cycle [s] and the
    drive's fine interpolation."""

    axes: tuple[str, ...]
    values: np.ndarray
    bus_cycle_s: float
    interpolation: str = "cubic"
    origin: str = field(default="", compare=False)

    @property
    def latency_s(self) -> float:
        """How far the drive runs behind the stream [s]."""
        return INTERPOLATIONS[self.interpolation] * self.bus_cycle_s

    @property
    def duration(self) -> float:
        """From the first setpoint until the drive has reached the last one [s]."""
        return (len(self.values) - 1) * self.bus_cycle_s + self.latency_s

    def to_csv(self) -> str:
        """The stream in its file format (read_stream reads it back to the last bit)."""
        rows = ["time_s," + ",".join(self.axes)]
        rows += [f"{k * self.bus_cycle_s!r}," + ",".join(repr(float(v)) for v in values)
                 for k, values in enumerate(self.values)]
        return "\n".join(rows) + "\n"

    def final(self, column: int) -> float:
        """The stream's last setpoint of ``column`` [rad or m]."""
        return float(self.values[-1, column])

    def sample(self, column: int, t_rel: np.ndarray):
        """The drive's interpolated position, velocity and acceleration [rad, rad/s, rad/s^2] of one
        axis at times ``t_rel`` after the move's start (before it: the first setpoint, after the end:
        the last one, at rest)."""
        p = self.values[:, column]
        T = self.bus_cycle_s
        s = np.clip((np.asarray(t_rel, dtype=float) - self.latency_s) / T, 0.0, len(p) - 1)
        k = np.minimum(np.floor(s).astype(int), len(p) - 2) if len(p) > 1 else np.zeros(len(s), dtype=int)
        u = s - k
        if len(p) == 1:
            return np.full(len(s), p[0]), np.zeros(len(s)), np.zeros(len(s))
        p0, p1 = p[k], p[k + 1]
        if self.interpolation == "linear":
            pos = p0 + u * (p1 - p0)
            vel = (p1 - p0) / T
            acc = np.zeros_like(pos)
        else:
            slopes = np.empty_like(p)                       # dp/ds per bus cycle at each setpoint
            slopes[1:-1] = 0.5 * (p[2:] - p[:-2])
            slopes[0], slopes[-1] = p[1] - p[0], p[-1] - p[-2]
            m0, m1 = slopes[k], slopes[k + 1]
            u2, u3 = u * u, u * u * u
            pos = (2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * m1
            vel = ((6 * u2 - 6 * u) * p0 + (3 * u2 - 4 * u + 1) * m0 + (-6 * u2 + 6 * u) * p1 + (3 * u2 - 2 * u) * m1) / T
            acc = ((12 * u - 6) * p0 + (6 * u - 4) * m0 + (-12 * u + 6) * p1 + (6 * u - 2) * m1) / (T * T)
        after = np.asarray(t_rel, dtype=float) >= self.duration - 1e-12      # the drive holds the last setpoint
        vel = np.where(after, 0.0, vel)
        acc = np.where(after, 0.0, acc)
        return pos, vel, acc


def read_stream(path: Path, field: str, origin: str, axis_names: list[str], bus_cycle_s: float,
                interpolation: str, limits: dict[str, tuple[float, float, float]]) -> Stream:
    """Read and check a setpoint CSV; ``limits``: per axis (lower, upper [rad], velocity [rad/s]).

    Errors name the study field and the file, row and column."""
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = []
            for row in csv.reader(fh):          # counted while read: a file over the limit is never held whole
                if len(rows) > MAX_ROWS:
                    raise InputError(origin, field, f"{path} has more than {MAX_ROWS} rows; allowed: at most "
                                     f"{MAX_ROWS}")
                rows.append(row)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(origin, field, f"{path} cannot be read as CSV ({type(exc).__name__})") from None
    rows = [r for r in rows if any(c.strip() for c in r)]
    if len(rows) < 3:
        raise InputError(origin, field, f"{path}: allowed: a header and at least two setpoint rows")
    header = [c.strip() for c in rows[0]]
    if header[0] != "time_s":
        raise InputError(origin, field, f"{path}: the first column is {header[0]!r}; allowed: time_s")
    axes = header[1:]
    for name in axes:
        if name not in axis_names:
            raise InputError(origin, field, f"{path}: column {name!r} is not an axis; axes are: {', '.join(axis_names)}")
    if not axes or len(set(axes)) != len(axes):
        raise InputError(origin, field, f"{path}: allowed: one column per moving axis, each once")
    data = np.empty((len(rows) - 1, len(header)))
    for r, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise InputError(origin, field, f"{path} row {r}: {len(row)} values; allowed: {len(header)}")
        for c, text in enumerate(row):
            value = float(text) if DECIMAL_NUMBER.fullmatch(text.strip()) else math.nan
            if not math.isfinite(value):
                raise InputError(origin, field, f"{path} row {r}, column {header[c]}: {text[:40]!r}; allowed: a "
                                 "finite decimal number")
            data[r - 2, c] = value
    times = data[:, 0]
    expected = np.arange(len(times)) * bus_cycle_s
    if np.max(np.abs(times - expected)) > 1e-9 + 1e-9 * bus_cycle_s * len(times):
        bad = int(np.argmax(np.abs(times - expected)))
        raise InputError(origin, field, f"{path} row {bad + 2}: time_s is {times[bad]:g} s; allowed: 0, then steps of "
                         f"the bus cycle ({bus_cycle_s:g} s), one row per bus cycle")
    values = data[:, 1:]
    for c, name in enumerate(axes):
        lower, upper, velocity = limits[name]
        column = values[:, c]
        outside = np.nonzero((column < lower) | (column > upper))[0]
        if outside.size:
            raise InputError(origin, field, f"{path} row {outside[0] + 2}, column {name}: {column[outside[0]]:g} rad; "
                             f"allowed: within the joint limits [{lower:g}, {upper:g}] rad")
        speed = np.abs(np.diff(column)) / bus_cycle_s
        if speed.size and np.max(speed) > velocity * (1 + 1e-9):
            row = int(np.argmax(speed))
            raise InputError(origin, field, f"{path} rows {row + 2}-{row + 3}, column {name}: the setpoints move at "
                             f"{speed[row]:.4g} rad/s; allowed: at most the axis' velocity limit {velocity:.4g} rad/s")
    return Stream(tuple(axes), values, bus_cycle_s, interpolation, origin)
