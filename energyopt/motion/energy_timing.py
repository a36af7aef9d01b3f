"""The energy-optimal timing of a path move: the path velocity of least DC-side energy in a given time, a
second-order cone program (Verscheure et al. 2009, with energyopt's loss model as far as it stays convex), solved
with clarabel (:func:`energy_optimal_sd`). A study's ``timing = "energy-optimal"`` path move is planned with it
(path_moves.PathPlan), and so are the path moves ``energyopt optimise --vary timing`` times: it lives here, in the
motion layer, because a study's own motion asks for it when it is planned (docs/architecture.md). Its loss
coefficients are the closed loop's (model/losses.py: one copy of each formula).

The program. Variables: b = s'^2 and d <= sqrt(b) at the grid points, a = s'' per interval, joint torques tau at the
interval midpoints; w = (d_i + d_i+1) / 2 stands for the interval's s', so ds / w is its exact time.
Exact: b' = 2a; tau = m(s) a + cc(s) b + g(s) from the inverse dynamics (the same the time-optimal
timing uses); the limits of velocity (b q'^2 <= v^2), acceleration (|q' a + q'' b| <= a_max) and
torque; time = sum ds / w <= duration. Loss model per axis and interval, with the power direction
known from the sign of q' along the path:

- the motor torque (in joint units, N tau_m) the gear model of docs/model.md asks for, exactly: with
  sigma = sgn q', the gear passes x = sigma tau + c_joint + f_joint |q'| forward at eta_f or back at
  eta_b, and the motor adds its own drag D = N (c_motor + k_hyst) + N^2 (f_motor + k_eddy) |q'|, so
  |N tau_m| = u = max(x / eta_f + D, |x eta_b + D|), three affine pieces (|tau| where the axis stands);
- copper and the inverter's i^2 conduction, (3R + 2 r_cond) i^2 with i = u / (K_T N), as u^2 / w cones;
- the inverter's |i| losses (conduction V0, switching at ``dc_voltage``), h u / w, not convex:
  majorised by (h / 2)(u^2 / (r w) + r / w) with r = u of the current iterate (equal there);
- the motor's shaft work, the gear's work max(x / eta_f, x eta_b) |dq| (convex) plus the drag's D |dq|,
  which holds mechanical work, friction and iron losses, |q'| = |dq/ds| w linear in w;
- regeneration: the interval's net DC energy of all the axes, work plus losses, is credited at
  ``credit`` when it is negative (1: the link returns it, 0: it is lost), max(E, credit E), convex
  and nondecreasing in every term.

Torque-rate limits (``torque_rate_max`` [N m/s] per axis, none when None): |tau_i+1 - tau_i| <= rate *
dt between the two interval midpoints, and from the standing torque before the move and to the one
after it; linear, with dt taken from the current iterate's timing (an approximation: the new timing's
dt differs by what one iteration changes).

- the drives' standby power, P_sb ds / w (it takes braking energy before the link does).

Finishing early: the motion may take less than ``duration_s``; the rest is spent holding the end, at
the power P_end of the end's gravity torque (copper and |i| terms) and standby. Its energy P_end (T - T(b)) is
concave in b (T(b) is convex), so it enters by the convex-concave procedure: linearised around the
current timing (a lower bound of T, so the surrogate majorises the true cost) and solved again,
``iterations`` times from ``start_sd`` (the uniform timing), together with the |i| majoriser. Two by
default: the first majorises at the uniform timing, the second at the first's optimum. The
linearisation is in b itself, the true kinematics, so the solver cannot gain by slack in its time bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..model.losses import derived_parameters, inverter_parameters


def energy_optimal_sd(origin: str, field: str, path, grid: np.ndarray, duration_s: float, inverse_dynamics,
                      selected, v_max: np.ndarray, a_max: np.ndarray, tau_max: np.ndarray, credit: float,
                      start_sd: np.ndarray | None = None, iterations: int = 2, dc_voltage: float = 540.0,
                      report: dict | None = None, torque_rate_max: np.ndarray | None = None) -> np.ndarray:
    """The path velocity s' on the grid that minimises the DC-side energy of the path in ``duration_s`` (the
    module docstring: the program, its loss model, its iterations). ``report``, when given, receives the model's
    energy of the solution by term [J]. Returns s' on the grid (sqrt(b))."""
    import clarabel

    m = len(selected)
    along = _PathSamples.of(path, grid, inverse_dynamics, m)
    losses = _Losses.of(selected, dc_voltage)
    layout = _Layout(len(grid) - 1, m)
    limits = _TimingLimits(duration_s, v_max, a_max, tau_max, torque_rate_max)
    standing = [inverse_dynamics(q, np.zeros(m), np.zeros(m)) for q in path(np.array([0.0, 1.0]))]
    program = _static_program(along, losses, layout, limits, standing)
    hold_power = float(np.sum(losses.copper * standing[1] ** 2 + losses.linear * np.abs(standing[1]))) + losses.standby
    b_ref, tau_ref, u_ref = _warm_start(along, losses, start_sd, duration_s)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-7   # (default 1e-8: digits no timing uses)
    # the program is scaled by hand (torques in units of their limits, energies in J of order one per
    # interval): clarabel's equilibration and iterative refinement only cost time here (measured: 55 ->
    # about 35 interior-point iterations without them, same solution to the tolerance)
    settings.equilibrate_enable = False
    settings.iterative_refinement_enable = False
    b, tau_ref = _iterate(origin, field, along, losses, layout, limits, program, settings, hold_power, credit,
                          tau_max, b_ref, tau_ref, u_ref, duration_s, iterations)
    if report is not None:
        report.update(_modelled_energy(along, losses, tau_ref, b, credit, duration_s, hold_power))
    return np.sqrt(b)


