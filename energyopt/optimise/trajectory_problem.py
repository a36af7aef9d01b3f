"""Minimum-energy point-to-point trajectories: an optimal-control problem per move (casadi Opti + ipopt).

A positioning move's start and target stay; the route between them and its timing are free inside the
axes' limits. The problem, for the move's axes (the others held where they are):

- states per axis at N + 1 nodes: position q, velocity v, acceleration a; input: the jerk, constant per
  interval (so the motion is smooth enough for a drive: continuous acceleration). The triple integrator
  is integrated exactly (q, v, a polynomial in time), so the dynamics constraints are linear;
- rest to rest: q from the start to the target, v = a = 0 at both ends;
- limits at every node and interval midpoint: the joint range, |v|, |a| (at the shares the path timing
  uses, path_moves.VELOCITY_SHARE / ACCELERATION_SHARE), |jerk| <= j_max, and the drives': |i| and the
  electromagnetic torque at TORQUE_SHARE of their limits, the voltage sqrt(u_q^2 + u_d^2) at
  VOLTAGE_SHARE of what the link's nominal voltage allows (back-EMF included);
- objective: the DC-side energy of the move with the closed loop's own loss model, the functions of
  losses.py (motor_current, drive_dc_power: gear in both power directions, motor and joint friction,
  iron, copper, inverter) on the study's casadi dynamics (symbolic_dynamics.py), summed per DC link with
  the drives' standby, Simpson quadrature over nodes and midpoints. Regeneration: on a diode link the
  capacitor takes the braking energy and returns it before the rectifier conducts, and the cycle energy
  counts what is left in it, so braking counts at its face value, with the move's braking energy held
  below BRAKING_SHARE of what the capacitor stores up to the chopper threshold (storable_energy_j); an
  ideal supply returns all, a regenerative one its efficiency: grid = credit P + (1 - credit) max(P, 0),
  the max smoothed over REGENERATION_SMOOTHING_W.

Approximated: L di/dt is left out of the voltage (its energy is the magnetic energy, returned at rest);
the DC-link voltage is its nominal value; the drive's tracking. The closed loop re-simulates the result
and decides (optimise_trajectory.py).

Warm start: the drive's own ruckig profile of the move, time-scaled onto the duration.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
from ruckig import InputParameter, Result, Trajectory

from ..motion.interpolator import ruckig_trajectory

from ..errors import InputError, SolverError
from ..model.losses import CASADI, drive_dc_power, motor_current
from ..motion.path_moves import ACCELERATION_SHARE, TORQUE_SHARE, VELOCITY_SHARE
from ..motion.setpoints import Stream

#: the optimal-control problem's interval [s] (the jerk is constant over one)
INTERVAL_S = 0.01
#: share of the voltage the link's nominal voltage allows that a trajectory may use
VOLTAGE_SHARE = 0.9
#: width of the smoothed max(P, 0) of a link's power [W]
REGENERATION_SMOOTHING_W = 10.0
#: share of a diode link's storable braking energy a move may use (storable_energy_j)
BRAKING_SHARE = 0.8
#: joint power over which the gear's two power directions blend (losses.gear_input_torque) [W]
GEAR_SMOOTHING_W = 1.0
MAX_ITERATIONS = 300


@dataclass(frozen=True)
class TrajectorySolution:
    """One move's optimum: node times ``t`` (N+1,) [s] of the motion, ``position``, ``velocity``,
    ``acceleration`` (N+1, m) [rad, rad/s, rad/s^2] and ``jerk`` (N, m) [rad/s^3] of the moving ``axes``;
    ``duration_s`` the move's time including the hold after the motion [s]; ``predicted_energy_j`` the
    problem's energy of motion and hold [J] (``warm_start_energy_j`` of its warm start) and
    ``predicted_peak_current_a`` its peak supply current [A]; the solver's account."""

    axes: tuple[str, ...]
    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    duration_s: float
    predicted_energy_j: float
    warm_start_energy_j: float
    predicted_peak_current_a: float
    status: str
    iterations: int
    solve_s: float

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Positions (len(t), m) [rad] of the piecewise-cubic motion at times t [s] from its start."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.t[-1])
        h = self.t[1] - self.t[0]
        k = np.minimum((t / h).astype(int), len(self.jerk) - 1)
        dt = (t - self.t[k])[:, None]
        return self.position[k] + dt * (self.velocity[k] + dt * (self.acceleration[k] / 2.0 + dt * self.jerk[k] / 6.0))

    def stream(self, bus_cycle_s: float) -> Stream:
        """The motion as a CSP setpoint stream (cubic fine interpolation); the drive reaches the last
        setpoint ``latency_s`` after it, so the move takes ``duration_s`` plus two bus cycles."""
        samples = int(round(self.duration_s / bus_cycle_s)) + 1
        values = self.sample(np.arange(samples) * bus_cycle_s)       # (holding the target after the motion)
        values[-1] = self.position[-1]
        return Stream(self.axes, values, bus_cycle_s, "cubic", "trajectory optimiser")


