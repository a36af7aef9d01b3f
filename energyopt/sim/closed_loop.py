"""The closed-loop step: cascaded drive control + PMSM + inverter + multibody, as one casadi function.

One call advances all axes by one simulation step (default 1 ms) made of ``substeps``
current-controller cycles. In each cycle the drive samples its sensors, runs the state
machine and the position -> velocity -> current cascade, and holds its voltage (zero-order
hold, as a PWM stage does) while the plant [q, q', i, U_dc] is integrated with an explicit
Runge-Kutta scheme (``simulation.integrator``: classical RK4 by default, or Kutta's third order).
The energy counters are integrated as extra states of the same scheme from the same stage values, so every
power identity (DC = motor input + inverter loss = mechanical + copper + iron + friction +
gear + magnetic + inverter) holds exactly and the books close to round-off; what remains,
∫P_mech - Δ(KE + PE), is the error of the integrator and of the multibody terms' interpolation
over the 1 ms step (see _mechanics; 2e-9 of the consumed energy on the reference study, tested to 1e-6).

The state per axis is a row of the n-by-len(STATE) matrix (columns named in ``STATE``), the
parameters per axis a column of the len(PARAMS)-by-n matrix (rows named in ``PARAMS``); the DC
links have their own state and parameter matrices (``bus.BUS_STATE``, ``bus.BUS_PARAMS``). The
equations are written out in docs/model.md.
"""

from __future__ import annotations


import casadi as ca
import numpy as np

from ..model.losses import (CASADI, DERIVED_PARAMETERS, drag_signs, gear_transmission, inverter_loss, motor_drag_torques,
                     switching_voltage_factor, voltage_limit)
from ..model.bus import BP, BS, BUS_PARAMS, BUS_STATE, supply_flow
from ..model.symbolic_dynamics import SymbolicDynamics
from .compile import compiled, compiled_by_key

# per-axis parameters, in this order (row index of the parameter matrix)
PARAMS = (
    "gear_ratio", "efficiency_forward", "efficiency_backward", "joint_coulomb_nm", "joint_viscous_nm_s",
    "torque_constant", "back_emf", "resistance", "inductance", "pole_pairs",
    "motor_coulomb_nm", "motor_viscous_nm_s", "iron_hysteresis_nm", "iron_eddy_nm_s",
    "current_limit", "torque_limit", "motor_continuous_current", "motor_thermal_tau",
    "inverter_continuous_current", "inverter_overload_tau",
    "igbt_v0", "igbt_r", "diode_v0", "diode_r", "switching_energy_j", "switching_reference_current_a",
    "switching_reference_voltage_v", "switching_voltage_exponent", "switching_frequency_hz",
    "standby_power_w", "max_modulation",
    "kp_current", "ki_current", "kp_velocity", "ki_velocity", "kv_position", "ff_velocity", "ff_inertia",
    "following_error_limit", "overspeed_limit", "overcurrent_limit", "fault_deceleration",
    "lower_limit", "upper_limit", "armature",
) + DERIVED_PARAMETERS
# per-axis state, in this order (column index of the state matrix)
STATE = (
    "q", "v", "i",                                   # joint position/velocity, rms q current
    "vel_integral", "cur_integral",                  # PI integrators [N m], [V]
    "motor_load", "inverter_load",                   # I2t thermal loads (1 = 100 %)
    "drive_state", "fault_code", "ramp_velocity", "hold_position",
    "e_consumed", "e_recovered", "e_mechanical", "e_copper", "e_magnetic", "e_iron", "e_friction",
    "e_gear", "e_inverter",
)
S = {name: k for k, name in enumerate(STATE)}
P = {name: k for k, name in enumerate(PARAMS)}
ENERGY_STATES = STATE[S["e_consumed"]:]
BUS_ENERGY_STATES = BUS_STATE[BS["e_import"]:]
# logged outputs besides the states, per axis: electromagnetic torque, q voltage
OUTPUTS = ("torque_nm", "voltage_q_v")