def _iterate(origin, field, along, losses, layout, limits, program, settings, hold_power: float, credit: float,
             tau_max: np.ndarray, b_ref, tau_ref, u_ref, duration_s: float, iterations: int):
    """The convex-concave iterations (module docstring): each solves the program majorised at the last iterate,
    until the timing moves by less than 0.1 % of its largest s'^2; (b, the torques) of the last solved one."""
    import clarabel

    b = None
    for _ in range(max(iterations, 1)):
        q = np.zeros(layout.size)
        q[layout.offsets["z"]:layout.offsets["z"] + layout.n] = 1.0
        if b_ref is not None and hold_power > 0:
            q[layout.offsets["b"]:layout.offsets["b"] + layout.n + 1] += hold_power * _hold_slope(along.ds, b_ref)
        energy = _energy_rows(along, losses, layout, u_ref, tau_max, credit, program.rows.count)
        rhs = program.rate_rhs(along.ds, b_ref, duration_s, limits)
        solution = clarabel.DefaultSolver(*program.matrices(energy, rhs, q), settings).solve()
        if str(solution.status) not in ("Solved", "AlmostSolved"):
            if b is not None:
                break                     # keep the last solved iterate
            raise InputError(origin, field, f"the energy-optimal timing has no solution (clarabel: {solution.status}); "
                             "allowed: a duration the path's limits allow")
        b_new, tau_ref, u_ref = layout.read_back(np.asarray(solution.x), tau_max)
        # converged when the timing moves by less than 0.1 % of its largest s'^2 (far below what the stream,
        # sampled at the bus cycle, resolves)
        converged = b is not None and np.max(np.abs(b_new - b)) <= 1e-3 * max(np.max(b_new), 1e-12)
        b, b_ref = b_new, b_new
        if converged:
            break
    return b, tau_ref


@dataclass(frozen=True)
class _TimingLimits:
    """The energy-optimal timing's bounds: its duration [s] and per axis the velocity, acceleration and joint
    torque limits [rad/s, rad/s^2, N m] and the torque rate [N m/s] (None: no rate limit)."""

    duration_s: float
    v_max: np.ndarray
    a_max: np.ndarray
    tau_max: np.ndarray
    torque_rate_max: np.ndarray | None