def ruckig_rest_to_rest(start: np.ndarray, target: np.ndarray, v: np.ndarray, a: np.ndarray, j: np.ndarray) -> Trajectory:
    """Synchronised jerk-limited rest-to-rest motion (the drive interpolator's own kind)."""
    n = len(start)
    inp = InputParameter(n)
    inp.current_position, inp.target_position = list(start), list(target)
    inp.current_velocity = inp.current_acceleration = inp.target_velocity = inp.target_acceleration = [0.0] * n
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(v), list(a), list(j)
    result, trajectory = ruckig_trajectory(inp, n)
    if result not in (Result.Working, Result.Finished):
        raise InputError("trajectory", "", "ruckig cannot plan the warm start of this move")
    return trajectory


def shortest_duration(start: np.ndarray, target: np.ndarray, axes) -> float:
    """The shortest rest-to-rest motion within the shares of the axes' limits the problem uses [s]
    (jerk-limited, ruckig): no trajectory of the problem is faster."""
    v = np.array([VELOCITY_SHARE * a.max_velocity for a in axes])
    acc = np.array([ACCELERATION_SHARE * a.max_acceleration for a in axes])
    jerk = np.array([a.max_jerk for a in axes])
    return float(ruckig_rest_to_rest(start, target, v, acc, jerk).duration)


def _power_function(study, params: dict, dc_voltage: list[float]) -> ca.Function:
    """(q, v, a) of every axis -> (DC power per link [W], drives plus standby; current [A], torque [N m],
    voltage^2 [V^2] per axis), from the study's casadi dynamics and losses.py."""
    n = len(study.axes)
    dyn = study.mechanics.symbolic()
    q, v, a = (ca.SX.sym(name, n) for name in ("q", "v", "a"))
    M, bias = dyn.terms(q, v)
    tau = ca.mtimes(M, a) + bias
    p = {k: ca.DM(np.asarray(val, dtype=float)) for k, val in params.items()}
    current, tau_em, w = motor_current(CASADI, tau, v, p, GEAR_SMOOTHING_W)
    axis_voltage = ca.DM(np.array([dc_voltage[_bus_of(study, ax.name)] for ax in study.axes]))
    p_dc, u_q, u_d, _ = drive_dc_power(CASADI, current, w, 0.0, axis_voltage, p)
    load = [sum(p_dc[k] for k, ax in enumerate(study.axes) if ax.name in bus.axes) + bus.supply.standby_power_w
            for bus in study.buses]
    return ca.Function("power", [q, v, a], [ca.vertcat(*load), current, tau_em, u_q * u_q + u_d * u_d])


