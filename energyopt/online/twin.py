"""The online twin: the same compiled closed-loop step, advanced frame by frame with a machine's commands
(docs/online.md), beside the machine; and an emulator that plays the machine for tests and commissioning.

Frame (one UDP datagram per bus cycle, little-endian): header ``<4sIdHHI`` (magic b"EOF1", sequence number,
controller time [s], number of axes, flags, reserved; 24 bytes), per axis ``<BB6x7d`` (command mode: 0 hold,
2 cyclic synchronous position; start toggle; target or setpoint [rad], max velocity [rad/s], max acceleration
[rad/s^2], max jerk [rad/s^3], measured position [rad], measured velocity [rad/s], measured torque-producing
current [A rms]; 64 bytes), per DC link ``<2d`` (measured voltage [V], measured supply current [A]; 16 bytes).
A value the machine does not have is NaN.

The twin (:class:`Twin`) advances by each frame's time in whole simulation steps, the frame's setpoints
interpolated linearly over it (position, and the velocity feed-forward as the setpoint's rate), with the study's
own parameters; ``tracking`` also leads the twin's reference onto the machine's measured path through a slow
outer loop (TRACKING_GAIN), encoder offsets estimated at standstill, so the energy books stay the model's
(docs/model.md). Per frame it gives the predicted current, torque and DC power per axis, the residual against the
measured current and an anomaly score against the residual's normal baseline for the motion
(:class:`ResidualBaseline`); an axis is flagged above ``threshold``. Frames are ordered by sequence number; a frame
off the line is held and judged by the next (out of order, or a resynchronisation after a restart); frames that
cannot be used are counted once by kind and never stop the twin (docs/online.md).
"""

from __future__ import annotations

import math
import socket
import struct
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..model.bus import BS, BUS_STATE
from ..sim.closed_loop import REF_CHANNELS, BufferedCall, S
from ..caches import remember
from ..errors import ArgumentError, InputError
from ..motion.interpolator import ruckig_trajectory

MAGIC = b"EOF1"
HEADER = struct.Struct("<4sIdHHI")
AXIS = struct.Struct("<BB6x7d")
BUS = struct.Struct("<2d")
#: the per-axis block as a numpy record (decode reads all axes at once)
AXIS_DTYPE = np.dtype([("mode", "u1"), ("toggle", "u1"), ("pad", "V6"), ("values", "<f8", (7,))])
HOLD, POSITIONING, CSP = 0, 1, 2
#: tracking mode: the share of the gap between the encoder's offset estimate and (measured - command) taken per
#: frame while the command stands still (a time constant of 50 frames: 0.1 s at 2 ms), and what standing still is
OFFSET_SMOOTHING = 0.02
#: tracking mode: the share of the gap between the machine's measured position and the twin's added to the twin's
#: reference per frame (an integrating outer loop of 25 1/s at 2 ms, below the position loops it acts through)
TRACKING_GAIN = 0.05
STILL_RAD = 1e-9
STILL_RAD_S = 1e-3
#: EWMA factors of the residual per frame: a slow one (time constant 50 frames, 0.1 s at 2 ms) for small steady
#: changes, a fast one (4 frames) for large sudden ones; the score is the larger of the two in units of its spread
SMOOTHINGS = np.array([0.02, 0.25])
#: frame lengths (in steps) whose reference ramps a twin keeps: jittery frame times must not grow it
RUNNER_LIMIT = 16
#: the residual baseline learns on this many of the study's cycles by default, on at least MIN_LEARN_FRAMES frames
LEARN_CYCLES = 2
MIN_LEARN_FRAMES = 500
#: the normal residual's features (ResidualBaseline), the velocity scale of its friction term [rad/s] and the
#: least spread of the residual, as a share of the axis' rms current on the learning frames
BASELINE_FEATURES = ("constant", "current", "current_rate", "velocity", "friction_sign", "acceleration")
V_FRICTION = 0.01
SPREAD_FLOOR_SHARE = 0.01
#: a gap in controller time beyond which the twin resynchronises instead of running through it [s]
MAX_GAP_S = 1.0
BAD_KINDS = ("magic", "length", "axis_count", "not_finite", "duplicate", "out_of_order", "gap", "missing",
             "implausible", "resync")
#: a replay file's command columns per axis: the frame's setpoint or target and the positioning limits
COMMAND_COLUMNS = ("setpoint_rad", "max_velocity_rad_s", "max_acceleration_rad_s2", "max_jerk_rad_s3")
#: sequence numbers are uint32 and wrap around
SEQUENCE_MODULUS = 2 ** 32
#: a measured value beyond this factor of the study's limits (speed: the overspeed limit, current: the overcurrent
#: limit, DC-link voltage: the supply's nominal voltage; positions: the joint range widened by this factor of
#: itself) is not a measurement: the frame is "implausible"
IMPLAUSIBLE_FACTOR = 4.0
#: the most events (bad frames, with the controller time of the last good frame) kept for online.json
MAX_EVENTS = 10_000
#: the winding-temperature virtual sensor: ambient [degC] and the winding's rise at continuous current [K]
#: (assumptions: a 40 degC cabinet, a motor designed for 100 K rise, thermal class F), on the drive's own I2t
#: model (first order with the motor's thermal time constant; load 1 = continuous current)
AMBIENT_C = 40.0
RATED_RISE_K = 100.0
#: the result frame (publish): header, per axis, then the frame counts (docs/online.md)
RESULT_MAGIC = b"EOR1"
RESULT_HEADER = struct.Struct("<4sIdHH")
RESULT_AXIS = struct.Struct("<7dB7x")
RESULT_COUNTS = struct.Struct("<11I")
LOSSES = ("copper", "iron", "friction", "gear", "inverter")
#: a row's numbers per axis, in the order the twin fills them (the anomaly flag follows, as a boolean)
_VALUE_KEYS = ("current_a", "torque_nm", "dc_power_w", "energy_j", "residual_a", "score", "winding_temperature_c") \
    + tuple(f"{loss}_loss_j" for loss in LOSSES)