@dataclass(frozen=True)
class _PathSamples:
    """The path and its dynamics sampled for the program: per interval its length ds, the derivatives at
    its midpoint dq/ds and d2q/ds2, the inverse dynamics' parts (tau = m a + c b + g), the joint travel, each
    axis' direction (0: it stands) and |q'| per unit of d; dq/ds at the grid points."""

    ds: np.ndarray
    dq_mid: np.ndarray
    ddq_mid: np.ndarray
    dq_grid: np.ndarray
    gravity: np.ndarray
    m_coef: np.ndarray
    c_coef: np.ndarray
    travel: np.ndarray
    direction: np.ndarray
    speed: np.ndarray

    @classmethod
    def of(cls, path, grid: np.ndarray, inverse_dynamics, m: int) -> "_PathSamples":
        mid = 0.5 * (grid[:-1] + grid[1:])
        q_mid, dq_mid, ddq_mid = path(mid), path(mid, 1), path(mid, 2)
        gravity = np.array([inverse_dynamics(q, np.zeros(m), np.zeros(m)) for q in q_mid])
        m_coef = np.array([inverse_dynamics(q, np.zeros(m), d) for q, d in zip(q_mid, dq_mid)]) - gravity
        c_coef = np.array([inverse_dynamics(q, d, dd) for q, d, dd in zip(q_mid, dq_mid, ddq_mid)]) - gravity
        dq_int = np.diff(path(grid), axis=0)                                      # joint travel per interval
        # direction of each axis' motion per interval (0: it stands, its torque is transmitted without loss)
        direction = np.where(np.abs(dq_int) > 1e-9 * np.max(np.abs(dq_int), initial=1e-12), np.sign(dq_int), 0.0)
        # |q'| per unit of d_i and of d_i+1 (|q'| = |dq/ds| w, w = (d_i + d_i+1) / 2)
        return cls(np.diff(grid), dq_mid, ddq_mid, path(grid, 1), gravity, m_coef, c_coef, np.abs(dq_int), direction,
                   np.abs(dq_mid) / 2.0)


@dataclass(frozen=True)
class _Losses:
    """The loss model's coefficients per axis, in joint units: copper and i^2 conduction per u^2, the |i|
    losses per u, the gear's and the motor's friction, the gear's efficiencies; the drives' standby power [W]."""

    copper: np.ndarray
    linear: np.ndarray
    eta_f: np.ndarray
    eta_b: np.ndarray
    joint_c: np.ndarray
    joint_f: np.ndarray
    drag_c: np.ndarray
    drag_f: np.ndarray
    standby: float

    @classmethod
    def of(cls, selected, dc_voltage: float) -> "_Losses":
        """The coefficients of the axes ``selected`` at the DC voltage ``dc_voltage`` [V]; the inverter's from
        model/losses.derived_parameters, the closed loop's own (conduction per I_hat and I_hat^2, switching per
        ampere at the reference voltage)."""
        columns = {name: np.empty(len(selected)) for name in
                   ("copper", "linear", "eta_f", "eta_b", "joint_c", "joint_f", "drag_c", "drag_f")}
        standby = 0.0
        for j, axis in enumerate(selected):
            mo, g, inv = axis.drivetrain.motor, axis.drivetrain.gearbox, axis.drivetrain.inverter
            ratio = abs(g.gear_ratio)
            inverter = {k: float(v) for k, v in derived_parameters(inverter_parameters(inv)).items()}
            # per (N m of motor torque in joint units, u)^2 and per u: i = u / (K_T N); the i^2 conduction is
            # conduction_r I_hat^2 = 2 conduction_r i^2 (inverter_loss)
            columns["copper"][j] = (3.0 * mo.phase_resistance_ohm + 2.0 * inverter["conduction_r"]) / (
                mo.torque_constant_nm_per_a * ratio) ** 2
            columns["joint_c"][j], columns["joint_f"][j] = g.coulomb_friction_nm, g.viscous_friction_nm_s_per_rad
            columns["drag_c"][j] = ratio * (mo.coulomb_friction_nm + mo.iron_hysteresis_coefficient_nm)
            columns["drag_f"][j] = ratio ** 2 * (mo.viscous_friction_nm_s_per_rad + mo.iron_eddy_coefficient_nm_s_per_rad)
            columns["eta_f"][j], columns["eta_b"][j] = g.efficiency_forward, g.efficiency_backward
            # the inverter's losses proportional to |i| (conduction V0, switching at the reference DC voltage):
            # sqrt(2) (conduction_v0 + switching_per_amp (U_dc / U_ref)^Kv) |i|
            switching = inverter["switching_per_amp"] * (dc_voltage / inv.switching_reference_voltage_v) \
                ** inv.switching_voltage_exponent
            columns["linear"][j] = math.sqrt(2.0) * (inverter["conduction_v0"] + switching) / (
                mo.torque_constant_nm_per_a * ratio)
            standby += inv.standby_power_w
        return cls(standby=standby, **columns)

    def motor_torque(self, along: _PathSamples, tau: np.ndarray, dt: np.ndarray) -> np.ndarray:
        """u [N m, joint units] of joint torques tau (n, m) over intervals of duration dt (n,) [s]."""
        q_speed = along.travel / dt[:, None]
        x = tau * along.direction + self.joint_c + self.joint_f * q_speed
        drag = self.drag_c + self.drag_f * q_speed
        return np.where(along.direction != 0, np.maximum(x / self.eta_f + drag, np.abs(x * self.eta_b + drag)),
                        np.abs(tau))


