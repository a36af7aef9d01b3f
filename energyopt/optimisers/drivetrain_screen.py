"""The drive-train decision's fast screen: every catalogue train of one axis on the study's motion, from its
reference trajectory and inverse dynamics, without the closed loop, all trains at once (numpy arrays over the
trains x samples).

The rigid-body joint torque comes once from pinocchio (the study's armature taken out again); each train adds its
own reflected inertia (J_rotor + J_gear_in) N^2 q'' and runs the closed loop's drive-train formulas backwards
(losses.motor_current, losses.drive_dc_power: gear losses and joint friction, motor drag, copper, inverter) at
the link's starting voltage. What it gives per train: the axis' DC-side energy plus its brake coil's draw from the
mains, and the quasi-static utilisation of every limit of the sizing verdict (sim/sizing.py: peak torque and
current, rms torque against S1 (the standstill torque), the winding's mean loss, speed, voltage, drive currents,
the inertia ratio, the gear's rated and peak output torque). The screen ranks; the closed loop decides
(drivetrain.py): no train is chosen on the screen's figures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.bus import BS
from ..model.losses import NUMPY, drive_dc_power, motor_current
from ..model.parameters import DriveTrain
from ..sim.setup import (axis_parameters, drivetrain_parameters, initial_bus_state, initial_state, reference_for,
                         stacked_parameters)
from ..sim.sizing import INERTIA_GUIDELINE
from ..study import Study, initial_positions


@dataclass(frozen=True)
class Screened:
    """The screen's figures of one axis' trains (first axis: train): energy [J] (DC side plus brake coil), the
    worst utilisation of any limit, and each limit's utilisation by name."""

    energy_j: np.ndarray
    worst: np.ndarray
    utilisation: dict[str, np.ndarray]


def motion_of(study: Study):
    """The study's reference motion at the step (positions, velocities, accelerations (K, n)), its step [s] and
    the rigid-body joint torques (K, n) [N m]: pinocchio's RNEA less the study's own reflected rotors."""
    ref = reference_for(study)
    every = study.simulation.substeps
    q, v, a = (x[::every] for x in (ref.position, ref.velocity, ref.acceleration))
    armature = np.array(study.mechanics.model.armature[:len(study.axes)], dtype=float)
    tau = study.mechanics.inverse_dynamics(q, v, a) - armature * a
    return q, v, a, study.simulation.step_s, tau             # every substeps-th sample: one a step


def screen_axis(study: Study, k: int, trains: list[DriveTrain], motion=None) -> Screened:
    """Every train of ``trains`` on axis ``k`` of ``study`` (module docstring); ``motion``: :func:`motion_of`'s
    answer, when the caller screens several axes of one study."""
    q, v, a, dt, tau_rigid = motion if motion is not None else motion_of(study)
    M0 = study.mechanics.mass_matrix(initial_positions(study))
    own = float(study.mechanics.model.armature[k])
    lo, hi = study.mechanics.lower_limits[k], study.mechanics.upper_limits[k]
    rows = [drivetrain_parameters(t, M0[k, k] - own + t.reflected_inertia_kg_m2, lo, hi, t.reflected_inertia_kg_m2)
            for t in trains]
    p = {name: value[:, None] for name, value in stacked_parameters(rows).items()}
    arm = p["armature"]
    tau_joint = tau_rigid[None, :, k] + arm * a[None, :, k]
    current, tau_em, w = motor_current(NUMPY, tau_joint, v[None, :, k], p)
    params = axis_parameters(study)
    u_dc = float(initial_bus_state(study, params, initial_state(study, params))[
        _link_of(study, k), BS["voltage"]])
    rate = np.gradient(current, dt, axis=1)
    p_dc, u_q, u_d, _ = drive_dc_power(NUMPY, current, w, rate, u_dc, p)
    coil = np.array([t.brake.coil_power_w / t.control.supply_efficiency if t.brake is not None else 0.0
                     for t in trains])
    duration = dt * len(q)
    energy = p_dc.sum(axis=1) * dt + coil * duration
    use = _utilisation(trains, current, tau_em, w, np.hypot(u_q, u_d) / (p["voltage_limit_per_volt"] * u_dc),
                       tau_rigid[None, :, k] + p["joint_coulomb_nm"] * np.sign(v[None, :, k])
                       + p["joint_viscous_nm_s"] * v[None, :, k], M0[k, k] - own)
    worst = np.max(np.stack(list(use.values())), axis=0)
    return Screened(energy, worst, use)


def _link_of(study: Study, k: int) -> int:
    name = study.axes[k].name
    return next(b for b, bus in enumerate(study.buses) if name in bus.axes)


def _utilisation(trains, current, tau_em, w, voltage, tau_out, joint_inertia) -> dict[str, np.ndarray]:
    """Each limit's quasi-static utilisation per train (rows of the arrays)."""
    def col(f) -> np.ndarray:
        return np.array([f(t) for t in trains], dtype=float)[:, None]
    peak_t, cont_t = col(lambda t: t.motor.peak_torque_nm), col(lambda t: t.motor.continuous_torque_nm)
    kt, n = col(lambda t: t.motor.torque_constant_nm_per_a), col(lambda t: abs(t.gearbox.gear_ratio))
    rms = np.sqrt(np.mean(tau_em * tau_em, axis=1, keepdims=True))
    i_rms = np.sqrt(np.mean(current * current, axis=1, keepdims=True))
    rated = col(lambda t: t.gearbox.rated_output_torque_nm)
    peak_out = col(lambda t: t.gearbox.peak_output_torque_nm)
    out_rms = np.sqrt(np.mean(tau_out * tau_out, axis=1, keepdims=True))
    out_peak = np.max(np.abs(tau_out), axis=1, keepdims=True)
    rotor = col(lambda t: t.motor.rotor_inertia_kg_m2)
    use = {
        "peak_torque": np.max(np.abs(tau_em), axis=1, keepdims=True) / peak_t,
        "voltage": np.max(voltage, axis=1, keepdims=True),
        "rms_torque": rms / cont_t,
        "winding_rise": (i_rms / (cont_t / kt)) ** 2,
        "speed": np.max(np.abs(w), axis=1, keepdims=True) / col(lambda t: t.motor.max_speed_rad_s),
        "drive_rms_current": i_rms / col(lambda t: t.inverter.continuous_current_a),
        "drive_peak_current": np.max(np.abs(current), axis=1, keepdims=True) / col(lambda t: t.inverter.peak_current_a),
        "inertia_ratio": (joint_inertia / n ** 2 + col(lambda t: t.gearbox.input_inertia_kg_m2)) / rotor
        / INERTIA_GUIDELINE,
        "gear_rms_torque": np.where(rated > 0, out_rms / np.where(rated > 0, rated, 1.0), 0.0),
        "gear_peak_torque": np.where(peak_out > 0, out_peak / np.where(peak_out > 0, peak_out, 1.0),
                                     0.0),
    }
    return {name: value[:, 0] for name, value in use.items()}
