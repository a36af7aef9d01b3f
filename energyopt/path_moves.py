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
- ``energy-optimal``: the timing of least DC-side energy in ``duration_s``, a second-order cone program
  solved with clarabel (:func:`energy_optimal_sd`); where it finishes early it holds the end until
  ``duration_s``. The same jerk smoothing follows.

The result is a :class:`energyopt.setpoints.Stream` of joint setpoints per bus cycle, which the drives
follow with their cubic fine interpolation like any CSP stream.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .errors import InputError
from .setpoints import Stream

TIMINGS = ("time-optimal", "uniform", "energy-optimal")
#: shares of the limits the time-optimal timing plans with: the jerk smoothing, the drive's fine
#: interpolation and its tracking add a little to the setpoints' velocity and acceleration (measured on the
#: KR10 path of the tests: up to 1 % and 8 % at full limits), and the current loop needs a torque reserve
VELOCITY_SHARE = 0.97
ACCELERATION_SHARE = 0.9
TORQUE_SHARE = 0.9
#: TOPP-RA grid points along the path
GRID_POINTS = 200
MAX_WAYPOINTS = 1000


def smoothing_samples(axes, bus_cycle_s: float) -> int:
    """Bus cycles of the jerk smoothing window: max(a_max / j_max) of the axes, at least one (no smoothing).
    The smoothed stream is ``smoothing_samples - 1`` bus cycles longer than its timing."""
    return max(int(round(max(a.max_acceleration / a.max_jerk for a in axes) / bus_cycle_s)), 1)