@dataclass
class Frame:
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


def default_learn_frames(study) -> int:
    """LEARN_CYCLES of the study's cycle (a cell's cycle time, else its planned run) in frames, at least
    MIN_LEARN_FRAMES: the baseline sees the whole motion it will judge."""
    sim = study.simulation
    if sim.cycle_time_s is not None:
        cycle = sim.cycle_time_s
    else:
        from ..sim.simulate import reference_for
        cycle = reference_for(study).duration_s
    return max(MIN_LEARN_FRAMES, int(math.ceil(LEARN_CYCLES * cycle / sim.bus_cycle_s)))


_KEEP, _TAKE = (1 - SMOOTHINGS)[:, None], SMOOTHINGS[:, None]


def smoothed(ewma: np.ndarray, value: np.ndarray) -> np.ndarray:
    """The residual's EWMAs (one row per factor of SMOOTHINGS) after one more frame's ``value``."""
    return _KEEP * ewma + _TAKE * value


def baseline_features(i, v, i0, v0, rate):
    """The residual baseline's features (BASELINE_FEATURES) of each axis, as casadi expressions of its current
    ``i`` and velocity ``v``, those at the frame before ``i0``, ``v0``, and ``rate`` (1 / the frame's length; 0
    at the first frame, whose rates are zero)."""
    return ca.horzcat(ca.DM.ones(i.shape[0]), i, (i - i0) * rate, v, ca.tanh(v / V_FRICTION), (v - v0) * rate)


def _finite_or_zero(e):
    return ca.if_else(ca.fabs(e) < ca.inf, e, 0.0)     # NaN and inf compare false


def frame_function(n: int, nx: int, ny: int, membership: np.ndarray, standby: np.ndarray) -> ca.Function:
    """A frame's arithmetic after its steps, as one casadi SX function, which casadi's virtual machine runs
    through its buffers in about a microsecond, where the same few dozen numpy operations on a handful of axes
    cost that each (benchmarks/online.py). Inputs: the state before and after the steps (n, nx), the step's
    outputs (ny), the frame's measured (n, 3), the baseline's coefficients (n, m), the residual's EWMAs and their
    spread (len(SMOOTHINGS), n), tracking's encoder offsets and correction (n), the frame's length [s] and the
    features' rate factor (see baseline_features). Outputs: the row's values per axis (_VALUE_KEYS), the
    features, the residual and its deviation from the baseline, the EWMAs after this frame, the score, the
    correction after this frame (tracking: TRACKING_GAIN of the gap between the measured position, less its
    offset, and the twin's, where measured) and each link's DC power (its drives' plus its standby)."""
    m, k = len(BASELINE_FEATURES), len(SMOOTHINGS)
    x0, x1, y = ca.SX.sym("x0", n, nx), ca.SX.sym("x1", n, nx), ca.SX.sym("y", ny)
    measured, coefficients = ca.SX.sym("measured", n, 3), ca.SX.sym("coefficients", n, m)
    ewma, spread = ca.SX.sym("ewma", k, n), ca.SX.sym("spread", k, n)
    offset, correction = ca.SX.sym("offset", n), ca.SX.sym("correction", n)
    dt, rate = ca.SX.sym("dt"), ca.SX.sym("rate")
    i, v = x1[:, S["i"]], x1[:, S["v"]]
    energy0 = x0[:, S["e_consumed"]] - x0[:, S["e_recovered"]]
    energy1 = x1[:, S["e_consumed"]] - x1[:, S["e_recovered"]]
    features = baseline_features(i, v, x0[:, S["i"]], x0[:, S["v"]], rate)
    residual = measured[:, 2] - i
    deviation = residual - ca.sum2(coefficients * features)
    after = ca.repmat(ca.DM(_KEEP), 1, n) * ewma + ca.DM(_TAKE) @ _finite_or_zero(deviation).T
    ratio = ca.fabs(after) / spread
    score = ratio[0, :]
    for row in range(1, k):
        score = ca.fmax(score, ratio[row, :])
    drive_power = (energy1 - energy0) / dt
    values = ca.horzcat(i, y[:n], drive_power, energy1, residual, score.T,
                        AMBIENT_C + RATED_RISE_K * x1[:, S["motor_load"]],
                        *[x1[:, S[f"e_{loss}"]] for loss in LOSSES])
    gap = measured[:, 0] - offset - x1[:, S["q"]]
    return ca.Function("energyopt_frame", [x0, x1, y, measured, coefficients, ewma, spread, offset, correction,
                                           dt, rate],
                       [values, features, residual, deviation, after, score.T,
                        correction + TRACKING_GAIN * _finite_or_zero(gap),
                        ca.DM(membership) @ drive_power + ca.DM(standby)])


