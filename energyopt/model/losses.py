"""Loss and torque-transmission formulas shared by the closed-loop step and the fast tier.

Each function takes an array namespace ``xp`` (:data:`NUMPY` or :data:`CASADI`) so that the
compiled closed-loop simulator (casadi expressions) and the vectorised screening tier
(numpy arrays) evaluate literally the same equations. All quantities SI; motor side unless
a name says joint.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import casadi as ca
import numpy as np

NUMPY = SimpleNamespace(sqrt=np.sqrt, tanh=np.tanh, fmax=np.maximum, fmin=np.minimum, fabs=np.abs, where=np.where,
                        power=np.power)
CASADI = SimpleNamespace(sqrt=ca.sqrt, tanh=ca.tanh, fmax=ca.fmax, fmin=ca.fmin, fabs=ca.fabs, where=ca.if_else,
                         power=ca.power)

#: current below which the current magnitude is smoothed, sqrt(i^2 + eps^2) [A]
CURRENT_SMOOTHING_A = 1e-3
#: motor speed scale of the friction sign function tanh(w / w_s) [rad/s]
FRICTION_SMOOTHING_RAD_S = 0.5


def smooth_sign(xp, speed, scale=FRICTION_SMOOTHING_RAD_S):
    """tanh(speed / scale): a sign function without the stiction chatter of an explicit integrator."""
    return xp.tanh(speed * (1.0 / scale))


def motor_drag_torques(xp, motor_speed, s, p):
    """Friction and iron-loss drag torques of the motor [N m], both opposing the speed.

    ``s`` is ``smooth_sign(motor_speed)`` (computed once by the caller and shared with the gear).
    Friction: Coulomb + viscous. Iron loss P_fe = k_h |w| + k_e w^2 is written as a drag torque
    k_h sgn(w) + k_e w, so it is supplied by the electromagnetic torque like any other drag.
    """
    friction = p["motor_coulomb_nm"] * s + p["motor_viscous_nm_s"] * motor_speed
    iron = p["iron_hysteresis_nm"] * s + p["iron_eddy_nm_s"] * motor_speed
    return friction, iron


def gear_transmission(xp, shaft_torque, joint_speed, sign, p):
    """Joint-side torques of the gear: (gear input N*tau, gear loss, joint friction) [N m].

    Gear-loss convention: the loss torque is proportional to the transmitted torque,
    (1 - eta_f) |N tau| while the motor drives the load, (1/eta_b - 1) |N tau| while the load
    drives the motor, times sgn(joint speed). At standstill (speed 0) it vanishes, so a
    machine held still receives exactly N * tau (no efficiency is applied to holding torque).
    ``sign`` is the smoothed sgn(joint speed), = sgn(N) * smooth_sign(motor speed).
    """
    ratio = p["gear_ratio"]
    transmitted = ratio * shaft_torque
    motoring = shaft_torque * ratio * joint_speed >= 0
    k = xp.where(motoring, p["gear_loss_forward"], p["gear_loss_backward"])
    gear_loss = k * xp.fabs(transmitted) * sign
    joint_friction = p["joint_coulomb_nm"] * sign + p["joint_viscous_nm_s"] * joint_speed
    return transmitted, gear_loss, joint_friction


def switching_voltage_factor(xp, dc_voltage, p):
    """(U_dc / U_ref)^Kv, the DC-voltage scaling of the switching energies."""
    return xp.power(dc_voltage * p["inverse_reference_voltage"], p["switching_voltage_exponent"])


def drag_signs(xp, motor_speed, p):
    """Smoothed signs of motor and joint speed (one tanh serves both)."""
    s_motor = smooth_sign(xp, motor_speed)
    return s_motor, s_motor * p["gear_sign"]


def gear_input_torque(xp, joint_torque, joint_speed, sign, p, power_smoothing_w: float | None = None):
    """Inverse of :func:`gear_transmission`: the gear input N * tau_shaft [N m, joint side] that
    delivers ``joint_torque`` to the joint at ``joint_speed`` (used by the fast tier).

    With T = N tau and needed = joint_torque + joint friction, gear_transmission gives
    needed = T - k |T| s; the power direction (sign of T * speed) equals the sign of
    needed * speed, so T = needed / (1 - (1 - eta_f) |s|) when motoring and
    needed / (1 + (1/eta_b - 1) |s|) when the load drives the motor.
    ``power_smoothing_w``: blend the two branches over this joint power [W] (tanh) instead of switching,
    for a gradient-based optimiser; the torque differs from the switch only within a few times it.
    """
    needed = joint_torque + p["joint_coulomb_nm"] * sign + p["joint_viscous_nm_s"] * joint_speed
    forward = needed / (1.0 - p["gear_loss_forward"] * xp.fabs(sign))
    backward = needed / (1.0 + p["gear_loss_backward"] * xp.fabs(sign))
    if power_smoothing_w:
        motoring = 0.5 + 0.5 * xp.tanh(needed * joint_speed * (1.0 / power_smoothing_w))
        return motoring * forward + (1.0 - motoring) * backward
    return xp.where(needed * joint_speed >= 0, forward, backward)


def inverter_loss(xp, current, voltage_q, voltage_d, dc_voltage, voltage_factor, p):
    """Power-stage loss of a 2-level three-phase inverter [W], rotation-averaged.

    Standard datasheet method (Graovac & Puerschel, Infineon AN 2009): per device conduction
    V0*I_hat*(1/(2 pi) +- m cos(phi)/8) + r*I_hat^2*(1/8 +- m cos(phi)/(3 pi)), switching
    f_sw*(E_on+E_off+E_rec)*I_hat/(pi*I_ref)*(U_dc/U_ref)^Kv, times 6 devices, plus standby.
    ``voltage_factor`` is :func:`switching_voltage_factor` at ``dc_voltage``.
    ``current`` is the rms phase current (I_hat = sqrt(2) * |i|); m cos(phi) is formed from the
    voltage component along the current, so no division by |u| is needed.
    At standstill the real distribution depends on rotor angle; the rotation average is used.
    """
    i_square = current * current + CURRENT_SMOOTHING_A ** 2
    i_hat = math.sqrt(2.0) * xp.sqrt(i_square)
    # modulation index m = u_hat / (U_dc / 2); m cos(phi) = 2 sqrt(2) (u . i/|i|) / U_dc. The four device terms,
    # collected by power of I_hat and m cos(phi) (coefficients from derived_parameters), need it only as
    #   I_hat m cos(phi) = 4 u i / U_dc   and   I_hat^2 m cos(phi) = 4 sqrt(2) u i |i| / U_dc
    # (|i| cancels: no division per integrator stage; the compiled step forms 1/U_dc once per controller cycle)
    ui_per_volt = (4.0 * voltage_q * current) * (1.0 / dc_voltage)
    conduction = i_hat * p["conduction_v0"] + ui_per_volt * p["conduction_v0_modulation"] \
        + (2.0 * i_square) * p["conduction_r"] + (ui_per_volt * i_hat) * p["conduction_r_modulation"]
    switching = p["switching_per_amp"] * i_hat * voltage_factor
    return conduction + switching + p["standby_power_w"]


def motor_current(xp, joint_torque, joint_speed, p, power_smoothing_w: float | None = None):
    """The drive train backwards, from motion to current: (current [A rms, torque-producing],
    electromagnetic torque [N m], motor speed [rad/s]) that give ``joint_torque`` (the rigid-body torque
    M qdd + b, rotor inertia included) at ``joint_speed``, through :func:`gear_input_torque` (its
    ``power_smoothing_w``) and the motor's drag. Used by the fast tier and the trajectory optimiser: the
    closed loop's equations, inverted."""
    w = p["gear_ratio"] * joint_speed
    s_motor = smooth_sign(xp, w)
    shaft = gear_input_torque(xp, joint_torque, joint_speed, s_motor * p["gear_sign"], p,
                              power_smoothing_w) * (1.0 / p["gear_ratio"])
    friction_m, iron = motor_drag_torques(xp, w, s_motor, p)
    tau_em = shaft + friction_m + iron
    return tau_em * p["inverse_torque_constant"], tau_em, w


