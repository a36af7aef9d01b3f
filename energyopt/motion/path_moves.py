"""Path moves: a fixed geometry through waypoints, timed along it, streamed to the drives in CSP mode.

Geometry: TOPP-RA's cubic spline through the waypoints (``toppra.SplineInterpolator``, not-a-knot ends) over
a path parameter s in [0, 1], the waypoints placed at their normalised cumulative joint-space chord length.

Timing (``timing``):

- ``time-optimal``: TOPP-RA with the axes' velocity and acceleration limits and the drives' torque limits
  through the inverse dynamics of the study's own mechanics (pinocchio, rotor inertia through the gear
  included): |tau_joint| <= TORQUE_SHARE * |N| * eta_forward * tau_motor_max per axis, each limit taken at a
  share (VELOCITY_SHARE, ACCELERATION_SHARE, TORQUE_SHARE) so that the closed loop stays within the full limit. TOPP-RA's profile switches acceleration in steps (infinite jerk), so it is
  smoothed for the drive: s(t), sampled at the bus cycle, is averaged over a window of a_max / j_max (the
  time the axes' jerk limits need to build their acceleration), which bounds the jerk at about a / window,
  keeps the geometry exactly and adds the window to the duration.
- ``uniform``: the time-optimal s(t) stretched in time so that, smoothed, it takes ``duration_s`` (a
  practitioner's override). ``duration_s`` is the streamed length of the move for both timings that take
  one, at least the time-optimal move's (TOPP-RA's time plus the smoothing window).
- ``energy-optimal``: the timing of least DC-side energy in ``duration_s``, a second-order cone program
  solved with clarabel (energy_timing.energy_optimal_sd); where it finishes early it holds the end until
  ``duration_s``. Its torque-rate limits (each axis' torque limit in the same build-up time a_max / j_max)
  keep it smooth enough for the drive, so it is streamed as planned, without the jerk smoothing: the stream
  takes ``duration_s`` and the program's predicted energy is that of the motion the drives are given.

The result is a :class:`energyopt.motion.setpoints.Stream` of joint setpoints per bus cycle, which the drives
follow with their cubic fine interpolation like any CSP stream.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..caches import remember
from ..errors import InputError
from .energy_timing import energy_optimal_sd
from .limits import ACCELERATION_SHARE, TORQUE_SHARE, VELOCITY_SHARE
from .setpoints import Stream

TIMINGS = ("time-optimal", "uniform", "energy-optimal")
#: TOPP-RA grid points along the path
GRID_POINTS = 200
MAX_WAYPOINTS = 1000


def smoothing_samples(axes, bus_cycle_s: float) -> int:
    """Bus cycles of the jerk smoothing window: max(a_max / j_max) of the axes, at least one (no smoothing).
    The smoothed stream is ``smoothing_samples - 1`` bus cycles longer than its timing."""
    return max(int(round(max(a.max_acceleration / a.max_jerk for a in axes) / bus_cycle_s)), 1)


#: planned streams by content (PathPlan.key): a sweep or an optimiser loads the same path move many times
_PLANNED: dict[tuple, Stream] = {}


@dataclass(frozen=True, eq=False)
class PathPlan:
    """What a path move's stream is planned from (the arguments of :func:`path_stream`). Loading a study
    checks the path (it starts where its axes are, its waypoints are distinct) but solves nothing: the
    timing (TOPP-RA, and clarabel for the energy-optimal one) is planned when a run first needs the stream,
    and kept by content, so equal moves of other studies (a sweep's cases, an optimiser's candidates) share it."""

    origin: str
    field: str
    axis_names: tuple[str, ...]
    columns: tuple[int, ...]
    start: np.ndarray
    waypoints: np.ndarray
    timing: str
    duration_s: float | None
    mechanics: Any
    axes: tuple
    bus_cycle_s: float
    credit: float = 0.0
    dc_voltage: float = 540.0

    def __post_init__(self):
        _path(self.origin, self.field, list(self.moving), list(self.columns), self.start, self.waypoints)

    @property
    def moving(self) -> tuple[str, ...]:
        """The names of the axes the path moves, in its waypoints' column order."""
        return tuple(self.axis_names[k] for k in self.columns)

    def key(self) -> tuple:
        """Everything the stream depends on, by value."""
        axes = repr([(a.max_velocity, a.max_acceleration, a.max_jerk, a.drivetrain)
                     for a in (self.axes[k] for k in self.columns)])
        return (self.origin, self.field, self.axis_names, self.columns, self.start.tobytes(), self.waypoints.shape,
                self.waypoints.tobytes(), self.timing, self.duration_s, self.mechanics.fingerprint, axes,
                self.bus_cycle_s, self.credit, self.dc_voltage)

    def stream(self) -> Stream:
        """The planned stream (an :class:`InputError` naming the move's field if it cannot be timed)."""
        key = self.key()
        if key not in _PLANNED:
            stream, _ = path_stream(self.origin, self.field, list(self.axis_names), list(self.columns), self.start,
                                    self.waypoints, self.timing, self.duration_s, self.mechanics, list(self.axes),
                                    self.bus_cycle_s, self.credit, self.dc_voltage)
            remember(_PLANNED, key, stream)
        return _PLANNED[key]