def tracking_function(n: int) -> ca.Function:
    """Tracking mode's reference after the first frame (Twin._tracked_reference), a casadi SX function: inputs
    the frame's command (n), measured (n, 3), the encoder offsets, the command of the frame before and the
    correction (n); outputs the offsets after this frame and the reference. An axis' offset follows the gap
    between its measured position and the command (an EWMA, OFFSET_SMOOTHING) while the command stands still
    and the axis is not seen moving (a velocity not measured, NaN, does not count as moving)."""
    command, measured = ca.SX.sym("command", n), ca.SX.sym("measured", n, 3)
    offset, previous, correction = ca.SX.sym("offset", n), ca.SX.sym("previous", n), ca.SX.sym("correction", n)
    gap = measured[:, 0] - command
    still = ca.logic_and(ca.logic_and(ca.fabs(gap) < ca.inf, ca.fabs(command - previous) <= STILL_RAD),
                         ca.logic_not(ca.fabs(measured[:, 1]) > STILL_RAD_S))
    return ca.Function("energyopt_tracking", [command, measured, offset, previous, correction],
                       [ca.if_else(still, offset + OFFSET_SMOOTHING * (gap - offset), offset), command + correction])


def plausibility_function(lower: np.ndarray, upper: np.ndarray, setpoint: np.ndarray, bus: np.ndarray) -> ca.Function:
    """How many of a frame's values are implausible (Twin._plausible), a casadi SX function of its measured
    (n, 3), command (n, 4) and bus (nb, 2): measured below ``lower`` or above ``upper`` (n, 3), a setpoint beyond
    +-``setpoint`` (n), a link's voltage beyond +-``bus`` (nb). NaN (not measured) compares false: it passes."""
    measured = ca.SX.sym("measured", *lower.shape)
    command, link = ca.SX.sym("command", len(setpoint), 4), ca.SX.sym("bus", len(bus), 2)
    count = ca.sum1(ca.sum2((measured < ca.DM(lower)) + (measured > ca.DM(upper))))
    count += ca.sum1(ca.fabs(command[:, 0]) > ca.DM(setpoint)) + ca.sum1(ca.fabs(link[:, 0]) > ca.DM(bus))
    return ca.Function("energyopt_plausibility", [measured, command, link], [count])


class ResidualBaseline:
    """The normal residual (measured - predicted current) of each axis as a function of the motion, learnt on
    the first ``frames`` frames in two halves. The first half fits it by least squares on the twin's own current
    i, its rate di/dt, velocity v, tanh(v / V_FRICTION) and acceleration dv/dt and a constant (baseline_features),
    which takes up a steady model mismatch (a gain, a time shift, friction, inertia), so that only a change of it
    is an anomaly;
    the fit is accumulated as sums (memory does not grow with ``frames``). The second half measures the score's
    own statistics, the EWMAs (SMOOTHINGS) of the residual less the fit: ``spread`` (one row per EWMA) is their
    rms there (the structure the fit leaves is not white noise, so the white-noise rule sigma sqrt(a / (2 - a))
    would underrate it), at least SPREAD_FLOOR_SHARE of the axis' rms current times that rule."""

    def __init__(self, n: int, frames: int):
        self.n, self.frames, self.seen = n, max(int(frames), 2), 0
        m = len(BASELINE_FEATURES)
        self.xtx, self.xty = np.zeros((n, m, m)), np.zeros((n, m))
        self.current2 = np.zeros(n)
        self.coefficients, self.spread = np.zeros((n, m)), None
        self._ewma, self._ewma2, self._calibrated = np.zeros((len(SMOOTHINGS), n)), np.zeros((len(SMOOTHINGS), n)), 0

    @property
    def learning(self) -> bool:
        """Whether the baseline still learns (fewer frames seen than it learns from)."""
        return self.seen < self.frames

    def learn(self, features: np.ndarray, residual: np.ndarray, deviation: np.ndarray) -> None:
        """One frame's (n, m) features (baseline_features), residual and deviation from the fit so far (the
        residual less the coefficients' expected residual, as the frame function computes it)."""
        ok = np.isfinite(residual) & np.all(np.isfinite(features), axis=1)
        f, r = np.where(ok[:, None], features, 0.0), np.where(ok, residual, 0.0)
        self.seen += 1
        self.current2 += f[:, 1] ** 2
        if self.seen <= self.frames // 2:
            self.xtx += f[:, :, None] * f[:, None, :]
            self.xty += f * r[:, None]
            if self.seen == self.frames // 2:
                self._fit()
        else:
            self._ewma = smoothed(self._ewma, np.where(ok, deviation, 0.0))
            self._ewma2 += self._ewma ** 2
            self._calibrated += 1
        if not self.learning:
            white = np.sqrt(SMOOTHINGS / (2 - SMOOTHINGS))[:, None]
            floor = SPREAD_FLOOR_SHARE * np.sqrt(self.current2 / self.seen)[None, :] * white
            self.spread = np.maximum(np.maximum(np.sqrt(self._ewma2 / max(self._calibrated, 1)), floor), 1e-5)

    def _fit(self) -> None:
        m = self.xtx.shape[1]
        for k in range(self.n):
            scale = np.sqrt(np.maximum(np.diag(self.xtx[k]), 1e-30))       # columns of unit size, lightly ridged
            a = self.xtx[k] / np.outer(scale, scale) + 1e-9 * np.eye(m)
            self.coefficients[k] = np.linalg.solve(a, self.xty[k] / scale) / scale