def drive_dc_power(xp, current, motor_speed, current_rate, dc_voltage, p):
    """DC-side power of a drive [W] and its parts: (p_dc, u_q [V rms], u_d [V rms], inverter loss [W]) for
    a current, its rate [A/s] and the motor speed, steady-state d/q voltages (as the closed loop's current
    loop settles to them): u_q = R i + L di/dt + K_e w, u_d = -p L w i; p_dc = 3 u_q i + inverter loss."""
    u_q = p["resistance"] * current + p["inductance"] * current_rate + p["back_emf"] * motor_speed
    u_d = -(p["pole_pairs"] * p["inductance"]) * (motor_speed * current)
    p_inv = inverter_loss(xp, current, u_q, u_d, dc_voltage, switching_voltage_factor(xp, dc_voltage, p), p)
    return 3.0 * u_q * current + p_inv, u_q, u_d, p_inv


def voltage_limit(xp, dc_voltage, p):
    """Largest rms phase voltage the inverter can apply: m_max * U_dc / sqrt(6) [V]
    (space-vector modulation: peak phase voltage U_dc / sqrt(3))."""
    return p["voltage_limit_per_volt"] * dc_voltage


#: per-axis values derived from the data once per run, so that no formula divides by a constant in
#: the compiled step's inner loop (a division costs several multiplications there)
DERIVED_PARAMETERS = ("gear_loss_forward", "gear_loss_backward", "gear_sign", "inverse_reference_voltage",
                      "conduction_v0", "conduction_v0_modulation", "conduction_r", "conduction_r_modulation",
                      "switching_per_amp", "voltage_limit_per_volt", "inverse_inductance", "inverse_torque_constant",
                      "inverse_motor_thermal_tau", "inverse_motor_continuous_current", "inverse_inverter_overload_tau",
                      "inverse_inverter_continuous_current")