def path_stream(origin: str, field: str, axis_names: list[str], columns: list[int], start: np.ndarray,
                waypoints: np.ndarray, timing: str, duration_s: float | None, mechanics, axes, bus_cycle_s: float,
                credit: float = 0.0, dc_voltage: float = 540.0) -> tuple[Stream, dict]:
    """The setpoint stream of a path move and facts about its timing: ``time_optimal_s`` (before smoothing),
    ``toppra_solve_s``, ``s_grid`` and ``sd`` (the timing s' over s, before smoothing) and, for the
    energy-optimal timing, ``energy_solve_s`` [s of wall time] and ``predicted`` (the program's own energy
    model of its solution, by term [J]; the stream is that solution, unsmoothed, docs/model.md).

    ``columns``: the moving axes' indices in the study's axis order; ``start``: every axis' position when
    the move starts (the others are held there); ``waypoints`` (W, len(columns)) [rad]. Steps: the path,
    TOPP-RA's time-optimal timing, the chosen timing, the sampled and smoothed stream."""
    names = [axis_names[k] for k in columns]
    path = _path(origin, field, names, columns, start, waypoints)
    selected = [axes[k] for k in columns]
    limits = _PathLimits.of(selected)

    def inverse_dynamics(q, qd, qdd):
        full_q, full_v, full_a = start.copy(), np.zeros(len(start)), np.zeros(len(start))
        full_q[columns], full_v[columns], full_a[columns] = q, qd, qdd
        return mechanics.inverse_dynamics(full_q, full_v, full_a)[0][columns]

    grid = np.linspace(0.0, 1.0, GRID_POINTS + 1)
    info = {}
    sd = _toppra_sd(origin, field, path, grid, inverse_dynamics, limits, len(columns), info)
    ds = np.diff(grid)
    dt, t_grid = _times(ds, sd)
    optimal = float(t_grid[-1])
    info["time_optimal_s"] = optimal
    # the jerk smoothing lengthens a stream by its window: duration_s is the streamed length of every timing
    window = 1 if timing == "energy-optimal" else smoothing_samples(selected, bus_cycle_s)
    smoothing_s = (smoothing_samples(selected, bus_cycle_s) - 1) * bus_cycle_s
    stretch = 1.0
    if timing in ("uniform", "energy-optimal"):
        if duration_s is None:
            raise InputError(origin, f"{field}.duration_s", f"missing; a {timing} timing needs the duration [s]")
        if duration_s < optimal + smoothing_s - 1e-9:
            raise InputError(origin, f"{field}.duration_s", f"is {duration_s:g} s; allowed: at least the "
                             f"time-optimal move's {optimal + smoothing_s:.4f} s (TOPP-RA's {optimal:.4f} s and the "
                             f"jerk smoothing's {smoothing_s:.3f} s)")
        stretch = (duration_s - (window - 1) * bus_cycle_s) / optimal
    if timing == "energy-optimal":
        sd = _energy_optimal(origin, field, path, grid, duration_s, inverse_dynamics, selected, limits, credit,
                             sd / stretch, dc_voltage, bus_cycle_s, info)
        dt, t_grid = _times(ds, sd)
        optimal, stretch = float(t_grid[-1]), 1.0
    info["s_grid"], info["sd"] = grid, sd / stretch      # the timing before smoothing: s' over s
    # an energy-optimal timing may finish before duration_s (under gravity, holding still costs copper by the
    # second): the stream then holds its last setpoint, so the move takes duration_s like the other timings
    span = max(duration_s, optimal) if timing == "energy-optimal" else optimal * stretch
    values = _sampled(path, grid, sd, dt, t_grid, optimal, stretch, span, window, bus_cycle_s)
    values[0], values[-1] = waypoints[0], waypoints[-1]
    return Stream(tuple(names), values, bus_cycle_s, "cubic", origin), info


def _energy_optimal(origin: str, field: str, path, grid: np.ndarray, duration_s: float, inverse_dynamics, selected,
                    limits: "_PathLimits", credit: float, start_sd: np.ndarray, dc_voltage: float, bus_cycle_s: float,
                    info: dict) -> np.ndarray:
    """The energy-optimal timing's s' on the grid (energy_timing), its torque rate limited to the axes' build-up
    time, met to the duration (a timing a hair longer than the solver's tolerance is sped up onto it, s' scaled by
    the ratio, so that the stream does not grow by a bus cycle); its predicted energy and solve time in ``info``."""
    clock = time.perf_counter()
    predicted: dict = {}
    build_up_s = smoothing_samples(selected, bus_cycle_s) * bus_cycle_s
    sd = energy_optimal_sd(origin, field, path, grid, duration_s, inverse_dynamics, selected, limits.velocity[:, 1],
                           limits.acceleration[:, 1], limits.torque, credit, start_sd=start_sd,
                           dc_voltage=dc_voltage, report=predicted, torque_rate_max=limits.torque / build_up_s)
    info["predicted"] = predicted
    info["energy_solve_s"] = time.perf_counter() - clock
    overshoot = float(np.sum(2.0 * np.diff(grid) / np.maximum(sd[:-1] + sd[1:], 1e-12))) / duration_s
    return sd * max(1.0, overshoot)