class StepChain:
    """A frame's controller cycles: the compiled step called once per cycle through its own buffers
    (closed_loop.BufferedCall), the state handed on from its outputs to its inputs, each cycle's reference
    written in place: the setpoint from the last to the target, linearly over the frame's substeps, its rate as
    the velocity, no acceleration, tracking and enabled (the layout of simulate._reference_matrix). One call per
    cycle costs less than casadi's chained map of them (benchmarks/online.py). The step's parameters are given
    as arrays that are replaced, never changed in place (_injected copies them): each is copied in when it is a
    new one."""

    def __init__(self, step, h: float, substeps: int):
        self.call = BufferedCall(step)
        self.h, self.ns = h, substeps
        ref = self.call.inputs[2]
        ref[...] = 0.0
        ref[:, 3 * substeps:REF_CHANNELS * substeps] = 1.0     # start trigger and enable, every substep
        self.call.inputs[6][...] = h
        self._ramps: dict[int, np.ndarray] = {}
        self._constants: list = [None, None, None]

    def __call__(self, x: np.ndarray, xb: np.ndarray, setpoint: np.ndarray, target: np.ndarray,
                 constants: tuple, steps: int) -> list[np.ndarray]:
        """The step's outputs (state, bus state, outputs) after ``steps`` cycles from ``x``, ``xb``: its own
        buffers, valid until the next call (copy what you keep)."""
        call, ns = self.call, self.ns
        inputs, outputs = call.inputs, call.outputs
        for k, value in enumerate(constants):
            if self._constants[k] is not value:
                self._constants[k] = value
                inputs[3 + k][...] = np.asarray(value, dtype=float).reshape(inputs[3 + k].shape)
        ramp = self._ramps.get(steps)
        if ramp is None:
            ramp = remember(self._ramps, steps, np.arange(1, steps * ns + 1) / (steps * ns), RUNNER_LIMIT)
        delta = target - setpoint
        ref = inputs[2]
        ref[:, ns:2 * ns] = (delta / (steps * ns * self.h))[:, None]
        position = setpoint[:, None] + delta[:, None] * ramp         # (n, steps * ns)
        inputs[0][...], inputs[1][...] = x, xb
        for k in range(steps):
            if k:
                inputs[0][...], inputs[1][...] = outputs[0], outputs[1]
            ref[:, :ns] = position[:, k * ns:(k + 1) * ns]
            call.evaluate()
        return outputs