def inverter_parameters(inv) -> dict[str, float]:
    """An inverter's (model/parameters.Inverter) loss data by the names the loss formulas read: the devices'
    threshold voltages and slope resistances, the switching energy per event (E_on + E_off + E_rec) at its
    reference current and voltage, the voltage exponent, the switching frequency and the standby power."""
    return {"igbt_v0": inv.igbt_threshold_voltage_v, "igbt_r": inv.igbt_slope_resistance_ohm,
            "diode_v0": inv.diode_threshold_voltage_v, "diode_r": inv.diode_slope_resistance_ohm,
            "switching_energy_j": inv.switching_energy_j + inv.recovery_energy_j,
            "switching_reference_current_a": inv.switching_reference_current_a,
            "switching_reference_voltage_v": inv.switching_reference_voltage_v,
            "switching_voltage_exponent": inv.switching_voltage_exponent,
            "switching_frequency_hz": inv.switching_frequency_hz, "standby_power_w": inv.standby_power_w}


def derived_parameters(p: dict) -> dict:
    """The :data:`DERIVED_PARAMETERS` of per-axis parameter arrays ``p`` (numpy), with their meaning:
    gear loss factors (1 - eta_f) and (1/eta_b - 1), sgn(N), 1/U_ref, the inverter's conduction coefficients
    6 (V0_T + V0_D) / (2 pi), 6 (V0_T - V0_D) / 8, 6 (r_T + r_D) / 8, 6 (r_T - r_D) / (3 pi) (of I_hat,
    I_hat m cos phi, I_hat^2, I_hat^2 m cos phi), the switching loss per ampere 6 f_sw E_sw / (pi I_ref),
    m_max / sqrt(6), and reciprocals. Only the keys a caller's ``p`` has the data for are returned."""
    f = {k: np.asarray(v, dtype=float) for k, v in p.items() if not isinstance(v, str)}
    out = {}
    if "efficiency_forward" in f:
        out["gear_loss_forward"] = 1.0 - f["efficiency_forward"]
        out["gear_loss_backward"] = 1.0 / f["efficiency_backward"] - 1.0
    if "gear_ratio" in f:
        out["gear_sign"] = np.where(f["gear_ratio"] >= 0, 1.0, -1.0)
    if "igbt_v0" in f:
        out["conduction_v0"] = (6.0 / (2.0 * math.pi)) * (f["igbt_v0"] + f["diode_v0"])
        out["conduction_v0_modulation"] = (6.0 / 8.0) * (f["igbt_v0"] - f["diode_v0"])
        out["conduction_r"] = (6.0 / 8.0) * (f["igbt_r"] + f["diode_r"])
        out["conduction_r_modulation"] = (6.0 / (3.0 * math.pi)) * (f["igbt_r"] - f["diode_r"])
        out["switching_per_amp"] = (6.0 / math.pi) * f["switching_frequency_hz"] * f["switching_energy_j"] / \
            f["switching_reference_current_a"]
        out["inverse_reference_voltage"] = 1.0 / f["switching_reference_voltage_v"]
    if "max_modulation" in f:
        out["voltage_limit_per_volt"] = f["max_modulation"] / math.sqrt(6.0)
    for name, source in (("inverse_inductance", "inductance"), ("inverse_torque_constant", "torque_constant"),
                         ("inverse_motor_thermal_tau", "motor_thermal_tau"),
                         ("inverse_motor_continuous_current", "motor_continuous_current"),
                         ("inverse_inverter_overload_tau", "inverter_overload_tau"),
                         ("inverse_inverter_continuous_current", "inverter_continuous_current")):
        if source in f:
            out[name] = 1.0 / f[source]
    return out
