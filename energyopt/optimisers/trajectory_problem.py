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
from ruckig import Result, Trajectory

from ..motion.interpolator import ruckig_trajectory
from ..motion.limits import ACCELERATION_SHARE, TORQUE_SHARE, VELOCITY_SHARE, ruckig_input

from ..errors import ArgumentError, InputError, SolverError
from ..model.losses import CASADI, drive_dc_power, motor_current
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
    result, trajectory = ruckig_trajectory(ruckig_input(start, target, v, a, j), n)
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


@dataclass
class _Problem:
    """The optimal-control problem of one move while it is built: the Opti instance, its variables and the
    expressions the objective, the warm start and the read-back use."""

    opti: ca.Opti
    axes: tuple[str, ...]
    intervals: int
    h: ca.MX
    T: ca.MX
    Q: ca.MX
    V: ca.MX
    A: ca.MX
    J: ca.MX
    energy: ca.MX = None
    supply_current: ca.MX = None


def _variables(opti: ca.Opti, m: int, intervals: int, shortest: float, duration_s: float, q0, q1) -> tuple:
    """Step lengths, states and jerks, rest to rest from q0 to q1, the duration T within [shortest, duration_s]."""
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
    return h, T, Q, V, A, J


def _advance(q, v, a, j, dt):
    """The triple integrator over dt with constant jerk j (exact)."""
    return (q + dt * (v + dt * (a / 2.0 + dt * j / 6.0)), v + dt * (a + dt * j / 2.0), a + dt * j)


def _motion(p: _Problem, m: int) -> tuple:
    """The exact integration between nodes (linear constraints) and the states at the interval midpoints."""
    H = ca.repmat(p.h, m, 1)
    q_next, v_next, a_next = _advance(p.Q[:, :-1], p.V[:, :-1], p.A[:, :-1], p.J, H)
    p.opti.subject_to(p.Q[:, 1:] == q_next)
    p.opti.subject_to(p.V[:, 1:] == v_next)
    p.opti.subject_to(p.A[:, 1:] == a_next)
    return _advance(p.Q[:, :-1], p.V[:, :-1], p.A[:, :-1], p.J, H / 2.0)


def _link_energy(p: _Problem, study, load, hold_load, link, duration_s: float):
    """The cycle energy of the move's DC links (module docstring: diode links credit braking within the
    capacitor's storable energy, ideal and regenerative ones at their credit)."""
    def simpson(P):
        """Per-interval integrals (1, N) of a quantity at the nodes and midpoints (1, 2N+1): (P_k + 4 P_mid + P_k+1) h / 6."""
        return p.h * (P[:, :p.intervals] + 4.0 * P[:, p.intervals + 1:] + P[:, 1:p.intervals + 1]) / 6.0

    energy = 0
    for b, bus in enumerate(study.buses):
        P = load[b, :]
        hold = (duration_s - p.T) * hold_load[b]
        if bus.supply.type == "diode":
            # the capacitor takes the braking energy and gives it back before the rectifier conducts (the
            # cycle energy counts what is left in it): braking is credited in full while it fits between
            # the nominal voltage and the chopper's threshold, which the move must respect (the braking
            # energy summed interval by interval, a chain of short constraints)
            energy = energy + ca.sum2(simpson(P)) + hold
            braked = p.opti.variable(1, p.intervals + 1)
            p.opti.subject_to(braked[0] == 0.0)
            p.opti.subject_to(braked[1:] == braked[:-1] + simpson(_smooth_positive(-P)))
            p.opti.subject_to(braked[-1] <= BRAKING_SHARE * storable_energy_j(bus))
        else:                       # ideal: everything returns; regenerative: at its efficiency
            credit = link[b][0]
            energy = energy + ca.sum2(simpson(credit * P + (1.0 - credit) * _smooth_positive(P))) \
                + (duration_s - p.T) * (credit * hold_load[b] + (1.0 - credit) * max(hold_load[b], 0.0))
    return energy


