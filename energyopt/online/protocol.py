"""The wire protocol of the online twin (docs/online.md): the command frame a machine sends each bus cycle
and the result frame the twin sends back.

Frame (one UDP datagram per bus cycle, little-endian): header ``<4sIdHHI`` (magic b"EOF1", sequence number,
controller time [s], number of axes, flags, reserved; 24 bytes), per axis ``<BB6x7d`` (command mode: 0 hold,
1 positioning, 2 cyclic synchronous position; start toggle; target or setpoint [rad], max velocity [rad/s], max
acceleration [rad/s^2], max jerk [rad/s^3], measured position [rad], measured velocity [rad/s], measured
torque-producing current [A rms]; 64 bytes), per DC link ``<2d`` (measured voltage [V], measured supply current [A];
16 bytes). A value the machine does not have is NaN."""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

MAGIC = b"EOF1"
HEADER = struct.Struct("<4sIdHHI")
AXIS = struct.Struct("<BB6x7d")
BUS = struct.Struct("<2d")
#: the per-axis block as a numpy record (decode reads all axes at once)
AXIS_DTYPE = np.dtype([("mode", "u1"), ("toggle", "u1"), ("pad", "V6"), ("values", "<f8", (7,))])
HOLD, POSITIONING, CSP = 0, 1, 2
BAD_KINDS = ("magic", "length", "axis_count", "not_finite", "duplicate", "out_of_order", "gap", "missing",
             "implausible", "resync")
#: sequence numbers are uint32 and wrap around
SEQUENCE_MODULUS = 2 ** 32
#: the result frame (publish): header, per axis, then the frame counts (docs/online.md)
RESULT_MAGIC = b"EOR1"
RESULT_HEADER = struct.Struct("<4sIdHH")
RESULT_AXIS = struct.Struct("<7dB7x")
RESULT_COUNTS = struct.Struct("<11I")


@dataclass
class Frame:
    """One decoded command frame (arrays per axis and per DC link, SI units, NaN where not measured)."""

    sequence: int
    time_s: float
    mode: np.ndarray            # (n,) command mode
    toggle: np.ndarray
    command: np.ndarray         # (n, 4): target/setpoint, v, a, j
    measured: np.ndarray        # (n, 3): position, velocity, current
    bus: np.ndarray             # (nb, 2): voltage, supply current


class FrameError(Exception):
    """A datagram that is not a usable frame: its kind (BAD_KINDS) and, where its header could be read, its
    sequence number."""

    def __init__(self, kind: str, sequence: int | None = None):
        super().__init__(kind)
        self.kind, self.sequence = kind, sequence


def frame_size(n_axes: int, n_buses: int) -> int:
    """The bytes of one command frame for ``n_axes`` axes and ``n_buses`` DC links (docs/online.md)."""
    return HEADER.size + n_axes * AXIS.size + n_buses * BUS.size


def encode(frame: Frame) -> bytes:
    """A frame as the wire's bytes (docs/online.md: header, one block per axis, one per link)."""
    parts = [HEADER.pack(MAGIC, frame.sequence, frame.time_s, len(frame.mode), 0, 0)]
    for k in range(len(frame.mode)):
        parts.append(AXIS.pack(int(frame.mode[k]), int(frame.toggle[k]), *frame.command[k], *frame.measured[k]))
    parts += [BUS.pack(*row) for row in frame.bus]
    return b"".join(parts)


def decode(data: bytes, n_axes: int, n_buses: int) -> Frame:
    """The frame in ``data``; FrameError(kind) for a frame that cannot be used."""
    if len(data) < HEADER.size:
        raise FrameError("length")
    magic, seq, t, count, _, _ = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise FrameError("magic")
    if count != n_axes:
        raise FrameError("axis_count")
    if len(data) != frame_size(n_axes, n_buses):
        raise FrameError("length")
    axes = np.frombuffer(data, AXIS_DTYPE, n_axes, HEADER.size)
    bus = np.frombuffer(data, "<f8", 2 * n_buses, HEADER.size + n_axes * AXIS.size).reshape(n_buses, 2)
    mode = axes["mode"].astype(int)
    values = axes["values"]
    # (checked in plain Python: for a handful of axes, numpy's reductions cost more than the loop)
    if not math.isfinite(t):
        raise FrameError("not_finite", seq)
    for m, row in zip(mode.tolist(), values.tolist()):
        if m > CSP or (m == CSP and not math.isfinite(row[0])) or (m == POSITIONING and not (
                all(math.isfinite(v) for v in row[:4]) and min(row[1:4]) > 0)):
            raise FrameError("not_finite", seq)
    return Frame(seq, t, mode, axes["toggle"].astype(int), values[:, :4].copy(), values[:, 4:7].copy(), bus.copy())