DISABLED, READY, OPERATIONAL, FAULT = 0.0, 1.0, 2.0, 3.0
#: reference channels per controller cycle: position, velocity, acceleration, start trigger, enable
REF_CHANNELS = 5
STATE_NAMES = {0: "disabled", 1: "ready", 2: "operational", 3: "fault"}
FAULT_CODES = {1: "following_error", 2: "overcurrent", 3: "overload_i2t", 4: "overspeed",
               5: "position_limit", 6: "undervoltage", 7: "overvoltage", 8: "stopped_by_other_axis"}


#: the plant integrator over one controller cycle: (stage coefficients a_ij, weights b_j, nodes c_j)
RK4 = (((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)), (1 / 6, 1 / 3, 1 / 3, 1 / 6), (0.0, 0.5, 0.5, 1.0))
#: Kutta's third-order scheme, three stages: within 5e-8 of RK4 on every energy and 1.5e-5 on peak currents of
#: the shipped studies at three quarters of the cost, but its quadrature of the magnetic energy 3 L i di is an
#: order less exact (docs/model.md); an option for sweeps, not the default
KUTTA3 = (((), (0.5,), (-1.0, 2.0)), (1 / 6, 2 / 3, 1 / 6), (0.0, 0.5, 1.0))
INTEGRATORS = {"rk3": KUTTA3, "rk4": RK4}


def _weighted(weights, values, h):
    """h * sum(w_k * values_k), stages of equal weight added first (RK4: (k1 + k4)/6 + (k2 + k3)/3)."""
    groups: dict[float, list] = {}
    for w_k, value in zip(weights, values):
        if w_k:
            groups.setdefault(w_k, []).append(value)
    return sum((h * w_k) * sum(group[1:], group[0]) for w_k, group in groups.items())


def _pdict(pm):
    return {name: pm[P[name], :].T for name in PARAMS}


def _clamp(x, limit):
    return ca.fmin(ca.fmax(x, -limit), limit)


