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
- ``uniform``: the time-optimal s(t) stretched in time to ``duration_s`` (a practitioner's override).

The result is a :class:`energyopt.setpoints.Stream` of joint setpoints per bus cycle, which the drives
follow with their cubic fine interpolation like any CSP stream.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InputError
from .setpoints import Stream

TIMINGS = ("time-optimal", "uniform")
#: shares of the limits the time-optimal timing plans with: the jerk smoothing, the drive's fine
#: interpolation and its tracking add a little to the setpoints' velocity and acceleration (measured on the
#: KR10 path of the tests: up to 1 % and 8 % at full limits), and the current loop needs a torque reserve
VELOCITY_SHARE = 0.97
ACCELERATION_SHARE = 0.9
TORQUE_SHARE = 0.9
#: TOPP-RA grid points along the path
GRID_POINTS = 200
MAX_WAYPOINTS = 1000


def path_stream(origin: str, field: str, axis_names: list[str], columns: list[int], start: np.ndarray,
                waypoints: np.ndarray, timing: str, duration_s: float | None, mechanics, axes, bus_cycle_s: float,
                ) -> tuple[Stream, float]:
    """The setpoint stream of a path move and its time-optimal duration [s] (before smoothing).

    ``columns``: the moving axes' indices in the study's axis order; ``start``: every axis' position when
    the move starts (the others are held there); ``waypoints`` (W, len(columns)) [rad]."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    names = [axis_names[k] for k in columns]
    if not np.allclose(waypoints[0], start[columns], atol=1e-6):
        raise InputError(origin, f"{field}.waypoints_rad[0]", f"is {np.round(waypoints[0], 6).tolist()} rad, but the "
                         f"axes {', '.join(names)} are at {np.round(start[columns], 6).tolist()} rad when the move "
                         "starts; allowed: a path that starts where its axes are")
    steps = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    if np.any(steps <= 1e-9):
        raise InputError(origin, f"{field}.waypoints_rad[{int(np.argmin(steps)) + 1}]", "repeats the waypoint before "
                         "it; allowed: distinct consecutive waypoints")
    knots = np.concatenate(([0.0], np.cumsum(steps))) / np.sum(steps)
    path = ta.SplineInterpolator(knots, waypoints)
    selected = [axes[k] for k in columns]
    v_lim = VELOCITY_SHARE * np.array([[-a.max_velocity, a.max_velocity] for a in selected])
    a_lim = ACCELERATION_SHARE * np.array([[-a.max_acceleration, a.max_acceleration] for a in selected])
    tau = np.array([TORQUE_SHARE * abs(a.drivetrain.gearbox.gear_ratio) * a.drivetrain.gearbox.efficiency_forward
                    * a.drivetrain.torque_limit_nm for a in selected])

    def inverse_dynamics(q, qd, qdd):
        full_q, full_v, full_a = start.copy(), np.zeros(len(start)), np.zeros(len(start))
        full_q[columns], full_v[columns], full_a[columns] = q, qd, qdd
        return mechanics.inverse_dynamics(full_q, full_v, full_a)[0][columns]

    constraints = [constraint.JointVelocityConstraint(v_lim), constraint.JointAccelerationConstraint(a_lim),
                   constraint.JointTorqueConstraint(inverse_dynamics, np.column_stack([-tau, tau]), np.zeros(len(columns)))]
    grid = np.linspace(0.0, 1.0, GRID_POINTS + 1)
    try:
        _, sd, _ = algo.TOPPRA(constraints, path, gridpoints=grid).compute_parameterization(0.0, 0.0)[:3]
    except Exception as exc:    # toppra raises for solver failures
        raise InputError(origin, field, f"TOPP-RA cannot time this path ({type(exc).__name__}: {str(exc)[:120]})") from None
    if sd is None or not np.all(np.isfinite(sd)):
        raise InputError(origin, field, "TOPP-RA finds no feasible timing: the torque limits cannot hold the path "
                         "(the drives cannot stand still somewhere on it, or follow it at any speed)")
    # s(t) with constant path acceleration between grid points (TOPP-RA's own model of the timing)
    sd = np.maximum(sd, 0.0)
    ds = np.diff(grid)
    dt = 2.0 * ds / np.maximum(sd[:-1] + sd[1:], 1e-12)
    t_grid = np.concatenate(([0.0], np.cumsum(dt)))
    optimal = float(t_grid[-1])
    stretch = 1.0
    if timing == "uniform":
        if duration_s is None:
            raise InputError(origin, f"{field}.duration_s", "missing; a uniform timing needs the duration [s]")
        if duration_s < optimal:
            raise InputError(origin, f"{field}.duration_s", f"is {duration_s:g} s; allowed: at least the time-optimal "
                             f"{optimal:.4f} s of this path")
        stretch = duration_s / optimal
    samples = int(math.ceil(optimal * stretch / bus_cycle_s)) + 1
    t = np.minimum(np.arange(samples) * bus_cycle_s / stretch, optimal)
    i = np.clip(np.searchsorted(t_grid, t, side="right") - 1, 0, len(dt) - 1)
    tau_in = t - t_grid[i]
    sdd = (sd[i + 1] - sd[i]) / dt[i]
    s_t = np.minimum(grid[i] + sd[i] * tau_in + 0.5 * sdd * tau_in * tau_in, 1.0)
    s_t[-1] = 1.0
    # jerk smoothing: a moving average of s over the acceleration build-up time of the axes' jerk limits
    window = max(int(round(max(a.max_acceleration / a.max_jerk for a in selected) / bus_cycle_s)), 1)
    if window > 1:
        padded = np.concatenate((np.zeros(window - 1), s_t, np.ones(window - 1)))
        s_t = np.convolve(padded, np.ones(window) / window, mode="valid")
    values = path(np.clip(s_t, 0.0, 1.0))
    values[0], values[-1] = waypoints[0], waypoints[-1]
    return Stream(tuple(names), values, bus_cycle_s, "cubic", origin), optimal