def _interval_times(ds: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Each interval's duration [s] at constant s'' between grid points of s'^2 = b."""
    root = np.sqrt(np.maximum(b, 0.0))
    return 2.0 * ds / np.maximum(root[:-1] + root[1:], 1e-12)


def _modelled_energy(along: _PathSamples, losses: _Losses, tau: np.ndarray, b: np.ndarray, credit: float,
                     duration_s: float, hold_power: float) -> dict:
    """The program's model evaluated exactly at a timing, by term [J]."""
    dt = _interval_times(along.ds, b)
    q_speed = along.travel / dt[:, None]
    u = losses.motor_torque(along, tau, dt)
    x = tau * along.direction + losses.joint_c + losses.joint_f * q_speed
    m = tau.shape[1]
    terms = {"copper_j": losses.copper * u ** 2 * dt[:, None], "inverter_linear_j": losses.linear * u * dt[:, None],
             "shaft_work_j": (np.maximum(x / losses.eta_f, x * losses.eta_b) + losses.drag_c + losses.drag_f * q_speed)
             * along.travel, "standby_j": np.outer(dt, np.full(m, losses.standby / m))}
    per_interval = {k: v.sum(axis=1) for k, v in terms.items()}
    net = sum(per_interval.values())
    out = {k: float(np.sum(v)) for k, v in per_interval.items()}
    out["regeneration_lost_j"] = float(np.sum(np.maximum(net, credit * net) - net))
    out["hold_j"] = max(duration_s - float(np.sum(dt)), 0.0) * hold_power
    out["energy_j"] = float(np.sum(np.maximum(net, credit * net))) + out["hold_j"]
    return out


def _warm_start(along: _PathSamples, losses: _Losses, start_sd: np.ndarray | None, duration_s: float):
    """The starting timing's s'^2 (None without one), joint torques and motor torques, for the first
    iteration's |i| majoriser (without a starting timing: the gravity torques over equal intervals)."""
    if start_sd is None:
        tau_ref = along.gravity.copy()
        return None, tau_ref, losses.motor_torque(along, tau_ref, np.full(len(along.ds), duration_s / len(along.ds)))
    b_ref = np.asarray(start_sd, dtype=float) ** 2
    a_ref = np.diff(b_ref) / (2.0 * along.ds)
    tau_ref = along.m_coef * a_ref[:, None] + along.c_coef * (0.5 * (b_ref[:-1] + b_ref[1:]))[:, None] + along.gravity
    return b_ref, tau_ref, losses.motor_torque(along, tau_ref, _interval_times(along.ds, b_ref))


def _hold_slope(ds: np.ndarray, b_ref: np.ndarray) -> np.ndarray:
    """-dT/db at b_ref (interior grid points; b = 0 at the ends): the end-hold energy's linearisation per W."""
    n = len(ds)
    root = np.sqrt(np.maximum(b_ref, 1e-12))
    pair = (root[:-1] + root[1:]) ** 2
    slope = np.zeros(n + 1)
    slope[:-1] += ds / pair / root[:-1]
    slope[1:] += ds / pair / root[1:]
    slope[[0, n]] = 0.0
    return slope


class _Layout:
    """Where each variable sits in the program's vector x: b, d (n + 1), a, t, z (n), tau, u, e, W (n x m)."""

    def __init__(self, n: int, m: int):
        self.n, self.m, self.offsets, self.size = n, m, {}, 0
        for name, count in (("b", n + 1), ("a", n), ("d", n + 1), ("t", n), ("tau", n * m), ("u", n * m),
                            ("e", n * m), ("W", n * m), ("z", n)):
            self.offsets[name], self.size = self.size, self.size + count

    def var(self, name: str, i: int, j: int | None = None) -> int:
        return self.offsets[name] + (i if j is None else i * self.m + j)

    def read_back(self, x: np.ndarray, tau_max: np.ndarray):
        """From a solution: s'^2 on the grid, the joint and motor torques per interval [N m]."""
        n, m, o = self.n, self.m, self.offsets
        return (np.maximum(x[o["b"]:o["b"] + n + 1], 0.0), x[o["tau"]:o["tau"] + n * m].reshape(n, m) * tau_max,
                x[o["u"]:o["u"] + n * m].reshape(n, m) * tau_max)


class _Rows:
    """Rows of clarabel's s = b - A x, each added with its value sum(coef * x) + constant, numbered from ``start``."""

    def __init__(self, start: int = 0):
        self.start, self.count = start, start
        self.rows, self.cols, self.vals, self.rhs = [], [], [], []

    def add(self, terms: dict, constant: float = 0.0) -> int:
        """Add one row; returns its number."""
        for col, coef in terms.items():
            self.rows.append(self.count)
            self.cols.append(col)
            self.vals.append(-coef)
        self.rhs.append(constant)
        self.count += 1
        return self.count - 1


@dataclass
class _StaticProgram:
    """The rows that do not change between iterations, their cones, and the torque-rate rows whose right-hand
    side follows the iterate's timing (row, axis, midpoint pair or boundary -1/-2, base)."""

    rows: _Rows
    cones: list
    rate_rows: list
    size: int

    def rate_rhs(self, ds: np.ndarray, b_ref: np.ndarray | None, duration_s: float, limits: _TimingLimits) -> list:
        """The right-hand sides with the torque-rate rows at rate * dt of the current timing (b_ref, or equal
        intervals without one)."""
        rhs = self.rows.rhs
        if self.rate_rows:
            dt_ref = _interval_times(ds, b_ref if b_ref is not None else np.full(len(ds) + 1, (1.0 / duration_s) ** 2))
            for at, j, pair, base in self.rate_rows:
                dt_pair = 0.5 * dt_ref[0] if pair == -1 else 0.5 * dt_ref[-1] if pair == -2 else \
                    0.5 * (dt_ref[pair] + dt_ref[pair + 1])
                rhs[at] = base + limits.torque_rate_max[j] / limits.tau_max[j] * dt_pair
        return rhs

    def matrices(self, energy: _Rows, rhs: list, q: np.ndarray):
        """clarabel's P, q, A, b and cones with this iteration's energy rows appended."""
        import clarabel
        import scipy.sparse as sparse

        rows = self.rows
        A = sparse.csc_matrix((rows.vals + energy.vals, (rows.rows + energy.rows, rows.cols + energy.cols)),
                              shape=(energy.count, self.size))
        cones = self.cones + [clarabel.NonnegativeConeT(energy.count - energy.start)]
        return sparse.csc_matrix((self.size, self.size)), q, A, np.array(rhs + energy.rhs), cones


def _static_program(along: _PathSamples, losses: _Losses, layout: _Layout, limits: _TimingLimits,
                    standing: list) -> _StaticProgram:
    """The equalities (rest to rest, b' = 2a, the dynamics), the inequalities (limits, the loss model's affine
    pieces, the torque rates) and the cones (d^2 <= b, t w >= ds, e w >= u^2) of the program."""
    import clarabel

    rows, cones = _Rows(), []
    _equalities(rows, along, layout, limits.tau_max)
    cones.append(clarabel.ZeroConeT(rows.count))
    start = rows.count
    _limit_rows(rows, along, layout, limits)
    _loss_rows(rows, along, losses, layout, limits)
    rate_rows = _rate_rows(rows, layout, limits, standing) if limits.torque_rate_max is not None else []
    cones.append(clarabel.NonnegativeConeT(rows.count - start))
    _cone_rows(rows, cones, along, layout)
    return _StaticProgram(rows, cones, rate_rows, layout.size)


def _equalities(rows: _Rows, along: _PathSamples, layout: _Layout, tau_max: np.ndarray) -> None:
    """Rest to rest, b' = 2a, and the dynamics (torques in units of the axis' limit: all variables of order one
    for the solver)."""
    var, n = layout.var, layout.n
    rows.add({var("b", 0): 1.0})
    rows.add({var("b", n): 1.0})
    for i in range(n):
        rows.add({var("b", i + 1): 1.0, var("b", i): -1.0, var("a", i): -2.0 * along.ds[i]})
        for j in range(layout.m):
            scale = tau_max[j]
            rows.add({var("tau", i, j): 1.0, var("a", i): -along.m_coef[i, j] / scale,
                      var("b", i): -0.5 * along.c_coef[i, j] / scale, var("b", i + 1): -0.5 * along.c_coef[i, j] / scale},
                     -along.gravity[i, j] / scale)


def _limit_rows(rows: _Rows, along: _PathSamples, layout: _Layout, limits: _TimingLimits) -> None:
    """b >= 0, d >= 0, the velocity limits at the grid points and the duration (values >= 0)."""
    var, n = layout.var, layout.n
    for i in range(n + 1):
        rows.add({var("b", i): 1.0})
        rows.add({var("d", i): 1.0})
        for j in range(layout.m):
            if along.dq_grid[i, j] ** 2 > 1e-12:
                rows.add({var("b", i): -along.dq_grid[i, j] ** 2}, limits.v_max[j] ** 2)
    rows.add({var("t", i): -1.0 for i in range(n)}, limits.duration_s)


def _loss_rows(rows: _Rows, along: _PathSamples, losses: _Losses, layout: _Layout, limits: _TimingLimits) -> None:
    """Per interval and axis: the acceleration limits, the drive's torque limit on the motor (u <= tau_max /
    eta_f, tau_max being the joint torque it gives forward through the gear), u >= the gear model's three
    affine pieces (|tau| where the axis stands) and W >= the gear's work."""
    var = layout.var
    for i in range(layout.n):
        acc = {var("a", i): along.dq_mid[i], var("b", i): 0.5 * along.ddq_mid[i], var("b", i + 1): 0.5 * along.ddq_mid[i]}
        for j in range(layout.m):
            terms = {k: v[j] for k, v in acc.items()}
            rows.add({k: -v for k, v in terms.items()}, limits.a_max[j])
            rows.add(terms, limits.a_max[j])
            rows.add({var("u", i, j): -1.0}, 1.0 / losses.eta_f[j])
            sigma, scale = along.direction[i, j], limits.tau_max[j]
            if not sigma:                      # standing: u >= |tau|, no work
                rows.add({var("u", i, j): 1.0, var("tau", i, j): -1.0})
                rows.add({var("u", i, j): 1.0, var("tau", i, j): 1.0})
                rows.add({var("W", i, j): 1.0})
                continue
            _gear_rows(rows, layout, losses, along, i, j, sigma, scale)


def _gear_rows(rows: _Rows, layout: _Layout, losses: _Losses, along: _PathSamples, i: int, j: int, sigma: float,
               scale: float) -> None:
    """u >= +-(gain x + D) and W >= gain x |dq| for a moving axis, x and D affine in units of the torque limit."""
    var, speed, travel = layout.var, along.speed[i, j], along.travel[i, j]
    x = ({var("tau", i, j): sigma, var("d", i): losses.joint_f[j] * speed / scale,
          var("d", i + 1): losses.joint_f[j] * speed / scale}, losses.joint_c[j] / scale)
    drag = ({var("d", i): losses.drag_f[j] * speed / scale, var("d", i + 1): losses.drag_f[j] * speed / scale},
            losses.drag_c[j] / scale)
    for gain, sign in ((1.0 / losses.eta_f[j], 1.0), (losses.eta_b[j], 1.0), (losses.eta_b[j], -1.0)):
        terms = {var("u", i, j): 1.0}
        for k, v in x[0].items():
            terms[k] = terms.get(k, 0.0) - sign * gain * v
        for k, v in drag[0].items():
            terms[k] = terms.get(k, 0.0) - sign * v
        rows.add(terms, -sign * (gain * x[1] + drag[1]))
    for gain in (1.0 / losses.eta_f[j], losses.eta_b[j]):                                # [J]
        rows.add({var("W", i, j): 1.0, **{k: -gain * v * travel * scale for k, v in x[0].items()}},
                 -gain * x[1] * travel * scale)


def _rate_rows(rows: _Rows, layout: _Layout, limits: _TimingLimits, standing: list) -> list:
    """Torque-rate rows, value = rate * dt_ref + base -/+ (torque step) >= 0, between neighbouring midpoints and
    from the standing torque at the start and to the one at the end; their right-hand sides are set per
    iteration (:meth:`_StaticProgram.rate_rhs`)."""
    var, n = layout.var, layout.n
    standing = [tau / limits.tau_max for tau in standing]
    out = []
    for j in range(layout.m):
        for i in range(n - 1):
            for sign in (1.0, -1.0):
                out.append((rows.add({var("tau", i + 1, j): -sign, var("tau", i, j): sign}), j, i, 0.0))
        for i, at in ((0, 0), (n - 1, 1)):
            for sign in (1.0, -1.0):
                out.append((rows.add({var("tau", i, j): -sign}), j, -1 - at, sign * standing[at][j]))
    return out


def _cone_rows(rows: _Rows, cones: list, along: _PathSamples, layout: _Layout) -> None:
    """With w_i = (d_i + d_i+1) / 2 and d^2 <= b at the grid points (d = sqrt(b) at the optimum, so that ds / w
    is the exact time 2 ds / (sqrt(b_i) + sqrt(b_i+1)) of an interval with constant s''): d^2 <= b, t w >= ds,
    e w >= u^2, each a second-order cone of three rows."""
    import clarabel

    var = layout.var
    for i in range(layout.n + 1):
        rows.add({var("b", i): 1.0}, 1.0)
        rows.add({var("d", i): 2.0})
        rows.add({var("b", i): 1.0}, -1.0)
        cones.append(clarabel.SecondOrderConeT(3))
    for i in range(layout.n):
        w_plus = {var("d", i): 0.5, var("d", i + 1): 0.5}
        w_minus = {k: -v for k, v in w_plus.items()}
        rows.add({var("t", i): 1.0, **w_plus})
        rows.add({}, 2.0 * math.sqrt(along.ds[i]))
        rows.add({var("t", i): 1.0, **w_minus})
        cones.append(clarabel.SecondOrderConeT(3))
        for j in range(layout.m):
            rows.add({var("e", i, j): 1.0, **w_plus})
            rows.add({var("u", i, j): 2.0})
            rows.add({var("e", i, j): 1.0, **w_minus})
            cones.append(clarabel.SecondOrderConeT(3))


def _energy_rows(along: _PathSamples, losses: _Losses, layout: _Layout, u_ref: np.ndarray, tau_max: np.ndarray,
                 credit: float, start: int) -> _Rows:
    """The interval energies: z_i >= E_i and z_i >= credit E_i, E_i = work + losses, with the |i| losses
    h u / w <= (h / 2)(u^2 / (r w) + r / w) majorised at r = u of the current timing (tight there)."""
    var, rows = layout.var, _Rows(start)
    r = np.maximum(u_ref, 1e-3 * tau_max)
    for i in range(layout.n):
        drag_work = float(np.sum(losses.drag_f * along.speed[i] * along.travel[i]))   # D |dq|: its speed part, per d
        energy = {var("d", i): drag_work, var("d", i + 1): drag_work,
                  var("t", i): 0.5 * float(np.sum(losses.linear * r[i])) + losses.standby}
        for j in range(layout.m):
            energy[var("W", i, j)] = 1.0
            energy[var("e", i, j)] = (losses.copper[j] + 0.5 * losses.linear[j] / r[i, j]) * tau_max[j] ** 2 * along.ds[i]
        constant = float(np.sum(losses.drag_c * along.travel[i]))
        for share in (1.0, credit):
            rows.add({var("z", i): 1.0, **{k: -share * v for k, v in energy.items()}}, -share * constant)
    return rows