def _limits(p: _Problem, study, columns, mid, current, torque, voltage2, params: dict, link) -> None:
    """The axes' range and v/a/j limits (at their shares) and the drives' torque, current and voltage limits."""
    q_mid, v_mid, _ = mid
    for k, axis in enumerate(study.axes[c] for c in columns):
        lo, hi = study.mechanics.lower_limits[columns[k]], study.mechanics.upper_limits[columns[k]]
        p.opti.subject_to(p.opti.bounded(lo, ca.horzcat(p.Q[k, :], q_mid[k, :]), hi))
        p.opti.subject_to(p.opti.bounded(-VELOCITY_SHARE * axis.max_velocity, ca.horzcat(p.V[k, :], v_mid[k, :]),
                                         VELOCITY_SHARE * axis.max_velocity))
        p.opti.subject_to(p.opti.bounded(-ACCELERATION_SHARE * axis.max_acceleration, p.A[k, :],
                                         ACCELERATION_SHARE * axis.max_acceleration))
        p.opti.subject_to(p.opti.bounded(-axis.max_jerk, p.J[k, :], axis.max_jerk))
    for k, axis in enumerate(study.axes):
        dt_ = axis.drivetrain
        p.opti.subject_to(p.opti.bounded(-TORQUE_SHARE * dt_.torque_limit_nm, torque[k, :],
                                         TORQUE_SHARE * dt_.torque_limit_nm))
        p.opti.subject_to(p.opti.bounded(-TORQUE_SHARE * dt_.current_limit_a, current[k, :],
                                         TORQUE_SHARE * dt_.current_limit_a))
        u_max = float(params["voltage_limit_per_volt"][k]) * link[_bus_of(study, axis.name)][1]
        p.opti.subject_to(voltage2[k, :] <= (VOLTAGE_SHARE * u_max) ** 2)


def _build(study, move_index: int, start: np.ndarray, duration_s: float, params: dict, interval_s: float,
           columns: list[int], shortest: float) -> _Problem:
    """The move's problem (module docstring): variables, motion, the DC power at every node and midpoint,
    the energy and every limit."""
    from ..model.bus import regeneration_credit_and_voltage

    move, names = study.moves[move_index], study.axis_names
    m, n = len(columns), len(names)
    q0, q1 = start[columns], np.array([move.targets[names[k]] for k in columns])
    link = [regeneration_credit_and_voltage(study.buses, bus.axes[0]) for bus in study.buses]
    power = _power_function(study, params, [u for _, u in link])
    intervals = max(int(math.ceil(duration_s / interval_s - 1e-9)), 10)
    opti = ca.Opti()
    p = _Problem(opti, tuple(names[k] for k in columns), intervals,
                 *_variables(opti, m, intervals, shortest, duration_s, q0, q1))
    mid = _motion(p, m)
    # every axis at every evaluation point (nodes, then midpoints); the held axes stand at start
    select = np.zeros((n, m))
    select[columns, range(m)] = 1.0
    keep = np.ones(n)
    keep[columns] = 0.0
    S = ca.DM(select)
    held = ca.DM(np.tile((keep * start).reshape(-1, 1), (1, 2 * intervals + 1)))
    q_all = held + ca.mtimes(S, ca.horzcat(p.Q, mid[0]))
    v_all = ca.mtimes(S, ca.horzcat(p.V, mid[1]))
    a_all = ca.mtimes(S, ca.horzcat(p.A, mid[2]))
    load, current, torque, voltage2 = power.map(2 * intervals + 1)(q_all, v_all, a_all)
    end = start.copy()
    end[columns] = q1
    hold_load = np.array(power(end, np.zeros(n), np.zeros(n))[0]).ravel()     # per link, holding the target [W]
    p.energy = _link_energy(p, study, load, hold_load, link, duration_s)
    _limits(p, study, columns, mid, current, torque, voltage2, params, link)
    p.supply_current = sum(load[b, :] * (1.0 / link[b][1]) for b in range(len(study.buses)))   # [A] per point
    return p


def _warm_start(p: _Problem, warm_start: Trajectory, shortest: float, duration_s: float) -> tuple[float, float]:
    """The drive's own profile of the move, time-scaled into [shortest, duration_s], as the initial guess;
    returns its energy [J] and peak supply current [A] in the problem's terms."""
    T0 = min(max(warm_start.duration, shortest), duration_s)
    scale = warm_start.duration / T0
    t_nodes = np.linspace(0.0, T0, p.intervals + 1)
    state = np.array([warm_start.at_time(min(t * scale, warm_start.duration))[:3] for t in t_nodes])  # (N+1, 3, m)
    guess = {p.Q: state[:, 0, :].T, p.V: state[:, 1, :].T * scale, p.A: state[:, 2, :].T * scale ** 2}
    guess[p.J] = np.diff(guess[p.A], axis=1) / (T0 / p.intervals)
    guess[p.h] = np.full((1, p.intervals), T0 / p.intervals)
    for var, value in guess.items():
        p.opti.set_initial(var, value)
    warm = ca.Function("warm", list(guess), [p.energy, ca.mmax(p.supply_current)],
                       {"allow_free": True})(*guess.values())
    return float(warm[0]), float(warm[1])


