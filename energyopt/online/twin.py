"""The online twin: the same compiled closed-loop step, advanced frame by frame with a machine's commands
(docs/online.md), beside the machine.

The twin (:class:`Twin`) advances by each frame's time in whole simulation steps, the frame's setpoints
interpolated linearly over it (position, and the velocity feed-forward as the setpoint's rate), with the study's
own parameters; ``tracking`` also leads the twin's reference onto the machine's measured path through a slow
outer loop (TRACKING_GAIN), encoder offsets estimated at standstill, so the energy books stay the model's
(docs/model.md). Per frame it gives the predicted current, torque and DC power per axis, the residual against the
measured current and an anomaly score against the residual's normal baseline for the motion
(:class:`~energyopt.online.baseline.ResidualBaseline`); an axis is flagged above ``threshold``. Frames are ordered
by :class:`FrameSequencer`; frames that cannot be used are counted once by kind and never stop the twin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..caches import remember
from ..errors import ArgumentError
from ..motion.interpolator import ruckig_trajectory
from ..motion.limits import ruckig_input
from ..sim.closed_loop import REF_CHANNELS, S
from ..sim.compile import BufferedCall
from .baseline import SMOOTHINGS, ResidualBaseline, default_learn_frames
from .kernels import VALUE_KEYS, frame_function, plausibility_function, tracking_function
from .protocol import BAD_KINDS, CSP, POSITIONING, SEQUENCE_MODULUS, Frame, FrameError, decode

#: frame lengths (in steps) whose reference ramps a twin keeps: jittery frame times must not grow it
RUNNER_LIMIT = 16
#: a gap in controller time beyond which the twin resynchronises instead of running through it [s]
MAX_GAP_S = 1.0
#: a measured value beyond this factor of the study's limits (speed: the overspeed limit, current: the overcurrent
#: limit, DC-link voltage: the supply's nominal voltage; positions: the joint range widened by this factor of
#: itself) is not a measurement: the frame is "implausible"
IMPLAUSIBLE_FACTOR = 4.0
#: the most events (bad frames, with the controller time of the last good frame) kept for online.json
MAX_EVENTS = 10_000


class StepChain:
    """A frame's controller cycles: the compiled step called once per cycle through its own buffers
    (closed_loop.BufferedCall), the state handed on from its outputs to its inputs, each cycle's reference
    written in place: the setpoint from the last to the target, linearly over the frame's substeps, its rate as
    the velocity, no acceleration, tracking and enabled (the layout of setup.reference_matrix). One call per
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