def _path(origin: str, field: str, names: list[str], columns: list[int], start: np.ndarray, waypoints: np.ndarray):
    """The path through the waypoints (a spline over the normalised arc length s in [0, 1]), checked to start
    where its axes are and to have distinct consecutive waypoints."""
    import toppra as ta

    if not np.allclose(waypoints[0], start[columns], atol=1e-6):
        raise InputError(origin, f"{field}.waypoints_rad[0]", f"is {np.round(waypoints[0], 6).tolist()} rad, but the "
                         f"axes {', '.join(names)} are at {np.round(start[columns], 6).tolist()} rad when the move "
                         "starts; allowed: a path that starts where its axes are")
    steps = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    if np.any(steps <= 1e-9):
        raise InputError(origin, f"{field}.waypoints_rad[{int(np.argmin(steps)) + 1}]", "repeats the waypoint before "
                         "it; allowed: distinct consecutive waypoints")
    knots = np.concatenate(([0.0], np.cumsum(steps))) / np.sum(steps)
    return ta.SplineInterpolator(knots, waypoints)


@dataclass(frozen=True)
class _PathLimits:
    """The moving axes' limits at the shares a path timing uses: velocity and acceleration bounds (m, 2) [rad/s,
    rad/s^2] and the joint torque each drive can give (m,) [N m]."""

    velocity: np.ndarray
    acceleration: np.ndarray
    torque: np.ndarray

    @classmethod
    def of(cls, selected) -> "_PathLimits":
        return cls(VELOCITY_SHARE * np.array([[-a.max_velocity, a.max_velocity] for a in selected]),
                   ACCELERATION_SHARE * np.array([[-a.max_acceleration, a.max_acceleration] for a in selected]),
                   np.array([TORQUE_SHARE * abs(a.drivetrain.gearbox.gear_ratio) * a.drivetrain.gearbox.efficiency_forward
                             * a.drivetrain.torque_limit_nm for a in selected]))


def _toppra_sd(origin: str, field: str, path, grid: np.ndarray, inverse_dynamics, limits: _PathLimits, m: int,
               info: dict) -> np.ndarray:
    """TOPP-RA's time-optimal s' over the grid (>= 0), within the velocity, acceleration and torque limits."""
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    constraints = [constraint.JointVelocityConstraint(limits.velocity),
                   constraint.JointAccelerationConstraint(limits.acceleration),
                   constraint.JointTorqueConstraint(inverse_dynamics, np.column_stack([-limits.torque, limits.torque]),
                                                    np.zeros(m))]
    clock = time.perf_counter()
    try:
        _, sd, _ = algo.TOPPRA(constraints, path, gridpoints=grid).compute_parameterization(0.0, 0.0)[:3]
        info["toppra_solve_s"] = time.perf_counter() - clock
    except Exception as exc:    # toppra raises for solver failures
        raise InputError(origin, field, f"TOPP-RA cannot time this path ({type(exc).__name__}: {str(exc)[:120]})") from None
    if sd is None or not np.all(np.isfinite(sd)):
        raise InputError(origin, field, "TOPP-RA finds no feasible timing: the torque limits cannot hold the path "
                         "(the drives cannot stand still somewhere on it, or follow it at any speed)")
    return np.maximum(sd, 0.0)


def _times(ds: np.ndarray, sd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """s(t) with constant path acceleration between grid points (TOPP-RA's own model of the timing): the
    intervals' durations and the grid points' times [s]."""
    dt = 2.0 * ds / np.maximum(sd[:-1] + sd[1:], 1e-12)
    return dt, np.concatenate(([0.0], np.cumsum(dt)))


def _sampled(path, grid, sd, dt, t_grid, optimal: float, stretch: float, span: float, window: int,
             bus_cycle_s: float) -> np.ndarray:
    """The path's positions at every bus cycle of ``span`` [s] along the timing slowed by ``stretch``, smoothed
    by a moving average of s over ``window`` samples (the acceleration build-up of the axes' jerk limits)."""
    samples = int(math.ceil(span / bus_cycle_s)) + 1
    t = np.minimum(np.arange(samples) * bus_cycle_s / stretch, optimal)
    i = np.clip(np.searchsorted(t_grid, t, side="right") - 1, 0, len(dt) - 1)
    tau_in = t - t_grid[i]
    sdd = (sd[i + 1] - sd[i]) / dt[i]
    s_t = np.minimum(grid[i] + sd[i] * tau_in + 0.5 * sdd * tau_in * tau_in, 1.0)
    s_t[-1] = 1.0
    if window > 1:
        padded = np.concatenate((np.zeros(window - 1), s_t, np.ones(window - 1)))
        s_t = np.convolve(padded, np.ones(window) / window, mode="valid")
    return path(np.clip(s_t, 0.0, 1.0))