class StepBuilder:
    """Builds the symbolic step for a reduced robot model with ``n`` axes on ``n_buses`` DC links."""

    def __init__(self, dynamics: SymbolicDynamics, substeps: int, supply_types: tuple[str, ...] = ("ideal",),
                 integrator: str = "rk4"):
        self.dyn = dynamics
        self.n = dynamics.n
        self.substeps = substeps
        self.tableau = INTEGRATORS[integrator]
        self.supply_types = tuple(supply_types)
        self.n_buses = len(self.supply_types)

    @staticmethod
    def _joint_torque(v, i, p):
        """The drive train from winding current to joint: (joint torque, motor speed, motor friction,
        iron drag, gear loss, joint friction), joint side unless named motor."""
        w = p["gear_ratio"] * v
        sign_m, sign_j = drag_signs(CASADI, w, p)
        friction_m, iron = motor_drag_torques(CASADI, w, sign_m, p)
        shaft = p["torque_constant"] * i - friction_m - iron
        transmitted, gear_loss, friction_j = gear_transmission(CASADI, shaft, v, sign_j, p)
        return transmitted - gear_loss - friction_j, w, friction_m, iron, gear_loss, friction_j

    def _axes_rhs(self, z, u_q, dc_voltage, voltage_factor, p, braked, inertia, theta):
        """Drive trains: d/dt [q, v, i], the per-axis power terms, the DC-side power.

        ``braked``: 1 where the holding brake holds the joint (disabled drive): no acceleration.
        ``inertia`` = (M0^-1, M1^-1, b0, b_mid, b1): the multibody terms at the step's start, predicted
        middle and end, interpolated at ``theta`` (0..1 through the step), see :meth:`_mechanics`."""
        n = self.n
        v, i = z[n:2 * n], z[2 * n:3 * n]     # (the position enters through the multibody terms)
        tau_joint, w, friction_m, iron, gear_loss, friction_j = self._joint_torque(v, i, p)
        m_inv0, m_inv1, b0, b_mid, b1 = inertia
        # M^-1 linear in time, the bias quadratic through start, middle and end (Lagrange weights)
        bias = ((1.0 - theta) * (1.0 - 2.0 * theta)) * b0 + (4.0 * theta * (1.0 - theta)) * b_mid \
            + (theta * (2.0 * theta - 1.0)) * b1
        qdd = ca.mtimes((1.0 - theta) * m_inv0 + theta * m_inv1, tau_joint - bias)
        qdd = ca.if_else(braked > 0.5, 0.0, qdd)
        # (constant divisions are products with reciprocals computed once per run: losses.derived_parameters)
        di = (u_q - p["resistance"] * i - p["back_emf"] * w) * p["inverse_inductance"]
        u_d = -(p["pole_pairs"] * p["inductance"]) * (w * i)
        p_motor = 3.0 * u_q * i
        p_inv = inverter_loss(CASADI, i, u_q, u_d, dc_voltage, voltage_factor, p)
        p_dc = p_motor + p_inv
        power = ca.horzcat(
            ca.fmax(p_dc, 0), ca.fmax(-p_dc, 0), tau_joint * v, 3.0 * p["resistance"] * i * i,
            3.0 * p["inductance"] * i * di, iron * w, friction_m * w + friction_j * v, gear_loss * v, p_inv)
        return ca.vertcat(v, qdd, di), power, p_dc

    def _bus_rhs(self, voltage, p_dc, chopper_on, membership, b):
        """DC links: dU/dt and the bus power terms (supply physics in bus.supply_flow)."""
        drawn = ca.mtimes(membership, p_dc)                      # net drive power per bus
        braking = ca.mtimes(membership, ca.fmax(-p_dc, 0))
        motoring = ca.mtimes(membership, ca.fmax(p_dc, 0))
        p_chop = chopper_on * voltage * voltage * b["inverse_chopper_resistance"]
        load = drawn + p_chop + b["standby_power"]
        flows = [supply_flow(CASADI, kind, voltage[j], load[j], {k: v[j] for k, v in b.items()})
                 for j, kind in enumerate(self.supply_types)]
        i_s = ca.vertcat(*[f[0] for f in flows])
        p_grid = ca.vertcat(*[f[1] for f in flows])
        p_link = voltage * i_s
        ideal = ca.DM([1.0 if kind == "ideal" else 0.0 for kind in self.supply_types])
        p_cap = (1.0 - ideal) * (p_link - load)                  # an ideal source holds its voltage
        dv = p_cap * b["inverse_capacitance"] / voltage
        power = ca.horzcat(ca.fmax(p_grid, 0), ca.fmax(-p_grid, 0), p_chop, p_grid - p_link, b["standby_power"], p_cap,
                           ca.fmin(braking, motoring), i_s * i_s)
        return dv, power

    def _mechanics(self) -> ca.Function:
        """The multibody terms of one step (time-scale separation): the mechanics change over
        milliseconds, the winding current over the 125 us controller cycle. M(q)^-1 and the bias b(q, v)
        are evaluated at the step's start and at its end predicted from the start's acceleration
        (q1 = q0 + H v0 + H^2 a0 / 2), the bias also at the predicted middle; inside the step M^-1 is
        interpolated linearly in time and the bias quadratically. The bias carries gravity, the largest
        and fastest-changing term: its quadratic's error is odd about mid-step and cancels in the work
        done over a step (docs/model.md)."""
        n, ns = self.n, self.substeps
        x = ca.SX.sym("x", n, len(STATE))
        pm = ca.SX.sym("p", len(PARAMS), n)
        h = ca.SX.sym("h")
        p = _pdict(pm)
        q0, v0, i0 = x[:, S["q"]], x[:, S["v"]], x[:, S["i"]]
        step_length = ns * h
        M0, b0 = self.dyn.terms(q0, v0, p["armature"])
        m_inv0 = self.dyn.inverse(M0)
        braked = x[:, S["drive_state"]] == DISABLED
        a0 = ca.if_else(braked, 0.0, ca.mtimes(m_inv0, self._joint_torque(v0, i0, p)[0] - b0))
        q1 = q0 + step_length * v0 + 0.5 * step_length * step_length * a0
        M1, b1 = self.dyn.terms(q1, v0 + step_length * a0, p["armature"])
        half = 0.5 * step_length
        b_mid = self.dyn.bias(q0 + half * v0 + 0.5 * half * half * a0, v0 + half * a0)
        outputs = ca.cse([m_inv0, self.dyn.inverse(M1), b0, b_mid, b1])
        return ca.Function("energyopt_mechanics", [x, pm, h], outputs, ["x", "p", "h"],
                           ["m_inv0", "m_inv1", "b0", "b_mid", "b1"])

    def _cycle(self) -> ca.Function:
        """One controller cycle of every drive and DC link: sensors, state machine, cascade, and the
        plant integrated over the cycle with the held voltage. Compiled once and called ``substeps``
        times per step: the unrolled step was ~400 kB of machine code for six axes, run straight
        through once per step, and spent much of its time fetching instructions."""
        n, nb = self.n, self.n_buses
        x = ca.SX.sym("x", n, len(STATE))
        xb = ca.SX.sym("xb", nb, len(BUS_STATE))
        ref = ca.SX.sym("ref", n, REF_CHANNELS)        # this cycle's reference channels
        pm = ca.SX.sym("p", len(PARAMS), n)
        pbm = ca.SX.sym("pb", len(BUS_PARAMS), nb)
        membership = ca.SX.sym("A", nb, n)  # A[b, k] = 1: axis k on bus b
        h = ca.SX.sym("h")                  # controller cycle [s]
        m_inv0, m_inv1 = ca.SX.sym("m_inv0", n, n), ca.SX.sym("m_inv1", n, n)
        b0, b_mid, b1 = ca.SX.sym("b0", n), ca.SX.sym("b_mid", n), ca.SX.sym("b1", n)
        s = ca.SX.sym("s")                  # index of this cycle in the step, 0 .. substeps-1
        p = _pdict(pm)
        b = {name: pbm[BP[name], :].T for name in BUS_PARAMS}
        st = {name: x[:, S[name]] for name in STATE} | {name: xb[:, BS[name]] for name in BUS_STATE}
        st["u_bus"] = st["voltage"]
        u_axes = ca.mtimes(membership.T, st["u_bus"])      # each drive sees its own bus
        q_ref, v_ref, a_ref, track, enable = (ref[:, k] for k in range(REF_CHANNELS))
        # holding torque (used when a drive is enabled with torque pre-control; the joints are braked
        # while disabled, so v = 0 and the bias b0 at the step's start is the gravity torque)
        self._enable_and_chopper(st, enable, b0 / p["gear_ratio"], b)
        following_error, disabled, operational = self._faults(st, track, q_ref, p, b, membership)
        u_q = self._cascade(st, following_error, disabled, operational, v_ref, a_ref, u_axes, p, h)
        z, energy, bus_energy = self._integrate(st, x, xb, u_q, u_axes, disabled, p, b, membership, h, s,
                                                (m_inv0, m_inv1, b0, b_mid, b1))
        qn, vn, i_n, u_bus = z[0:n], z[n:2 * n], z[2 * n:3 * n], z[3 * n:]
        xn = ca.horzcat(qn, vn, i_n, st["vel_integral"], st["cur_integral"], st["motor_load"], st["inverter_load"],
                        st["drive_state"], st["fault_code"], st["ramp_velocity"], st["hold_position"], energy)
        xbn = ca.horzcat(u_bus, st["chopper_state"], ca.fmin(st["min_voltage"], u_bus),
                         ca.fmax(st["max_voltage"], u_bus), bus_energy)
        y = ca.vertcat(p["torque_constant"] * i_n, u_q)
        xn, xbn, y = ca.cse([xn, xbn, y])   # common subexpressions of the RK stages
        return ca.Function("energyopt_cycle", [x, xb, ref, pm, pbm, membership, h, m_inv0, m_inv1, b0, b_mid, b1, s],
                           [xn, xbn, y])

    @staticmethod
    def _enable_and_chopper(st: dict, enable, gravity_shaft, b: dict) -> None:
        """Disabled -> ready on the enable command (power stage on, position held, velocity integrator preset
        with the holding torque: torque pre-control; brake released), ready or operational -> disabled when the
        enable is withdrawn (power stage off, the joint held at rest by its brake); the brake chopper with
        hysteresis and the links' voltage extremes, sampled like the drives."""
        dstate = st["drive_state"]
        enabling = ca.logic_and(dstate == DISABLED, enable > 0.5)
        # enable withdrawn from a healthy drive (a power-saving mode, sim.standby): power stage off, the brake
        # (engaged before, while the drive still held) holds the joint at rest; a faulted drive keeps its reaction
        disabling = ca.logic_and(ca.logic_or(dstate == READY, dstate == OPERATIONAL), enable < 0.5)
        st["hold_position"] = ca.if_else(enabling, st["q"], st["hold_position"])
        st["vel_integral"] = ca.if_else(enabling, gravity_shaft, st["vel_integral"])
        st["drive_state"] = ca.if_else(enabling, READY, ca.if_else(disabling, DISABLED, dstate))
        st["v"] = ca.if_else(disabling, 0.0, st["v"])
        u_bus = st["u_bus"]
        st["chopper_state"] = ca.if_else(u_bus > b["chopper_on"], 1.0, ca.if_else(u_bus < b["chopper_off"], 0.0,
                                                                                  st["chopper_state"]))
        st["min_voltage"], st["max_voltage"] = ca.fmin(st["min_voltage"], u_bus), ca.fmax(st["max_voltage"], u_bus)

    @staticmethod
    def _faults(st: dict, track, q_ref, p: dict, b: dict, membership):
        """The state machine: ready -> operational on the start trigger, any -> fault on an error (the axis'
        own, or a fault elsewhere: code 8), the fault's velocity captured for the error reaction's ramp.
        Returns the following error and whether each drive was disabled and operational before this cycle's
        fault (what the cascade and the brake act on)."""
        q, i, dstate = st["q"], st["i"], st["drive_state"]
        disabled = dstate == DISABLED
        dstate = ca.if_else(ca.logic_and(dstate == READY, track > 0.5), OPERATIONAL, dstate)
        operational = dstate == OPERATIONAL
        target = ca.if_else(operational, q_ref, st["hold_position"])
        following_error = target - q
        u_bus, w = st["u_bus"], p["gear_ratio"] * st["v"]
        under = ca.mtimes(membership.T, ca.if_else(u_bus < b["undervoltage"], 1, 0))
        over = ca.mtimes(membership.T, ca.if_else(u_bus > b["overvoltage"], 1, 0))
        own = ca.if_else(disabled, 0, ca.if_else(ca.fabs(following_error) > p["following_error_limit"], 1,
              ca.if_else(ca.fabs(i) > p["overcurrent_limit"], 2,
              ca.if_else(ca.fmax(st["motor_load"], st["inverter_load"]) > 1.0, 3,
              ca.if_else(ca.fabs(w) > p["overspeed_limit"], 4,
              ca.if_else(ca.logic_or(q < p["lower_limit"], q > p["upper_limit"]), 5,
              ca.if_else(under > 0, 6, ca.if_else(over > 0, 7, 0))))))))
        any_fault = ca.mmax(ca.fmax(own, ca.if_else(dstate == FAULT, 1, 0)))
        entering = ca.logic_and(dstate != FAULT, any_fault > 0)
        st["fault_code"] = ca.if_else(entering, ca.if_else(own > 0, own, 8), st["fault_code"])
        st["ramp_velocity"] = ca.if_else(entering, st["v"], st["ramp_velocity"])
        st["drive_state"] = ca.if_else(entering, FAULT, dstate)
        return following_error, disabled, operational

    @staticmethod
    def _cascade(st: dict, following_error, disabled, operational, v_ref, a_ref, u_axes, p: dict, h):
        """The error reaction's ramp, the position loop (joint side, velocity feed-forward), the velocity PI
        (motor side, acceleration feed-forward, conditional integration), the current PI (q axis, back-EMF
        decoupling, limited by the DC-link voltage) and the I2t monitors. Returns the q voltage."""
        ramp, i = st["ramp_velocity"], st["i"]
        faulted = st["drive_state"] == FAULT
        N = p["gear_ratio"]
        w = N * st["v"]
        ramp_next = ca.sign(ramp) * ca.fmax(ca.fabs(ramp) - p["fault_deceleration"] * h, 0.0)
        v_cmd = ca.if_else(faulted, ramp_next,
                           ca.if_else(operational, p["ff_velocity"] * v_ref, 0.0) + p["kv_position"] * following_error)
        a_ff = ca.if_else(faulted, (ramp_next - ramp) * (1.0 / h), ca.if_else(operational, a_ref, 0.0))
        st["ramp_velocity"] = ramp_next
        e_w = N * v_cmd - w
        vi = st["vel_integral"]
        tau_raw = p["kp_velocity"] * e_w + vi + p["ff_inertia"] * N * a_ff
        tau_cmd = _clamp(tau_raw, p["torque_limit"])
        vel_free = ca.logic_or(ca.fabs(tau_raw) < p["torque_limit"], e_w * tau_raw < 0)
        st["vel_integral"] = ca.if_else(disabled, 0.0, ca.if_else(vel_free, vi + p["ki_velocity"] * h * e_w, vi))
        i_cmd = _clamp(tau_cmd * p["inverse_torque_constant"], p["current_limit"])
        e_i = i_cmd - i
        ci = st["cur_integral"]
        u_raw = p["kp_current"] * e_i + ci + p["back_emf"] * w
        u_d = -(p["pole_pairs"] * p["inductance"]) * (w * i)
        u_max = voltage_limit(CASADI, u_axes, p)
        u_q_max = ca.sqrt(ca.fmax(u_max * u_max - u_d * u_d, 0.0))
        u_q = ca.if_else(disabled, 0.0, _clamp(u_raw, u_q_max))   # power stage off: no voltage
        cur_free = ca.logic_or(ca.fabs(u_raw) < u_q_max, e_i * u_raw < 0)
        st["cur_integral"] = ca.if_else(disabled, 0.0, ca.if_else(cur_free, ci + p["ki_current"] * h * e_i, ci))
        # I2t monitors (first-order thermal models, explicit update)
        mload, iload = st["motor_load"], st["inverter_load"]
        st["motor_load"] = mload + (h * p["inverse_motor_thermal_tau"]) * (
            (i * p["inverse_motor_continuous_current"]) ** 2 - mload)
        st["inverter_load"] = iload + (h * p["inverse_inverter_overload_tau"]) * (
            (i * p["inverse_inverter_continuous_current"]) ** 2 - iload)
        return u_q

    def _integrate(self, st: dict, x, xb, u_q, u_axes, disabled, p: dict, b: dict, membership, h, s, inertia):
        """Plant and DC links over one controller cycle: explicit Runge-Kutta stages (Butcher tableau) with the
        held voltage (the inverter-loss voltage terms use the sampled DC voltage of the cycle); the energy
        counters integrated as quadrature states with the same weights from the same stage values, so the
        books close exactly. Returns [q, v, i, U_dc] and the axes' and links' energy counters at the end."""
        n, ns = self.n, self.substeps
        z = ca.vertcat(x[:, S["q"]], st["v"], x[:, S["i"]], xb[:, BS["voltage"]])
        energy = ca.horzcat(*[x[:, S[name]] for name in ENERGY_STATES])
        bus_energy = ca.horzcat(*[xb[:, BS[name]] for name in BUS_ENERGY_STATES])
        vf = switching_voltage_factor(CASADI, u_axes, p)
        braked = ca.if_else(disabled, 1.0, 0.0)
        chopper = st["chopper_state"]

        def rhs(zz, theta):
            dz, power, p_dc = self._axes_rhs(zz[:3 * n], u_q, u_axes, vf, p, braked, inertia, theta)
            dv, bpower = self._bus_rhs(zz[3 * n:], p_dc, chopper, membership, b)
            return ca.vertcat(dz, dv), power, bpower

        a_rows, weights, nodes = self.tableau
        slopes = []
        for a_row, node in zip(a_rows, nodes):
            zk = z
            for a_kj, (kj, _, _) in zip(a_row, slopes):
                if a_kj:
                    zk = zk + (a_kj * h) * kj
            slopes.append(rhs(zk, (s + node) / ns))
        z = z + _weighted(weights, [k for k, _, _ in slopes], h)
        energy = energy + _weighted(weights, [e for _, e, _ in slopes], h)
        bus_energy = bus_energy + _weighted(weights, [f for _, _, f in slopes], h)
        return z, energy, bus_energy

    def build(self) -> ca.Function:
        """The step: the mechanics once, then ``substeps`` controller cycles (one function, called in turn)."""
        n, ns, nb = self.n, self.substeps, self.n_buses
        x = ca.MX.sym("x", n, len(STATE))
        xb = ca.MX.sym("xb", nb, len(BUS_STATE))
        ref = ca.MX.sym("ref", n, REF_CHANNELS * ns)   # see REF_CHANNELS, substep-minor
        pm = ca.MX.sym("p", len(PARAMS), n)
        pbm = ca.MX.sym("pb", len(BUS_PARAMS), nb)
        membership = ca.MX.sym("A", nb, n)
        h = ca.MX.sym("h")
        mechanics, cycle = self._mechanics(), self._cycle()
        inertia = mechanics(x, pm, h)
        xk, xbk, y = x, xb, None
        for k in range(ns):
            columns = [c * ns + k for c in range(REF_CHANNELS)]
            xk, xbk, y = cycle(xk, xbk, ref[:, columns], pm, pbm, membership, h, *inertia, float(k))
        return ca.Function("energyopt_step", [x, xb, ref, pm, pbm, membership, h], [xk, xbk, y],
                           ["x", "xb", "ref", "p", "pb", "A", "h"], ["x_next", "xb_next", "y"])


def compiled_step(dynamics: SymbolicDynamics, substeps: int, supply_types: tuple[str, ...] = ("ideal",),
                  integrator: str = "rk4", key: str | None = None) -> ca.Function:
    """The closed-loop step as compiled C (see :func:`compiled`; with ``key``, :func:`compiled_by_key`)."""
    def build():
        return StepBuilder(dynamics, substeps, supply_types, integrator).build()
    if key is None:
        return compiled(build())
    return compiled_by_key("energyopt_step", key, build)


def parameter_matrix(values: dict[str, np.ndarray]) -> np.ndarray:
    """Stack per-axis parameter arrays into the PARAMS-by-n matrix the step expects."""
    missing = [name for name in PARAMS if name not in values]
    if missing:
        raise KeyError(f"missing step parameters: {missing}")
    return np.vstack([np.asarray(values[name], dtype=float) for name in PARAMS])

