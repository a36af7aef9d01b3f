"""Drive-controlled positioning: the command side's sequence and each drive's own interpolator.

The command side (PLC / robot controller) sends, every bus cycle, a target position with
v/a/j limits and a start trigger. The drive interpolates a jerk-limited profile itself
(ruckig, the open analogue of a drive's positioning generator); axes of a synchronised move
share one ruckig problem with time synchronisation, as a controller that scales the
limits for a common finish does.

The sequence waits for the interpolator's "target reached" (command value at the target),
read at the next bus cycle, then for the dwell; so the reference depends on commands only and is
computed once, before the closed loop runs. Faults abort the reference inside the loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

from ..errors import ArgumentError, InputError
from ..frozen import FrozenDict
from .limits import ruckig_input
from .setpoints import Stream

#: the longest single move [s]
MAX_MOVE_DURATION_S = 3600.0


@dataclass(frozen=True)
class Move:
    """One positioning command: targets and joint-side limits per axis name, SI units.

    ``dwell_s`` is the wait after the move's target is reached before the next command;
    ``min_dwell_s`` the least the process allows (an optimiser may shorten the dwell to it).
    ``synchronized``: the axes finish together (time synchronisation).
    """

    targets: dict[str, float]
    max_velocity: dict[str, float]
    max_acceleration: dict[str, float]
    max_jerk: dict[str, float]
    dwell_s: float = 0.0
    synchronized: bool = True
    min_dwell_s: float = 0.0
    #: cyclic synchronous position: the command side streams these setpoints instead of a target
    #: (``targets`` are then the stream's last setpoints; the limits are not used)
    stream: Stream | None = None
    #: a path move: its stream is planned from this when first needed (an energyopt.motion.path_moves.PathPlan;
    #: ``targets`` are the path's last waypoint)
    path: Any = None

    def __post_init__(self) -> None:
        """The per-axis tables read-only; every number finite and in its range (a move changed with
        ``dataclasses.replace`` is checked as one read from a file is, as far as the move alone can tell)."""
        for name in ("targets", "max_velocity", "max_acceleration", "max_jerk"):
            table = getattr(self, name)
            if not isinstance(table, dict):
                raise TypeError(f"Move.{name} must be a dict of axis name -> number, got {type(table).__name__}")
            for axis, value in table.items():
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or (
                        name != "targets" and value <= 0.0):
                    raise ArgumentError(f"Move.{name}", f"is {value!r} for axis {axis}; allowed: a finite number"
                                        + ("" if name == "targets" else " > 0"), field=str(axis))
            object.__setattr__(self, name, FrozenDict(table))
        for name in ("dwell_s", "min_dwell_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= MAX_MOVE_DURATION_S:
                raise ArgumentError(f"Move.{name}", f"is {value!r}; allowed: a number of seconds from 0 to "
                                    f"{MAX_MOVE_DURATION_S:g}")
        if self.min_dwell_s > self.dwell_s + 1e-9:
            raise ArgumentError("Move.min_dwell_s", f"is {self.min_dwell_s!r} s; allowed: at most the move's dwell_s "
                                f"({self.dwell_s!r} s)")

    @property
    def streamed(self) -> bool:
        """Whether the move streams setpoints (CSP or a path move) rather than being a positioning command."""
        return self.stream is not None or self.path is not None

    def setpoints(self) -> Stream | None:
        """The setpoints the move streams (a path move's planned now, if not yet); None for a positioning move."""
        return self.path.stream() if self.path is not None else self.stream


@dataclass(frozen=True)
class Reference:
    """Interpolator output sampled at the drive's controller cycle.

    ``t`` (K,) [s] are the sample instants; ``position``, ``velocity``, ``acceleration`` are
    (K, n) [rad, rad/s, rad/s^2] joint side; ``tracking`` (K,) is 1 from the first start trigger on;
    ``target`` (K, n) the target position last sent by the command side; ``move_index`` (K,)
    the active move (-1 before the first). ``move_starts_s`` / ``move_ends_s`` per move.
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    tracking: np.ndarray
    target: np.ndarray
    move_index: np.ndarray
    move_starts_s: tuple[float, ...]
    move_ends_s: tuple[float, ...]
    duration_s: float


def _ceil_to(t: float, grid: float) -> float:
    return math.ceil(t / grid - 1e-9) * grid


def _sample_profile(profile, t_rel: np.ndarray):
    """Evaluate one ruckig DoF profile (7 jerk phases) at times relative to its start."""
    durations = np.asarray(profile.t, dtype=float)
    bounds = np.concatenate(([0.0], np.cumsum(durations)))
    jerk = np.asarray(profile.j, dtype=float)
    a0 = np.asarray(profile.a, dtype=float)
    v0 = np.asarray(profile.v, dtype=float)
    p0 = np.asarray(profile.p, dtype=float)
    t_rel = np.clip(t_rel, 0.0, bounds[-1])
    k = np.clip(np.searchsorted(bounds, t_rel, side="right") - 1, 0, 6)
    dt = t_rel - bounds[k]
    j, a, v = jerk[k], a0[k], v0[k]        # each phase coefficient gathered once
    pos = p0[k] + dt * (v + dt * (a / 2.0 + dt * j / 6.0))
    vel = v + dt * (a + dt * j / 2.0)
    acc = a + dt * j
    return pos, vel, acc


class _Positioning:
    """A positioning move's ruckig trajectory, sampled like a setpoint stream (see :func:`plan`)."""

    def __init__(self, trajectory: Trajectory):
        self.trajectory = trajectory
        self.duration = trajectory.duration

    def sample(self, column: int, t_rel: np.ndarray):
        return _sample_profile(self.trajectory.profiles[0][column], t_rel)

    def final(self, column: int) -> float:
        return float(self.trajectory.profiles[0][column].pf)


#: how much the limits are lowered when ruckig fails on a move that lies exactly on the boundary between two
#: of its profile types (e.g. 0.05 rad at 10 rad/s^2 and 200 rad/s^3, where the acceleration just reaches its
#: limit: ruckig 0.19 reports "error in step 1" from some start positions); a drive's planner always plans it
BOUNDARY_RETRY_FACTOR = 1.0 - 1e-9


def ruckig_trajectory(inp: InputParameter, dofs: int):
    """ruckig's trajectory for ``inp``; if ruckig fails, once more with acceleration and jerk limits lowered by
    BOUNDARY_RETRY_FACTOR (the result still within the limits), raising that attempt's error if it fails too."""
    traj = Trajectory(dofs)
    try:
        return Ruckig(dofs).calculate(inp, traj), traj
    except Exception:   # RuckigError or an unknown result code (ValueError)
        inp.max_acceleration = [a * BOUNDARY_RETRY_FACTOR for a in inp.max_acceleration]
        inp.max_jerk = [j * BOUNDARY_RETRY_FACTOR for j in inp.max_jerk]
        traj = Trajectory(dofs)
        return Ruckig(dofs).calculate(inp, traj), traj


def interpolate(axes: list[str], initial: np.ndarray, moves: list[Move], origin: str = "study"):
    """Each move's motion as the drive runs it: (the moving axes' indices, an object with ``duration``,
    ``sample(column, t_rel)`` and ``final(column)``) -- a ruckig trajectory for a positioning move, the
    stream itself for a CSP move.

    A positioning move starts at rest from the previous targets, so its trajectory does not depend on
    when it starts: timing (bus cycles, dwells) is applied afterwards by :func:`schedule`. A stream must
    start where its axes are.
    """
    index = {name: k for k, name in enumerate(axes)}
    state = np.array(initial, dtype=float)
    out = []
    for m_idx, move in enumerate(moves):
        if move.streamed:
            stream = move.setpoints()
            dofs = [index[a] for a in stream.axes]
            for column, k in enumerate(dofs):
                if abs(stream.values[0, column] - state[k]) > 1e-6:
                    raise InputError(origin, f"moves[{m_idx}].setpoints", f"the stream starts axis {stream.axes[column]} "
                                     f"at {stream.values[0, column]:.6g} rad, but the axis is at {state[k]:.6g} rad "
                                     "there; allowed: a stream that starts where its axes are (the drive would jump)")
            if not stream.duration <= MAX_MOVE_DURATION_S:
                raise InputError(origin, f"moves[{m_idx}].setpoints", f"the stream lasts {stream.duration:.4g} s; "
                                 f"allowed: at most {MAX_MOVE_DURATION_S:g} s")
            out.append((dofs, stream))
            for column, k in enumerate(dofs):
                state[k] = stream.final(column)
            continue
        dofs = [index[a] for a in move.targets]
        inp = ruckig_input([state[k] for k in dofs], [move.targets[a] for a in move.targets],
                           [move.max_velocity[a] for a in move.targets],
                           [move.max_acceleration[a] for a in move.targets], [move.max_jerk[a] for a in move.targets])
        inp.synchronization = Synchronization.Time if move.synchronized else Synchronization.No
        try:
            result, traj = ruckig_trajectory(inp, len(dofs))
        except Exception as exc:   # RuckigError, or a result code its Python enum does not know (ValueError)
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InputError(origin, f"moves[{m_idx}]", f"the drive interpolator cannot plan this move ({reason}); "
                             "allowed: limits that give a move of at most "
                             f"{MAX_MOVE_DURATION_S:g} s") from None
        if result not in (Result.Working, Result.Finished):
            raise InputError(origin, f"moves[{m_idx}]", f"the drive interpolator rejects this move ({result})")
        if not traj.duration <= MAX_MOVE_DURATION_S:
            raise InputError(origin, f"moves[{m_idx}]", f"with these limits the move lasts {traj.duration:.4g} s; "
                             f"allowed: at most {MAX_MOVE_DURATION_S:g} s (raise max_velocity_rad_s, "
                             "max_acceleration_rad_s2 or max_jerk_rad_s3)")
        for profile in traj.profiles[0]:
            if profile.brake.duration > 0.0:  # only happens for a start outside the limits
                raise InputError(origin, f"moves[{m_idx}]", "start state violates the limits")
        out.append((dofs, _Positioning(traj)))
        for k, a in zip(dofs, move.targets):
            state[k] = move.targets[a]
    return out


def schedule(durations: list[float], dwells: list[float], start_delay_s: float, bus_cycle_s: float):
    """Command times: each move starts on a bus cycle, after the previous move's target reached
    (read at the next bus cycle) and its dwell. Returns (starts, ends, end of the last dwell)."""
    t_cmd = _ceil_to(start_delay_s, bus_cycle_s)
    starts, ends = [], []
    for duration, dwell in zip(durations, dwells):
        starts.append(t_cmd)
        ends.append(t_cmd + duration)
        t_cmd = _ceil_to(_ceil_to(t_cmd + duration, bus_cycle_s) + dwell, bus_cycle_s)
    finish = (ends[-1] + dwells[-1]) if durations else start_delay_s
    return starts, ends, finish


def plan(axes: list[str], initial: np.ndarray, moves: list[Move], *, start_delay_s: float,
         bus_cycle_s: float, sample_s: float, min_duration_s: float = 0.0, origin: str = "study",
         trajectories=None, max_samples: int | None = None) -> Reference:
    """Run the command sequence and the drives' interpolators; sample at ``sample_s``.

    Returns the reference for the whole run, from t = 0 to the last move's end plus its dwell,
    at least ``min_duration_s`` (rounded up to whole samples). ``trajectories`` (from
    :func:`interpolate` for the same moves) skips the ruckig calls. ``max_samples``: the run is
    rejected (naming the field that makes it long) before anything is allocated when it needs more.
    Each move is sampled over its own span only, so the cost is linear in the number of moves.
    """
    n = len(axes)
    if trajectories is None:
        trajectories = interpolate(axes, initial, moves, origin)
    starts, ends, finish = schedule([t.duration for _, t in trajectories], [m.dwell_s for m in moves],
                                    start_delay_s, bus_cycle_s)
    total = max(finish, min_duration_s, sample_s)
    n_samples = int(math.ceil(total / sample_s - 1e-9))
    if max_samples is not None and n_samples > max_samples:
        longest = max(range(len(moves)), key=lambda m: ends[m] - starts[m] + moves[m].dwell_s, default=None)
        if min_duration_s >= finish or longest is None:
            field = "simulation.min_duration_s"
        elif moves[longest].dwell_s > ends[longest] - starts[longest]:
            field = f"moves[{longest}].dwell_s"
        else:
            field = f"moves[{longest}]"
        raise InputError(origin, field, f"the run would last {total:.6g} s = {n_samples} controller cycles of "
                         f"{sample_s * 1e6:g} us; allowed: at most {max_samples} cycles "
                         f"({max_samples * sample_s:.6g} s) for this study (the memory limit of one run, "
                         "docs/study-format.md)")
    t = np.arange(n_samples) * sample_s
    pos = np.tile(np.asarray(initial, dtype=float), (n_samples, 1))
    vel = np.zeros((n_samples, n))
    acc = np.zeros((n_samples, n))
    target = pos.copy()
    move_index = np.full(n_samples, -1, dtype=int)
    # a move is sampled from its start to the next move's start; its end state holds after that
    # (an axis a move leaves alone holds its last target at rest: filled once per gap, at the end)
    firsts = [int(np.searchsorted(t, t0 - 1e-12)) for t0 in starts] + [n_samples]
    held_from = np.zeros(n, dtype=int)            # first sample of each axis' current hold
    held = np.asarray(initial, dtype=float).copy()
    for m_idx, (t0, (dofs, traj)) in enumerate(zip(starts, trajectories)):
        first, last = firsts[m_idx], firsts[m_idx + 1]
        move_index[first:last] = m_idx
        for d, k in enumerate(dofs):
            end = traj.final(d)
            pos[held_from[k]:first, k] = target[held_from[k]:first, k] = held[k]
            p, v, a = traj.sample(d, t[first:last] - t0)
            pos[first:last, k], vel[first:last, k], acc[first:last, k] = p, v, a
            target[first:last, k] = end
            held_from[k], held[k] = last, end
    for k in range(n):
        pos[held_from[k]:, k] = target[held_from[k]:, k] = held[k]
    tracking = (t >= (starts[0] if starts else math.inf)).astype(float)
    return Reference(t, pos, vel, acc, tracking, target, move_index, tuple(starts), tuple(ends), n_samples * sample_s)