class FrameSequencer:
    """The frames' order (docs/online.md), apart from the model: which received frames are stepped, in which
    order and over how long, and what is counted. Frames are ordered by sequence number (uint32, wrapping); a
    frame off the line is held and judged by the next one (out of order, or two frames on a new line: a
    resynchronisation after a restart); a long pause is held through, not run through; frames lost on the way
    are counted, those received and refused are not. Pure: sequence numbers and times only; ``note(kind,
    count)`` is told of each event."""

    def __init__(self, bus_cycle_s: float, note: Callable[[str, int], None]):
        self.bus_cycle_s, self._note = bus_cycle_s, note
        self.last_time: float | None = None         # the last frame stepped
        self.last_seq: int | None = None
        self._held: Frame | None = None             # a frame off the line, judged by the next one
        self._bad_seqs: set[int] = set()            # sequence numbers received but refused since the last frame

    def order(self, frame: Frame) -> list[tuple[Frame, float]]:
        """The frames to step now, each with the time it advances the model [s]: none (a duplicate, or held),
        the frame itself, or the frame held before it and itself (a resynchronisation)."""
        if self.last_seq is None:
            return [(frame, self.bus_cycle_s)]
        ahead = (frame.sequence - self.last_seq) % SEQUENCE_MODULUS
        if ahead == 0:
            self.reject(frame, "duplicate")
            return []
        if self._follows(frame, self.last_seq, self.last_time):
            if self._held is not None:              # the frame held before this one was off the line
                self.reject(self._held, "out_of_order")
                self._held = None
            return [self._on_line(frame, ahead)]
        if self._held is not None and self._follows(frame, self._held.sequence, self._held.time_s):
            held, self._held = self._held, None     # two frames on a new line: the machine restarted or jumped
            self._note("resync", 1)
            self._bad_seqs.clear()
            dt = frame.time_s - held.time_s           # (a long pause on the new line is held through too)
            return [(held, self.bus_cycle_s), (frame, dt if dt <= MAX_GAP_S else self.bus_cycle_s)]
        if self._held is not None:
            self.reject(self._held, "out_of_order")
        self._held = frame                          # off the line: judged by the frame after it
        return []

    def stepped(self, frame: Frame) -> None:
        """The model has stepped ``frame``: the line goes on from it."""
        self.last_time, self.last_seq = frame.time_s, frame.sequence

    def finish(self) -> None:
        """The stream ended: a frame still held off the line is counted out of order."""
        if self._held is not None:
            self.reject(self._held, "out_of_order")
            self._held = None

    def reject(self, frame: Frame, kind: str) -> None:
        """A received frame not used, counted once in ``kind``; its sequence number is not counted missing."""
        self.refused(kind, frame.sequence)

    def refused(self, kind: str, sequence: int | None) -> None:
        """A datagram refused (``kind``), counted once; its sequence number, where known, not counted missing."""
        self._note(kind, 1)
        if sequence is not None and len(self._bad_seqs) < MAX_EVENTS:
            self._bad_seqs.add(sequence)

    def _follows(self, frame: Frame, sequence: int, time_s: float | None) -> bool:
        """Whether ``frame`` continues the line of a frame (sequence, time): a later sequence number (less than
        half the modulus ahead) and a later time, at most MAX_GAP_S beyond what its sequence step takes."""
        ahead = (frame.sequence - sequence) % SEQUENCE_MODULUS
        dt = frame.time_s - (time_s if time_s is not None else -math.inf)
        return 0 < ahead < SEQUENCE_MODULUS // 2 and 0 < dt <= MAX_GAP_S + 2 * ahead * self.bus_cycle_s

    def _on_line(self, frame: Frame, ahead: int) -> tuple[Frame, float]:
        """A frame on the line: frames lost before it counted (not those received and refused), a long pause
        (the machine away, its sequence running on) held through instead of run through."""
        last_seq, last_time = self.last_seq or 0, self.last_time or 0.0
        lost = ahead - 1 - sum(1 for s in self._bad_seqs if 0 < (s - last_seq) % SEQUENCE_MODULUS < ahead)
        self._bad_seqs.clear()
        dt = frame.time_s - last_time
        if dt > MAX_GAP_S:
            self._note("gap", 1)
            return frame, self.bus_cycle_s
        if lost > 0:
            self._note("missing", lost)             # lost on the way: the command held over them
        return frame, dt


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
            self.events.append((self.sequencer.last_time, kind, count))

    @property
    def last_time(self) -> float | None:
        """The controller time of the last frame stepped [s] (None before the first)."""
        return self.sequencer.last_time

    @property
    def last_seq(self) -> int | None:
        """The sequence number of the last frame stepped (None before the first)."""
        return self.sequencer.last_seq

    def take_over(self, machine: "Twin") -> None:
        """Continue where ``machine`` is: its state, setpoints, frame position and positioning profiles (a twin of
        a changed study taking over a running machine, the emulator's mechanics deviations)."""
        self.x, self.xb, self.setpoint = machine.x, machine.xb, machine.setpoint
        self.sequencer.last_time, self.sequencer.last_seq = machine.sequencer.last_time, machine.sequencer.last_seq
        self._profiles, self._toggle, self._velocity = machine._profiles, machine._toggle, machine._velocity

    def with_parameters(self, values: dict[int, np.ndarray]) -> None:
        """Replace rows of the step's parameters (P's index -> one value per axis): the step's parameter array
        is replaced, never changed in place (StepChain copies it in when it is a new one)."""
        pm = self.pm.copy()
        for row, value in values.items():
            pm[row] = value
        self.pm = pm

    def __post_init__(self):
        from ..sim.setup import step_function, study_setup
        if self.mode not in ("free", "tracking"):
            raise ArgumentError("mode", f"is {self.mode!r}; allowed: free, tracking")
        sim = self.study.simulation
        self.params, self.pm, x0, xb0, self.pbm, self.membership = study_setup(self.study)
        self.x, self.xb = x0.copy(), xb0.copy()
        self.step = step_function(self.study)
        self.n, self.nb = len(self.study.axes), len(self.study.buses)
        self.setpoint = self.x[:, S["q"]].copy()
        self.sequencer = FrameSequencer(sim.bus_cycle_s, self.note)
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
        self._row_keys = ["time_s", "sequence"] + [f"{a}.{k}" for a in self.study.axis_names for k in VALUE_KEYS] \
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
        from ruckig import Result
        if frame.toggle[k] != self._toggle[k] or self._profiles[k] is None:
            self._toggle[k] = frame.toggle[k]
            target, v, a, j = frame.command[k]
            inp = ruckig_input([self.setpoint[k]], [target], [v], [a], [j],
                               velocity=[float(np.clip(self._velocity[k], -v, v))])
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
        (FrameSequencer), each frame's time only advances the model (module docstring)."""
        self.counts["frames"] += 1
        if not self._plausible(frame):
            self.sequencer.reject(frame, "implausible")
            return []
        return [self._step(f, dt) for f, dt in self.sequencer.order(frame)]

    def finish(self) -> None:
        """The stream ended (or the twin stops): a frame still held off the line is counted out of order."""
        self.sequencer.finish()

    def note_refused(self, kind: str, sequence: int | None) -> None:
        """A datagram refused before it became a frame (decode), counted once; its sequence number, where its
        header could be read, is not counted missing."""
        self.counts["frames"] += 1
        self.sequencer.refused(kind, sequence)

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
        self.sequencer.stepped(frame)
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