def storable_energy_j(bus) -> float:
    """Braking energy a link's capacitor takes from its nominal voltage up to where the chopper (or, without
    one, the overvoltage trip) begins [J]."""
    top = bus.chopper.on_voltage_v if bus.chopper else bus.supply.overvoltage_v
    return 0.5 * bus.capacitance_f * max(top ** 2 - bus.supply.nominal_voltage_v ** 2, 0.0)


def _smooth_positive(x):
    return 0.5 * (x + ca.sqrt(x * x + REGENERATION_SMOOTHING_W ** 2))


def _bus_of(study, axis_name: str) -> int:
    for b, bus in enumerate(study.buses):
        if axis_name in bus.axes:
            return b
    raise InputError(str(study.path), "bus", f"axis {axis_name} is on no DC link")


def minimum_energy_trajectory(study, move_index: int, start: np.ndarray, duration_s: float, params: dict,
                              warm_start: Trajectory | None = None, interval_s: float = INTERVAL_S,
                              objective: str = "energy", weight: float = 1.0) -> TrajectorySolution:
    """The minimum-energy motion of ``study.moves[move_index]`` from ``start`` (every axis' position
    [rad]) to its targets within ``duration_s`` [s]: the motion takes T <= duration_s (free) and the axes
    then hold the target until duration_s, both counted. ``params``: simulate.axis_parameters(study);
    ``interval_s``: the problem's interval [s] (the motion's intervals are T / ceil(duration_s / interval_s)).
    ``objective``: "energy", "peak-current" (the peak of the links' summed supply current, estimated as
    P / U_nominal at every node and midpoint, with a thousandth of the energy against ties) or "weighted"
    (E / E0 + weight * I / I0, both normalised by the warm start's values).
    Raises InputError for a duration no trajectory can meet, naming the shortest feasible one."""
    from ..study import regeneration_credit_and_voltage

    move = study.moves[move_index]
    names = study.axis_names
    columns = [names.index(a) for a in move.targets]
    axes = [study.axes[k] for k in columns]
    m, n = len(columns), len(names)
    q0, q1 = start[columns], np.array([move.targets[names[k]] for k in columns])
    field = f"moves[{move_index}]"
    shortest = shortest_duration(q0, q1, axes)
    if duration_s < shortest - 1e-9:
        raise InputError(str(study.path), field, f"has {duration_s:.4f} s for its trajectory; allowed: at least "
                         f"{shortest:.4f} s, the shortest motion within the axes' limits")
    link = [regeneration_credit_and_voltage(study.buses, bus.axes[0]) for bus in study.buses]
    power = _power_function(study, params, [u for _, u in link])
    intervals = max(int(math.ceil(duration_s / interval_s - 1e-9)), 10)
    opti = ca.Opti()
    # the motion's duration T = N h; the rest of duration_s is spent holding. One step length per interval,
    # chained equal: every constraint then involves a few variables only (a single T in all of them makes
    # casadi's constraint Jacobian, with the braking budget's long sum, a hundred times slower)
    h = opti.variable(1, intervals)
    T = intervals * h[0]
    opti.subject_to(h[1:] == h[:-1])
    Q, V, A = (opti.variable(m, intervals + 1) for _ in range(3))
    J = opti.variable(m, intervals)
    opti.subject_to(opti.bounded(shortest, T, duration_s))
    for X, value in ((Q, q0), (V, 0.0), (A, 0.0)):
        opti.subject_to(X[:, 0] == value)
    opti.subject_to(Q[:, -1] == q1)
    opti.subject_to(V[:, -1] == 0.0)
    opti.subject_to(A[:, -1] == 0.0)

    def advance(q, v, a, j, dt):
        return (q + dt * (v + dt * (a / 2.0 + dt * j / 6.0)), v + dt * (a + dt * j / 2.0), a + dt * j)

    H = ca.repmat(h, m, 1)
    q_next, v_next, a_next = advance(Q[:, :-1], V[:, :-1], A[:, :-1], J, H)
    opti.subject_to(Q[:, 1:] == q_next)
    opti.subject_to(V[:, 1:] == v_next)
    opti.subject_to(A[:, 1:] == a_next)
    q_mid, v_mid, a_mid = advance(Q[:, :-1], V[:, :-1], A[:, :-1], J, H / 2.0)
    # every axis at every evaluation point (nodes, then midpoints); the held axes stand at start
    select = np.zeros((n, m))
    select[columns, range(m)] = 1.0
    keep = np.ones(n)
    keep[columns] = 0.0
    S = ca.DM(select)
    held = ca.DM(np.tile((keep * start).reshape(-1, 1), (1, 2 * intervals + 1)))
    q_all = held + ca.mtimes(S, ca.horzcat(Q, q_mid))
    v_all = ca.mtimes(S, ca.horzcat(V, v_mid))
    a_all = ca.mtimes(S, ca.horzcat(A, a_mid))
    load, current, torque, voltage2 = power.map(2 * intervals + 1)(q_all, v_all, a_all)
    end = start.copy()
    end[columns] = q1
    hold_load = np.array(power(end, np.zeros(n), np.zeros(n))[0]).ravel()     # per link, holding the target [W]
    def simpson(P):
        """Per-interval integrals (1, N) of a quantity at the nodes and midpoints (1, 2N+1): (P_k + 4 P_mid + P_k+1) h / 6."""
        return h * (P[:, :intervals] + 4.0 * P[:, intervals + 1:] + P[:, 1:intervals + 1]) / 6.0

    energy = 0
    for b, bus in enumerate(study.buses):
        P = load[b, :]
        hold = (duration_s - T) * hold_load[b]
        if bus.supply.type == "diode":
            # the capacitor takes the braking energy and gives it back before the rectifier conducts (the
            # cycle energy counts what is left in it): braking is credited in full while it fits between
            # the nominal voltage and the chopper's threshold, which the move must respect (the braking
            # energy summed interval by interval, a chain of short constraints)
            energy = energy + ca.sum2(simpson(P)) + hold
            braked = opti.variable(1, intervals + 1)
            opti.subject_to(braked[0] == 0.0)
            opti.subject_to(braked[1:] == braked[:-1] + simpson(_smooth_positive(-P)))
            opti.subject_to(braked[-1] <= BRAKING_SHARE * storable_energy_j(bus))
        else:                       # ideal: everything returns; regenerative: at its efficiency
            credit = link[b][0]
            energy = energy + ca.sum2(simpson(credit * P + (1.0 - credit) * _smooth_positive(P))) \
                + (duration_s - T) * (credit * hold_load[b] + (1.0 - credit) * max(hold_load[b], 0.0))
    for k, axis in enumerate(axes):
        lo, hi = study.mechanics.lower_limits[columns[k]], study.mechanics.upper_limits[columns[k]]
        opti.subject_to(opti.bounded(lo, ca.horzcat(Q[k, :], q_mid[k, :]), hi))
        opti.subject_to(opti.bounded(-VELOCITY_SHARE * axis.max_velocity, ca.horzcat(V[k, :], v_mid[k, :]),
                                     VELOCITY_SHARE * axis.max_velocity))
        opti.subject_to(opti.bounded(-ACCELERATION_SHARE * axis.max_acceleration, A[k, :],
                                     ACCELERATION_SHARE * axis.max_acceleration))
        opti.subject_to(opti.bounded(-axis.max_jerk, J[k, :], axis.max_jerk))
    for k, axis in enumerate(study.axes):
        dt_ = axis.drivetrain
        opti.subject_to(opti.bounded(-TORQUE_SHARE * dt_.torque_limit_nm, torque[k, :], TORQUE_SHARE * dt_.torque_limit_nm))
        opti.subject_to(opti.bounded(-TORQUE_SHARE * dt_.current_limit_a, current[k, :], TORQUE_SHARE * dt_.current_limit_a))
        u_max = float(params["voltage_limit_per_volt"][k]) * link[_bus_of(study, axis.name)][1]
        opti.subject_to(voltage2[k, :] <= (VOLTAGE_SHARE * u_max) ** 2)
    supply_current = sum(load[b, :] * (1.0 / link[b][1]) for b in range(len(study.buses)))   # [A] per point
    # warm start: the drive's own profile of the move, time-scaled into [shortest, duration_s]
    if warm_start is None:
        warm_start = ruckig_rest_to_rest(q0, q1, np.array([move.max_velocity[names[k]] for k in columns]),
                             np.array([move.max_acceleration[names[k]] for k in columns]),
                             np.array([move.max_jerk[names[k]] for k in columns]))
    T0 = min(max(warm_start.duration, shortest), duration_s)
    scale = warm_start.duration / T0
    t_nodes = np.linspace(0.0, T0, intervals + 1)
    state = np.array([warm_start.at_time(min(t * scale, warm_start.duration))[:3] for t in t_nodes])  # (N+1, 3, m)
    guess = {Q: state[:, 0, :].T, V: state[:, 1, :].T * scale, A: state[:, 2, :].T * scale ** 2}
    guess[J] = np.diff(guess[A], axis=1) / (T0 / intervals)
    guess[h] = np.full((1, intervals), T0 / intervals)
    for var, value in guess.items():
        opti.set_initial(var, value)
    warm = ca.Function("warm", list(guess), [energy, ca.mmax(supply_current)], {"allow_free": True})(*guess.values())
    warm_energy, warm_peak = float(warm[0]), float(warm[1])
    e0, i0 = max(abs(warm_energy), 1.0), max(abs(warm_peak), 1e-3)
    if objective == "energy":
        opti.minimize(energy / e0)
    elif objective in ("peak-current", "weighted"):
        peak = opti.variable()                          # the peak as the bound of every point's current
        opti.subject_to(peak >= supply_current)
        opti.set_initial(peak, warm_peak)
        opti.minimize(peak / i0 + 1e-3 * energy / e0 if objective == "peak-current"
                      else energy / e0 + weight * peak / i0)
    else:
        raise InputError("--objective", "", f"is {objective!r}; allowed: energy, peak-current, weighted")
    opti.solver("ipopt", {"expand": True, "print_time": False, "ipopt.print_level": int(os.environ.get("ENERGYOPT_IPOPT_PRINT", "0")),
                          "ipopt.sb": "yes", "ipopt.max_iter": MAX_ITERATIONS, "ipopt.tol": 1e-8})
    clock = time.perf_counter()
    try:
        solution = opti.solve()
        values = solution.value
        stats = solution.stats()
    except RuntimeError:
        stats = opti.stats()
        status = stats.get("return_status", "failed")
        if "Infeasible" in status:
            raise InputError(str(study.path), field, f"has no trajectory within the drives' torque, current and "
                             f"voltage limits in {duration_s:.4f} s (ipopt: {status}); allowed: a longer duration "
                             f"(the shortest within the axes' v/a/j limits is {shortest:.4f} s; the drives' "
                             "limits may need more)") from None
        raise SolverError("trajectory", move_index, "ipopt", f"{status} after {stats.get('iter_count', 0)} "
                          "iterations", "the move keeps the drive's own profile; try a longer budget "
                          "(--max-cycle-time) or fewer moves (--moves)") from None
    solve_s = time.perf_counter() - clock
    position, velocity, acceleration = (np.atleast_2d(values(X)).reshape(m, -1).T for X in (Q, V, A))
    jerk = np.atleast_2d(values(J)).reshape(m, -1).T
    return TrajectorySolution(tuple(names[k] for k in columns), np.linspace(0.0, float(values(T)), intervals + 1),
                              position, velocity, acceleration, jerk, duration_s, float(values(energy)), warm_energy,
                              float(np.max(values(supply_current))),
                              str(stats["return_status"]), int(stats["iter_count"]), solve_s)