@dataclass
class Twin:
    """The study's closed loop advanced frame by frame (module docstring)."""

    study: object
    mode: str = "free"
    #: normal frames the residual baseline learns on; None: LEARN_CYCLES of the study's cycle (default_learn_frames)
    learn_frames: int | None = None
    threshold: float = 6.0
    counts: dict = field(default_factory=lambda: {k: 0 for k in ("frames",) + BAD_KINDS})
    #: what happened when: (controller time of the last good frame [s], kind), the first MAX_EVENTS
    events: list = field(default_factory=list)

    def note(self, kind: str, count: int = 1) -> None:
        """Count an event of ``kind`` (a bad frame, a resync, ...), kept with its time up to MAX_EVENTS."""
        self.counts[kind] += count
        if len(self.events) < MAX_EVENTS:
            self.events.append((self.last_time, kind, count))

    def __post_init__(self):
        from ..sim.simulate import step_function, study_setup
        if self.mode not in ("free", "tracking"):
            raise ArgumentError("mode", f"is {self.mode!r}; allowed: free, tracking")
        sim = self.study.simulation
        self.params, self.pm, x0, xb0, self.pbm, self.membership = study_setup(self.study)
        self.x, self.xb = x0.copy(), xb0.copy()
        self.step = step_function(self.study)
        self.n, self.nb = len(self.study.axes), len(self.study.buses)
        self.setpoint = self.x[:, S["q"]].copy()
        self.last_time, self.last_seq = None, None
        self._held: Frame | None = None             # a frame off the line, judged by the next one
        self._bad_seqs: set[int] = set()            # sequence numbers received but refused since the last frame
        lower, upper = self.params["lower_limit"], self.params["upper_limit"]
        span = np.where(np.isfinite(upper - lower), upper - lower, np.inf)
        speed, current = (np.asarray(limit, dtype=float) for limit in (
            IMPLAUSIBLE_FACTOR * self.params["overspeed_limit"] / np.abs(self.params["gear_ratio"]),
            IMPLAUSIBLE_FACTOR * self.params["overcurrent_limit"]))
        # the bounds of the measured (n, 3) columns, of the command's |setpoint| and of each link's |voltage|
        self._plausibility = BufferedCall(plausibility_function(
            np.column_stack([lower - IMPLAUSIBLE_FACTOR * span, -speed, -current]),
            np.column_stack([upper + IMPLAUSIBLE_FACTOR * span, speed, current]),
            np.maximum(np.abs(lower), np.abs(upper)) + IMPLAUSIBLE_FACTOR * span,
            np.array([IMPLAUSIBLE_FACTOR * b.supply.nominal_voltage_v for b in self.study.buses])))
        self._tracking = BufferedCall(tracking_function(self.n))
        if self.learn_frames is None:
            self.learn_frames = default_learn_frames(self.study)
        self.baseline = ResidualBaseline(self.n, self.learn_frames)
        self.smoothed = np.zeros((len(SMOOTHINGS), self.n))
        self.score = np.zeros(self.n)
        self.substeps, self.h = sim.substeps, sim.substep_s
        # drive-controlled positioning (mode 1): each drive's own jerk-limited profile, started when the start
        # toggle changes, from the reference's position and velocity at that instant
        self._profiles: list = [None] * self.n
        self._toggle = np.full(self.n, -1)
        self._velocity = np.zeros(self.n)
        self._chain = StepChain(self.step, self.h, self.substeps)
        self._offset: np.ndarray | None = None      # tracking: the encoders' estimated offsets [rad]
        self._command = self.setpoint.copy()
        self._correction = np.zeros(self.n)         # tracking: the reference's correction [rad]
        # a row's keys in the order _step fills them: time and sequence, per axis its values, the flags, per link
        # its voltage and DC power
        self._row_keys = ["time_s", "sequence"] + [f"{a}.{k}" for a in self.study.axis_names for k in _VALUE_KEYS] \
            + [f"{a}.anomaly" for a in self.study.axis_names] + [f"{b.name}.voltage_v" for b in self.study.buses] \
            + [f"{b.name}.dc_power_w" for b in self.study.buses]
        membership = np.array([[1.0 if a in b.axes else 0.0 for a in self.study.axis_names] for b in self.study.buses])
        self._math = BufferedCall(frame_function(self.n, self.x.shape[1], self.step.size1_out(2), membership,
                                                 np.array([b.supply.standby_power_w for b in self.study.buses])))
        self._stepped = False                       # whether a frame has been stepped (its rates are zero)

    def _tracked_reference(self, frame: Frame, command: np.ndarray) -> np.ndarray:
        """Tracking mode's reference: the command plus a correction that leads the twin's joints onto the
        machine's measured path (module docstring: an observer that acts through the twin's own drives, so the
        energy books stay the model's). The encoder offset is estimated first: the gap between measured position
        and command at the first frame, followed (an EWMA) while the command stands still, where a drive with an
        integrating velocity loop has no following error left."""
        if self._offset is None:
            measured = frame.measured[:, 0]
            gap = measured - command
            self._offset = np.where(np.isfinite(gap), gap, 0.0)
            self._start_at(measured - self._offset)
            self._command = command
            return command + self._correction
        call = self._tracking                       # (tracking_function)
        for k, value in enumerate((command, frame.measured, self._offset, self._command, self._correction)):
            call.inputs[k][...] = value.reshape(call.inputs[k].shape)
        call.evaluate()
        self._offset, self._command = call.outputs[0][:, 0].copy(), command
        return call.outputs[1][:, 0].copy()

    def _start_at(self, measured: np.ndarray) -> None:
        """Place the twin's joints, their held positions and setpoints at the first frame's measured positions
        (where measured): the state the twin starts from, before any energy is counted."""
        known = np.isfinite(measured)
        for column in (S["q"], S["hold_position"]):
            self.x[known, column] = measured[known]
        self.setpoint = np.where(known, measured, self.setpoint)

    def _positioning(self, k: int, frame: Frame, dt: float) -> float:
        """Axis k's positioning setpoint at the frame's end: its profile, new when the toggle changed."""
        from ruckig import InputParameter, Result
        if frame.toggle[k] != self._toggle[k] or self._profiles[k] is None:
            self._toggle[k] = frame.toggle[k]
            target, v, a, j = frame.command[k]
            inp = InputParameter(1)
            inp.current_position, inp.current_velocity, inp.current_acceleration = [self.setpoint[k]], \
                [float(np.clip(self._velocity[k], -v, v))], [0.0]
            inp.target_position, inp.target_velocity, inp.target_acceleration = [target], [0.0], [0.0]
            inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
            try:
                result, profile = ruckig_trajectory(inp, 1)
                ok = result in (Result.Working, Result.Finished)
            except Exception:     # a profile ruckig cannot plan (limits far off): hold
                ok = False
            self._profiles[k] = (profile, frame.time_s - dt) if ok else None
            if not ok:
                self.note("not_finite")
                return float(self.setpoint[k])
        profile, t0 = self._profiles[k]
        position, velocity, _ = profile.at_time(min(frame.time_s - t0, profile.duration))
        self._velocity[k] = velocity[0]
        return float(position[0])

    def advance(self, frame: Frame) -> list[dict]:
        """Take one decoded frame: the rows it gives (none for a frame not used; two when it confirms a
        resynchronisation, the frame held before it and itself). Order comes from the sequence numbers
        (wrap-around included), each frame's time only advances the model (module docstring)."""
        self.counts["frames"] += 1
        if not self._plausible(frame):
            self._reject(frame, "implausible")
            return []
        if self.last_seq is None:
            return [self._step(frame, self.study.simulation.bus_cycle_s)]
        ahead = (frame.sequence - self.last_seq) % SEQUENCE_MODULUS
        if ahead == 0:
            self._reject(frame, "duplicate")
            return []
        if self._follows(frame, self.last_seq, self.last_time):
            if self._held is not None:              # the frame held before this one was off the line
                self._reject(self._held, "out_of_order")
                self._held = None
            return [self._on_line(frame, ahead)]
        if self._held is not None and self._follows(frame, self._held.sequence, self._held.time_s):
            held, self._held = self._held, None     # two frames on a new line: the machine restarted or jumped
            self.note("resync")
            self._bad_seqs.clear()
            dt = frame.time_s - held.time_s           # (a long pause on the new line is held through too)
            bus = self.study.simulation.bus_cycle_s
            return [self._step(held, bus), self._step(frame, dt if dt <= MAX_GAP_S else bus)]
        if self._held is not None:
            self._reject(self._held, "out_of_order")
        self._held = frame                          # off the line: judged by the frame after it
        return []

    def finish(self) -> None:
        """The stream ended (or the twin stops): a frame still held off the line is counted out of order."""
        if self._held is not None:
            self._reject(self._held, "out_of_order")
            self._held = None

    def _follows(self, frame: Frame, sequence: int, time_s: float) -> bool:
        """Whether ``frame`` continues the line of a frame (sequence, time): a later sequence number (less than
        half the modulus ahead) and a later time, at most MAX_GAP_S beyond what its sequence step takes."""
        ahead = (frame.sequence - sequence) % SEQUENCE_MODULUS
        dt = frame.time_s - time_s
        return 0 < ahead < SEQUENCE_MODULUS // 2 and 0 < dt <= MAX_GAP_S + 2 * ahead * self.study.simulation.bus_cycle_s

    def _on_line(self, frame: Frame, ahead: int) -> dict:
        """A frame on the line: frames lost before it counted (not those received and refused), a long pause
        (the machine away, its sequence running on) held through instead of run through."""
        lost = ahead - 1 - sum(1 for s in self._bad_seqs if 0 < (s - self.last_seq) % SEQUENCE_MODULUS < ahead)
        self._bad_seqs.clear()
        dt = frame.time_s - self.last_time
        if dt > MAX_GAP_S:
            self.note("gap")
            return self._step(frame, self.study.simulation.bus_cycle_s)
        if lost > 0:
            self.note("missing", lost)              # lost on the way: the command held over them
        return self._step(frame, dt)

    def _reject(self, frame: Frame, kind: str) -> None:
        """A received frame not used, counted once in ``kind``; its sequence number is not counted missing."""
        self.note(kind)
        if len(self._bad_seqs) < MAX_EVENTS:
            self._bad_seqs.add(frame.sequence)

    def note_refused(self, kind: str, sequence: int | None) -> None:
        """A datagram refused before it became a frame (decode), counted once; its sequence number, where its
        header could be read, is not counted missing."""
        self.counts["frames"] += 1
        self.note(kind)
        if sequence is not None and len(self._bad_seqs) < MAX_EVENTS:
            self._bad_seqs.add(sequence)

    def _plausible(self, frame: Frame) -> bool:
        """Measured values within IMPLAUSIBLE_FACTOR of the study's limits (positions: within the joint range
        widened by that factor of itself; NaN, not measured, passes): plausibility_function."""
        call = self._plausibility
        call.inputs[0][...], call.inputs[1][...], call.inputs[2][...] = frame.measured, frame.command, frame.bus
        call.evaluate()
        return not call.outputs[0][0, 0]

    def _step(self, frame: Frame, dt: float) -> dict:
        """Advance the model by ``dt`` with the frame's commands; the frame's row."""
        step_s = self.study.simulation.step_s
        steps = max(int(round(dt / step_s)), 1)
        target = np.where(frame.mode == CSP, frame.command[:, 0], self.setpoint)
        modes = frame.mode.tolist()
        if POSITIONING in modes:
            for k, m in enumerate(modes):
                if m == POSITIONING:
                    target[k] = self._positioning(k, frame, steps * step_s)
        if self.mode == "tracking":                  # follow the machine: its measured position is the reference
            target = self._tracked_reference(frame, target)
        before = self.x                             # (replaced below, never changed in place)
        x, xb, y = self._chain(self.x, self.xb, self.setpoint, target, (self.pm, self.pbm, self.membership), steps)
        self.x, self.xb = np.array(x), np.array(xb)
        self.setpoint = target
        self.last_time, self.last_seq = frame.time_s, frame.sequence
        length = steps * step_s
        values, features, residual, deviation, ewma, score, correction, link_power = self._frame_math(
            before, x, y, frame, length, 1.0 / length if self._stepped else 0.0)
        self._stepped = True
        if self.mode == "tracking":                  # the correction moves by TRACKING_GAIN of the measured gap
            self._correction = correction[:, 0].copy()
        if self.baseline.learning:
            self.baseline.learn(features, residual[:, 0], deviation[:, 0])
            values[:, 5] = self.score
            flags = np.zeros(self.n, dtype=bool)
        else:
            self.smoothed, self.score = np.array(ewma), score[:, 0].copy()
            flags = self.score > self.threshold
        return dict(zip(self._row_keys, [frame.time_s, frame.sequence] + values.ravel().tolist() + flags.tolist()
                        + self.xb[:, 0].tolist() + link_power.ravel().tolist()))

    def _frame_math(self, before: np.ndarray, x: np.ndarray, y: np.ndarray, frame: Frame, length: float,
                    rate: float) -> list:
        """frame_function's outputs for this frame: its own buffers, valid until the next frame."""
        math_in = self._math.inputs
        math_in[0][...], math_in[1][...], math_in[2][...], math_in[3][...] = before, x, y, frame.measured
        math_in[4][...], math_in[5][...] = self.baseline.coefficients, self.smoothed
        math_in[6][...] = 1.0 if self.baseline.spread is None else self.baseline.spread
        math_in[7][:, 0] = 0.0 if self._offset is None else self._offset
        math_in[8][:, 0], math_in[9][...], math_in[10][...] = self._correction, length, rate
        self._math.evaluate()
        return self._math.outputs