def _objective(p: _Problem, objective: str, weight: float, warm_energy: float, warm_peak: float):
    """Energy, peak supply current (with a thousandth of the energy against ties) or weighted, each normalised by
    the warm start's value; returns the peak variable (None for energy)."""
    e0, i0 = max(abs(warm_energy), 1.0), max(abs(warm_peak), 1e-3)
    if objective == "energy":
        p.opti.minimize(p.energy / e0)
        return
    if objective not in ("peak-current", "weighted"):
        raise ArgumentError("objective", f"is {objective!r}; allowed: energy, peak-current, weighted")
    peak = p.opti.variable()                          # the peak as the bound of every point's current
    p.opti.subject_to(peak >= p.supply_current)
    p.opti.set_initial(peak, warm_peak)
    p.opti.minimize(peak / i0 + 1e-3 * p.energy / e0 if objective == "peak-current"
                    else p.energy / e0 + weight * peak / i0)


def _solve(p: _Problem, study, move_index: int, duration_s: float, shortest: float):
    """ipopt on the problem (expanded to SX: a third of the time); the solution's value function and stats.
    Infeasible: the study's time is too short (InputError naming the move); not converged: SolverError."""
    p.opti.solver("ipopt", {"expand": True, "print_time": False,
                            "ipopt.print_level": int(os.environ.get("ENERGYOPT_IPOPT_PRINT", "0")),
                            "ipopt.sb": "yes", "ipopt.max_iter": MAX_ITERATIONS, "ipopt.tol": 1e-8})
    try:
        solution = p.opti.solve()
        return solution.value, solution.stats()
    except RuntimeError:
        stats = p.opti.stats()
        status = stats.get("return_status", "failed")
        if "Infeasible" in status:
            raise InputError(str(study.path), f"moves[{move_index}]", f"has no trajectory within the drives' torque, "
                             f"current and voltage limits in {duration_s:.4f} s (ipopt: {status}); allowed: a longer "
                             f"duration (the shortest within the axes' v/a/j limits is {shortest:.4f} s; the drives' "
                             "limits may need more)") from None
        raise SolverError("trajectory", move_index, "ipopt", f"{status} after {stats.get('iter_count', 0)} "
                          "iterations", "the move keeps the drive's own profile; try a longer budget "
                          "({{max_cycle_time_s}}) or fewer moves ({{moves}})") from None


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
    Raises InputError for a duration no trajectory can meet, naming the shortest feasible one; SolverError when
    ipopt does not converge. Steps: build, warm start, objective, solve, read back."""
    move, names = study.moves[move_index], study.axis_names
    columns = [names.index(a) for a in move.targets]
    q0, q1 = start[columns], np.array([move.targets[names[k]] for k in columns])
    shortest = shortest_duration(q0, q1, [study.axes[k] for k in columns])
    if duration_s < shortest - 1e-9:
        raise InputError(str(study.path), f"moves[{move_index}]", f"has {duration_s:.4f} s for its trajectory; "
                         f"allowed: at least {shortest:.4f} s, the shortest motion within the axes' limits")
    p = _build(study, move_index, start, duration_s, params, interval_s, columns, shortest)
    if warm_start is None:
        warm_start = ruckig_rest_to_rest(q0, q1, *(np.array([getattr(move, f"max_{kind}")[names[k]] for k in columns])
                                                   for kind in ("velocity", "acceleration", "jerk")))
    warm_energy, warm_peak = _warm_start(p, warm_start, shortest, duration_s)
    _objective(p, objective, weight, warm_energy, warm_peak)
    clock = time.perf_counter()
    values, stats = _solve(p, study, move_index, duration_s, shortest)
    solve_s = time.perf_counter() - clock
    m = len(columns)
    position, velocity, acceleration = (np.atleast_2d(values(X)).reshape(m, -1).T for X in (p.Q, p.V, p.A))
    jerk = np.atleast_2d(values(p.J)).reshape(m, -1).T
    return TrajectorySolution(p.axes, np.linspace(0.0, float(values(p.T)), p.intervals + 1), position, velocity,
                              acceleration, jerk, duration_s, float(values(p.energy)), warm_energy,
                              float(np.max(values(p.supply_current))), str(stats["return_status"]),
                              int(stats["iter_count"]), solve_s)