def path_stream(origin: str, field: str, axis_names: list[str], columns: list[int], start: np.ndarray,
                waypoints: np.ndarray, timing: str, duration_s: float | None, mechanics, axes, bus_cycle_s: float,
                credit: float = 0.0, dc_voltage: float = 540.0) -> tuple[Stream, dict]:
    """The setpoint stream of a path move and facts about its timing: ``time_optimal_s`` (before smoothing),
    ``toppra_solve_s``, ``s_grid`` and ``sd`` (the timing s' over s, before smoothing) and, for the
    energy-optimal timing, ``energy_solve_s`` [s of wall time] and ``predicted`` (the program's own energy
    model of its solution, by term [J]; it does not see the jerk smoothing, docs/model.md).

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
    info = {}
    clock = time.perf_counter()
    try:
        _, sd, _ = algo.TOPPRA(constraints, path, gridpoints=grid).compute_parameterization(0.0, 0.0)[:3]
        info["toppra_solve_s"] = time.perf_counter() - clock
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
    info["time_optimal_s"] = optimal
    stretch = 1.0
    if timing in ("uniform", "energy-optimal"):
        if duration_s is None:
            raise InputError(origin, f"{field}.duration_s", f"missing; a {timing} timing needs the duration [s]")
        if duration_s < optimal:
            raise InputError(origin, f"{field}.duration_s", f"is {duration_s:g} s; allowed: at least the time-optimal "
                             f"{optimal:.4f} s of this path")
        stretch = duration_s / optimal
    if timing == "energy-optimal":
        clock = time.perf_counter()
        predicted = {}
        sd = energy_optimal_sd(origin, field, path, grid, duration_s, inverse_dynamics, selected, v_lim[:, 1],
                               a_lim[:, 1], tau, credit, start_sd=sd / stretch, dc_voltage=dc_voltage, report=predicted)
        info["predicted"] = predicted
        info["energy_solve_s"] = time.perf_counter() - clock
        # the solver meets the duration to its tolerance: a timing a hair longer is sped up onto it (s' scaled
        # by the ratio), so that the stream does not grow by a bus cycle
        overshoot = float(np.sum(2.0 * ds / np.maximum(sd[:-1] + sd[1:], 1e-12))) / duration_s
        sd = sd * max(1.0, overshoot)
        dt = 2.0 * ds / np.maximum(sd[:-1] + sd[1:], 1e-12)
        t_grid = np.concatenate(([0.0], np.cumsum(dt)))
        optimal, stretch = float(t_grid[-1]), 1.0
    info["s_grid"], info["sd"] = grid, sd / stretch      # the timing before smoothing: s' over s
    # an energy-optimal timing may finish before duration_s (under gravity, holding still costs copper by the
    # second): the stream then holds its last setpoint, so the move takes duration_s like the other timings
    span = max(duration_s, optimal) if timing == "energy-optimal" else optimal * stretch
    samples = int(math.ceil(span / bus_cycle_s)) + 1
    t = np.minimum(np.arange(samples) * bus_cycle_s / stretch, optimal)
    i = np.clip(np.searchsorted(t_grid, t, side="right") - 1, 0, len(dt) - 1)
    tau_in = t - t_grid[i]
    sdd = (sd[i + 1] - sd[i]) / dt[i]
    s_t = np.minimum(grid[i] + sd[i] * tau_in + 0.5 * sdd * tau_in * tau_in, 1.0)
    s_t[-1] = 1.0
    # jerk smoothing: a moving average of s over the acceleration build-up time of the axes' jerk limits
    window = smoothing_samples(selected, bus_cycle_s)
    if window > 1:
        padded = np.concatenate((np.zeros(window - 1), s_t, np.ones(window - 1)))
        s_t = np.convolve(padded, np.ones(window) / window, mode="valid")
    values = path(np.clip(s_t, 0.0, 1.0))
    values[0], values[-1] = waypoints[0], waypoints[-1]
    return Stream(tuple(names), values, bus_cycle_s, "cubic", origin), info


def energy_optimal_sd(origin: str, field: str, path, grid: np.ndarray, duration_s: float, inverse_dynamics,
                      selected, v_max: np.ndarray, a_max: np.ndarray, tau_max: np.ndarray, credit: float,
                      start_sd: np.ndarray | None = None, iterations: int = 2, dc_voltage: float = 540.0,
                      report: dict | None = None) -> np.ndarray:
    """The path velocity s' on the grid that minimises the DC-side energy of the path in ``duration_s``: a
    second-order cone program (Verscheure et al. 2009, extended with energyopt's loss model as far as it
    stays convex), solved with clarabel.

    Variables: b = s'^2 and d <= sqrt(b) at the grid points, a = s'' per interval, joint torques tau at the
    interval midpoints; w = (d_i + d_i+1) / 2 stands for the interval's s', so ds / w is its exact time. Exact: b' = 2a; tau = m(s) a + cc(s) b + g(s) from the inverse dynamics
    (the same the time-optimal timing uses); the limits of velocity (b q'^2 <= v^2), acceleration
    (|q' a + q'' b| <= a_max) and torque; time = sum ds / c <= duration. Loss model per axis:

    - copper and the inverter's i^2 conduction: (3R + 2 r_cond) i^2 with i = tau / (K_T N eta_f) (exact
      while the axis drives the load, an over-estimate while it brakes), as tau^2 / c cones;
    - viscous friction and eddy-current loss, (f_joint + (f_motor + k_eddy) N^2) dq^2 / dt, linear in w;
    - mechanical work through the gear in both power directions, max(w / eta_f, w eta_b) (convex);
    - regeneration: the drives' net work per interval is credited at ``credit`` when it is negative
      (1: the link returns it, 0: it is lost), max(W, credit W), convex and nondecreasing in W.

    - the inverter's |i| losses (conduction V0, switching), h |tau| / w, which is not convex: majorised by
      (h / 2)(tau^2 / (r w) + r / w) with r = |tau| of the current iterate (equal there), see below.

    Left out (they do not depend on the timing): Coulomb friction and hysteresis loss (constant for a given
    path) and standby (constant for a given duration).
    Finishing early: the motion may take less than ``duration_s``; the rest is spent holding the end, at
    the copper power P_end of the end's gravity torque. Its energy P_end (T - T(b)) is concave in b (T(b) is
    convex), so it enters by the convex-concave procedure: linearised around the current timing (a lower
    bound of T, so the surrogate majorises the true cost) and solved again, ``iterations`` times from
    ``start_sd`` (the uniform timing), together with the |i| majoriser: no iteration increases the modelled
    energy (majorise-minimise). Two by default: the first majorises at the uniform timing, the second at
    the first's optimum. More change the modelled energy by less than the model's own approximations: on
    the KR10 path of the tests, six iterations cost 0.15 % more in closed loop than two. The linearisation is in b
    itself, the true kinematics, so the solver cannot gain by slack in its time bounds.
    Returns s' on the grid (sqrt(b))."""
    import clarabel
    import scipy.sparse as sparse

    n, m = len(grid) - 1, len(selected)
    ds = np.diff(grid)
    mid = 0.5 * (grid[:-1] + grid[1:])
    q_mid, dq_mid, ddq_mid = path(mid), path(mid, 1), path(mid, 2)
    dq_grid = path(grid, 1)
    q_grid = path(grid)
    gravity = np.array([inverse_dynamics(q, np.zeros(m), np.zeros(m)) for q in q_mid])
    m_coef = np.array([inverse_dynamics(q, np.zeros(m), d) for q, d in zip(q_mid, dq_mid)]) - gravity
    c_coef = np.array([inverse_dynamics(q, d, dd) for q, d, dd in zip(q_mid, dq_mid, ddq_mid)]) - gravity
    dq_int = np.diff(q_grid, axis=0)                                          # joint travel per interval
    copper, viscous, eta_f, eta_b, linear = (np.empty(m) for _ in range(5))
    for j, axis in enumerate(selected):
        dt_ = axis.drivetrain
        mo, g, inv = dt_.motor, dt_.gearbox, dt_.inverter
        ratio = abs(g.gear_ratio)
        conduction_r = (6.0 / 8.0) * (inv.igbt_slope_resistance_ohm + inv.diode_slope_resistance_ohm)
        copper[j] = (3.0 * mo.phase_resistance_ohm + 2.0 * conduction_r) / (mo.torque_constant_nm_per_a * ratio
                                                                            * g.efficiency_forward) ** 2
        viscous[j] = g.viscous_friction_nm_s_per_rad + (mo.viscous_friction_nm_s_per_rad
                                                        + mo.iron_eddy_coefficient_nm_s_per_rad) * ratio ** 2
        eta_f[j], eta_b[j] = g.efficiency_forward, g.efficiency_backward
        # the inverter's losses proportional to |i| (conduction V0, switching at the reference DC voltage):
        # sqrt(2) (6 (V0_T + V0_D) / (2 pi) + 6 f_sw E_sw / (pi I_ref)) |i|, per N m of joint torque
        switching = (6.0 / math.pi) * inv.switching_frequency_hz * (inv.switching_energy_j + inv.recovery_energy_j) \
            / inv.switching_reference_current_a * (dc_voltage / inv.switching_reference_voltage_v) \
            ** inv.switching_voltage_exponent
        conduction_v0 = (6.0 / (2.0 * math.pi)) * (inv.igbt_threshold_voltage_v + inv.diode_threshold_voltage_v)
        linear[j] = math.sqrt(2.0) * (conduction_v0 + switching) / (mo.torque_constant_nm_per_a * ratio
                                                                     * g.efficiency_forward)
    # variable layout
    offsets = {}
    size = 0
    for name, count in (("b", n + 1), ("a", n), ("d", n + 1), ("t", n), ("tau", n * m), ("e", n * m), ("W", n * m),
                        ("z", n)):
        offsets[name], size = size, size + count

    def var(name, i, j=None):
        return offsets[name] + (i if j is None else i * m + j)

    rows, cols, vals, rhs, cones = [], [], [], [], []
    row = [0]

    def add(terms: dict, constant: float = 0.0):
        """One row of s = b - A x, with the row's value sum(coef * x) + constant."""
        for col, coef in terms.items():
            rows.append(row[0])
            cols.append(col)
            vals.append(-coef)
        rhs.append(constant)
        row[0] += 1

    # equalities: rest to rest, b' = 2a, the dynamics
    start_eq = row[0]
    add({var("b", 0): 1.0})
    add({var("b", n): 1.0})
    for i in range(n):
        add({var("b", i + 1): 1.0, var("b", i): -1.0, var("a", i): -2.0 * ds[i]})
        for j in range(m):   # (torques in units of the axis' limit: all variables of order one for the solver)
            scale = tau_max[j]
            add({var("tau", i, j): 1.0, var("a", i): -m_coef[i, j] / scale, var("b", i): -0.5 * c_coef[i, j] / scale,
                 var("b", i + 1): -0.5 * c_coef[i, j] / scale}, -gravity[i, j] / scale)
    cones.append(clarabel.ZeroConeT(row[0] - start_eq))
    # inequalities (value >= 0)
    start_nn = row[0]
    for i in range(n + 1):
        add({var("b", i): 1.0})
        add({var("d", i): 1.0})
        for j in range(m):
            if dq_grid[i, j] ** 2 > 1e-12:
                add({var("b", i): -dq_grid[i, j] ** 2}, v_max[j] ** 2)
    add({var("t", i): -1.0 for i in range(n)}, duration_s)
    for i in range(n):
        acc = {var("a", i): dq_mid[i], var("b", i): 0.5 * ddq_mid[i], var("b", i + 1): 0.5 * ddq_mid[i]}
        for j in range(m):
            terms = {k: v[j] for k, v in acc.items()}
            add({k: -v for k, v in terms.items()}, a_max[j])
            add(terms, a_max[j])
            add({var("tau", i, j): -1.0}, 1.0)
            add({var("tau", i, j): 1.0}, 1.0)
            work = dq_int[i, j] * tau_max[j]
            add({var("W", i, j): 1.0, var("tau", i, j): -work / eta_f[j]})
            add({var("W", i, j): 1.0, var("tau", i, j): -work * eta_b[j]})
        add({var("z", i): 1.0, **{var("W", i, j): -1.0 for j in range(m)}})
        add({var("z", i): 1.0, **{var("W", i, j): -credit for j in range(m)}})
    cones.append(clarabel.NonnegativeConeT(row[0] - start_nn))
    # cones, with w_i = (d_i + d_i+1) / 2 and d^2 <= b at the grid points (d = sqrt(b) at the optimum, so that
    # ds / w is the exact time 2 ds / (sqrt(b_i) + sqrt(b_i+1)) of an interval with constant s''):
    # d^2 <= b, t w >= ds, e w >= tau^2
    for i in range(n + 1):
        add({var("b", i): 1.0}, 1.0)
        add({var("d", i): 2.0})
        add({var("b", i): 1.0}, -1.0)
        cones.append(clarabel.SecondOrderConeT(3))
    for i in range(n):
        w_plus = {var("d", i): 0.5, var("d", i + 1): 0.5}
        w_minus = {k: -v for k, v in w_plus.items()}
        add({var("t", i): 1.0, **w_plus})
        add({}, 2.0 * math.sqrt(ds[i]))
        add({var("t", i): 1.0, **w_minus})
        cones.append(clarabel.SecondOrderConeT(3))
        for j in range(m):
            add({var("e", i, j): 1.0, **w_plus})
            add({var("tau", i, j): 2.0})
            add({var("e", i, j): 1.0, **w_minus})
            cones.append(clarabel.SecondOrderConeT(3))
    objective = np.zeros(size)
    for i in range(n):
        objective[var("z", i)] = 1.0
        viscous_i = float(np.sum(viscous * dq_int[i] ** 2)) / ds[i]      # times w: f dq^2 / dt
        objective[var("d", i)] += 0.5 * viscous_i
        objective[var("d", i + 1)] += 0.5 * viscous_i
        for j in range(m):
            objective[var("e", i, j)] = copper[j] * tau_max[j] ** 2 * ds[i]
    A = sparse.csc_matrix((vals, (rows, cols)), shape=(row[0], size))
    P = sparse.csc_matrix((size, size))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-7   # (default 1e-8: digits no timing uses)
    hold_power = float(np.sum(copper * inverse_dynamics(path(np.array([1.0]))[0], np.zeros(m),
                                                                 np.zeros(m)) ** 2))
    b_ref = None if start_sd is None else np.asarray(start_sd, dtype=float) ** 2
    if b_ref is not None:   # the torques of the starting timing, for the |i| terms' first majoriser
        a_ref = np.diff(b_ref) / (2.0 * ds)
        tau_ref = m_coef * a_ref[:, None] + c_coef * (0.5 * (b_ref[:-1] + b_ref[1:]))[:, None] + gravity
    else:
        tau_ref = gravity.copy()
    b = None
    for _ in range(max(iterations, 1)):
        q = objective.copy()
        # |tau| / w <= (tau^2 / (r w) + r / w) / 2 with r = |tau| of the current timing (tight there):
        # the |i| losses as a majoriser, refreshed each iteration (e = (tau / tau_max)^2 / w, t = ds / w)
        r = np.maximum(np.abs(tau_ref), 1e-3 * tau_max)
        for i in range(n):
            for j in range(m):
                q[var("e", i, j)] += 0.5 * linear[j] * ds[i] * tau_max[j] ** 2 / r[i, j]
                q[var("t", i)] += 0.5 * linear[j] * r[i, j]
        if b_ref is not None and hold_power > 0:
            # + P_end * (-dT/db) . b: the end-hold energy, linearised (interior grid points; b = 0 at the ends)
            root = np.sqrt(np.maximum(b_ref, 1e-12))
            pair = (root[:-1] + root[1:]) ** 2
            slope = np.zeros(n + 1)
            slope[:-1] += ds / pair / root[:-1]
            slope[1:] += ds / pair / root[1:]
            slope[[0, n]] = 0.0
            q[offsets["b"]:offsets["b"] + n + 1] += hold_power * slope
        solution = clarabel.DefaultSolver(P, q, A, np.array(rhs), cones, settings).solve()
        if str(solution.status) not in ("Solved", "AlmostSolved"):
            if b is not None:
                break                     # keep the last solved iterate
            raise InputError(origin, field, f"the energy-optimal timing has no solution (clarabel: {solution.status}); "
                             "allowed: a duration the path's limits allow")
        x = np.asarray(solution.x)
        b_new = np.maximum(x[offsets["b"]:offsets["b"] + n + 1], 0.0)
        tau_ref = x[offsets["tau"]:offsets["tau"] + n * m].reshape(n, m) * tau_max
        # converged when the timing moves by less than 0.1 % of its largest s'^2 (far below what the stream,
        # sampled at the bus cycle, resolves)
        converged = b is not None and np.max(np.abs(b_new - b)) <= 1e-3 * max(np.max(b_new), 1e-12)
        b, b_ref = b_new, b_new
        if converged:
            break
    if report is not None:     # the model's energy of the solution, every term exact as modelled [J]
        tau = x[offsets["tau"]:offsets["tau"] + n * m].reshape(n, m) * tau_max
        root = np.sqrt(b)
        dt = 2.0 * ds / np.maximum(root[:-1] + root[1:], 1e-12)
        work = tau * dq_int
        motor_work = np.maximum(work / eta_f, work * eta_b).sum(axis=1)
        constant = 0.0
        for j, axis in enumerate(selected):
            dt_ = axis.drivetrain
            travel = float(np.sum(np.abs(dq_int[:, j])))
            constant += (dt_.gearbox.coulomb_friction_nm + abs(dt_.gearbox.gear_ratio) * (
                dt_.motor.coulomb_friction_nm + dt_.motor.iron_hysteresis_coefficient_nm)) * travel
            constant += dt_.inverter.standby_power_w * duration_s
        report.update(
            copper_j=float(np.sum(copper * tau ** 2 * dt[:, None])),
            inverter_linear_j=float(np.sum(linear * np.abs(tau) * dt[:, None])),
            viscous_j=float(np.sum(viscous * dq_int ** 2 / dt[:, None])),
            work_j=float(np.sum(np.maximum(motor_work, credit * motor_work))),
            hold_j=max(duration_s - float(np.sum(dt)), 0.0) * hold_power,
            constant_j=constant)
        report["energy_j"] = sum(report[k] for k in ("copper_j", "inverter_linear_j", "viscous_j", "work_j", "hold_j",
                                                     "constant_j"))
    return np.sqrt(b)