#: a link's energy delivered by its supply on the DC side: grid import less export less the supply's own loss,
#: as weights of the bus state (BUS_STATE)
_LINK_ENERGY = np.array([{"e_import": 1.0, "e_export": -1.0, "e_supply_loss": -1.0}.get(name, 0.0)
                         for name in BUS_STATE])


def emulated_frames(study, *, inject: dict | None = None, noise_a: float = 0.0, seed: int = 0,
                    cycles: int = 1, energy_out: list | None = None, command: str = "csp") -> list[bytes]:
    """The machine, emulated: the study's planned motion streamed as CSP setpoints, one frame per bus cycle,
    followed by the same closed loop as the twin's (a :class:`Twin` on the machine's own parameters), whose
    position, velocity and current are the frame's measurements, with Gaussian current noise ``noise_a``
    [A rms]. ``inject``: a deviation from controller time ``from_s`` [s] (:func:`_injected`), e.g.
    ``{"axis": "A2", "friction": 1.3, "from_s": 6.0}``, or a list of them (in time order; at one time a mechanics
    change first). ``cycles`` repeats the study's run. ``energy_out``, when given, receives the machine's net DC
    energy of all its drives after each frame [J] (what a meter would read).
    ``command = "positioning"``: the study's moves as positioning commands instead (mode 1: each move's
    targets and limits, its axes' start toggles flipped when the move starts), the drives interpolating."""
    from ..sim.closed_loop import P
    from ..sim.simulate import reference_for
    sim = study.simulation
    ref = reference_for(study)
    per_bus = int(round(sim.bus_cycle_s / sim.substep_s))
    setpoints = ref.position[per_bus::per_bus]
    run_s = len(setpoints) * sim.bus_cycle_s
    names = study.axis_names
    machine = Twin(study, learn_frames=1)
    positioning = np.array([[a.initial_position, a.max_velocity, a.max_acceleration, a.max_jerk] for a in study.axes])
    toggles = np.zeros(len(names), dtype=int)
    pending = []
    rng = np.random.default_rng(seed)
    n, nb = len(study.axes), len(study.buses)
    frames, frozen = [], None
    pending_injections = sorted(([inject] if isinstance(inject, dict) else list(inject or ())),
                                key=lambda d: (d.get("from_s", 0.0), "payload_kg" not in d and "link_mass_kg" not in d))
    active: list[dict] = []
    count = len(setpoints) * cycles
    for f in range(count):
        t = (f + 1) * sim.bus_cycle_s
        for spec in [d for d in pending_injections if t >= d.get("from_s", 0.0)]:
            machine = _injected(machine, spec, P)
            pending_injections.remove(spec)
            active.append(spec)
        if command == "positioning":
            if f % len(setpoints) == 0:               # a new run: its moves, at their command times
                pending = sorted(zip((s + (f // len(setpoints)) * run_s for s in ref.move_starts_s), study.moves),
                                 key=lambda p: p[0])
            while pending and pending[0][0] <= t - sim.bus_cycle_s + 1e-9:
                _, move = pending.pop(0)
                for axis, value in move.targets.items():
                    k = names.index(axis)
                    positioning[k] = (value, move.max_velocity[axis], move.max_acceleration[axis], move.max_jerk[axis])
                    toggles[k] ^= 1
            cmd, modes = positioning.copy(), np.full(n, POSITIONING)
        else:
            cmd, modes = np.column_stack([setpoints[f % len(setpoints)], np.full((n, 3), math.nan)]), np.full(n, CSP)
        frame = Frame(f, t, modes, toggles.copy(), cmd, np.full((n, 3), math.nan), np.full((nb, 2), math.nan))
        delivered0, voltage0 = machine.xb @ _LINK_ENERGY, machine.xb[:, BS["voltage"]].copy()
        machine.advance(frame)
        position = machine.x[:, S["q"]].copy()
        stuck = next((d for d in active if d.get("encoder") == "stuck"), None)
        if stuck is not None:                                   # that axis' measured position frozen
            k = study.axis_names.index(stuck["axis"])
            frozen = float(position[k]) if frozen is None else frozen
            position[k] = frozen
        frame.measured = np.column_stack([position, machine.x[:, S["v"]],
                                          machine.x[:, S["i"]] + noise_a * rng.standard_normal(n)])
        # each link's supply current on its DC side, averaged over the frame (the energy the supply delivered
        # into the link over the frame's mean voltage), as a drive's filtered DC-link measurement
        voltage = machine.xb[:, BS["voltage"]]
        supply_current = (machine.xb @ _LINK_ENERGY - delivered0) / (sim.bus_cycle_s * 0.5 * (voltage + voltage0))
        frame.bus = np.column_stack([voltage, supply_current])
        frames.append(encode(frame))
        if energy_out is not None:
            energy_out.append(float(np.sum(machine.x[:, S["e_consumed"]] - machine.x[:, S["e_recovered"]])))
    return frames


#: the step parameters a deviation changes in place (friction, resistance): kept when the mechanics change
_DEVIATED = ("joint_coulomb_nm", "joint_viscous_nm_s", "motor_coulomb_nm", "motor_viscous_nm_s", "resistance")


def _injected(machine: Twin, inject: dict, P: dict) -> Twin:
    """The machine after a deviation: an axis' friction (``friction``: factor on joint and motor Coulomb and
    viscous friction) or winding resistance (``resistance``: factor) changed, its encoder stuck
    (``encoder = "stuck"``, applied to the measurements), or its mechanics changed: the payload's mass
    (``payload_kg``) or a link's (``link_mass_kg`` added to the body ``joint`` moves, at its centre of mass, so
    that the centre of mass stays), where a twin of the changed study takes over the machine's state."""
    if "payload_kg" in inject or "link_mass_kg" in inject:
        import copy

        from ..study import study_from_document
        document = copy.deepcopy(machine.study.document)      # (the study as loaded, its --set included)
        robot = document.setdefault("robot", {})
        if "payload_kg" in inject:
            robot.setdefault("payload", {})["mass_kg"] = inject["payload_kg"]
        else:
            import pinocchio as pin
            model, joint = machine.study.mechanics.model, inject["joint"]
            added = pin.Inertia(inject["link_mass_kg"], model.inertias[model.getJointId(joint)].lever,
                                np.zeros((3, 3))).toDynamicParameters()
            corrections = robot.setdefault("inertia_corrections", {})
            corrections[joint] = [float(x) for x in np.asarray(corrections.get(joint, np.zeros(10))) + added]
        other = Twin(study_from_document(document, machine.study.path, machine.study.origins), learn_frames=1)
        for attr in ("x", "xb", "setpoint", "last_time", "last_seq", "_profiles", "_toggle", "_velocity"):
            setattr(other, attr, getattr(machine, attr))
        other.pm = other.pm.copy()
        for name in _DEVIATED:                                  # the deviations applied before stay
            other.pm[P[name]] = machine.pm[P[name]]
        return other
    if "axis" in inject and ("friction" in inject or "resistance" in inject):
        k = machine.study.axis_names.index(inject["axis"])
        machine.pm = machine.pm.copy()
        if "friction" in inject:
            for name in _DEVIATED[:4]:
                machine.pm[P[name], k] *= inject["friction"]
        if "resistance" in inject:
            machine.pm[P["resistance"], k] *= inject["resistance"]
    return machine


def run_frames(twin: Twin, frames) -> list[dict]:
    """Feed the twin a sequence of datagrams; bad ones are counted, the others give rows."""
    rows = []
    for data in frames:
        try:
            frame = decode(data, twin.n, twin.nb)
        except FrameError as exc:
            twin.note_refused(exc.kind, exc.sequence)
            continue
        rows += twin.advance(frame)
    return rows


def listen_udp(twin: Twin, host: str, port: int, *, idle_s: float | None = None, first_s: float | None = None,
               max_frames: int | None = None, on_row=None, ready=None) -> None:
    """Receive frames on host:port and give each row to ``on_row``: until stopped (a signal: the exception
    propagates to the caller, which keeps what it was given), or, for batch use, until no frame came for
    ``idle_s`` once the stream has begun (``first_s`` for the first frame), or ``max_frames``. A pause is not
    an end: without ``idle_s`` the twin waits, and the next frame's time gap is counted (Twin.advance).
    ``ready`` is called once the socket listens. Nothing is kept here: memory does not grow with the frames."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)
        sock.bind((host, port))
        sock.settimeout(first_s)
        if ready:
            ready()
        while max_frames is None or twin.counts["frames"] < max_frames:
            try:
                data, _ = sock.recvfrom(65536)
            except socket.timeout:
                break
            sock.settimeout(idle_s)
            for row in run_frames(twin, [data]):
                if on_row:
                    on_row(row)


def send_udp(frames: list[bytes], host: str, port: int, realtime_period_s: float | None = None) -> None:
    """Send ``frames`` to HOST:PORT over UDP, one per ``realtime_period_s`` of wall time when given."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        start = time.perf_counter()
        for k, data in enumerate(frames):
            sock.sendto(data, (host, port))
            if realtime_period_s:
                delay = start + (k + 1) * realtime_period_s - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            elif k % 64 == 63:
                time.sleep(0.001)        # let the receiver keep up on one machine (UDP drops what overflows)


class ParquetLog:
    """The twin's rows written as they come, one Parquet file per ``rows_per_file`` rows (log-00000.parquet,
    ...), each written whole under a temporary name. The rows wait in one preallocated array per column (8 bytes
    a value, not a dict per row), so memory stays flat however long the twin runs."""

    def __init__(self, folder, rows_per_file: int = 20_000):
        from pathlib import Path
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


def read_replay(path, study) -> list[bytes]:
    """A replay file (Parquet or CSV with the frame's fields as columns: time_s, sequence, <axis>.mode,
    <axis>.toggle, <axis>.setpoint_rad, <axis>.max_velocity_rad_s, <axis>.max_acceleration_rad_s2,
    <axis>.max_jerk_rad_s3, <axis>.position_rad, <axis>.velocity_rad_s, <axis>.current_a, <bus>.voltage_v,
    <bus>.supply_current_a) as the datagrams it stands for."""
    import csv
    from pathlib import Path
    path = Path(path)
    if not path.is_file():
        raise InputError("replay", str(path), "no such file; allowed: a Parquet or CSV replay file (docs/online.md)")
    try:
        if path.suffix == ".parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq
            try:
                rows = pq.read_table(path).to_pylist()
            except (pa.ArrowException, OSError) as exc:       # empty, truncated or not Parquet at all
                raise InputError(str(path), "", f"not a readable Parquet replay file ({_first_line(exc)}); allowed: "
                                 "a Parquet or CSV replay file (docs/online.md)") from None
        else:
            with path.open(newline="") as fh:
                rows = [{k: float(v) if v not in ("", None) else math.nan for k, v in r.items()}
                        for r in csv.DictReader(fh)]
    except (ValueError, TypeError, UnicodeDecodeError, csv.Error) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(str(path), "", f"not a readable replay file ({_first_line(exc)}); allowed: a Parquet or CSV "
                         "file of numbers with the columns of docs/online.md") from None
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
    from pathlib import Path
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


class UdpPublisher:
    """The twin's results back over UDP, one result frame per frame (docs/online.md)."""

    def __init__(self, host: str, port: int, twin: Twin):
        self.address, self.twin = (host, port), twin
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def publish(self, row: dict) -> None:
        """Send one row of results as a result datagram (docs/online.md)."""
        t = self.twin
        parts = [RESULT_HEADER.pack(RESULT_MAGIC, row["sequence"], row["time_s"], t.n, 0)]
        for a in t.study.axis_names:
            parts.append(RESULT_AXIS.pack(row[f"{a}.current_a"], row[f"{a}.torque_nm"], row[f"{a}.dc_power_w"],
                                          row[f"{a}.energy_j"], row[f"{a}.residual_a"], row[f"{a}.score"],
                                          row[f"{a}.winding_temperature_c"], int(row[f"{a}.anomaly"])))
        parts.append(RESULT_COUNTS.pack(*(t.counts[k] for k in ("frames",) + BAD_KINDS)))
        self.sock.sendto(b"".join(parts), self.address)

    def close(self) -> None:
        """Close the publisher's socket."""
        self.sock.close()
