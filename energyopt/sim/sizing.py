"""The sizing verdict of a simulated run: per axis the utilisation of every limit of its drive train, as the
sizing tools print it, from the closed-loop run rather than a quasi-static load profile (docs/sizing.md).

Per axis, each a value against its limit (utilisation = value / limit; over 1 is named):

- ``peak_torque``: the largest electromagnetic torque |tau| against the motor's peak torque;
- ``torque_at_speed``: the largest |tau(t)| / T_available(omega(t), U_dc(t)), T_available the torque the winding
  can still make at that speed and link voltage: the current at which the phase voltage
  sqrt((R i + k_e w)^2 + (p w L i)^2) (steady state, i_d = 0; i against w when braking) reaches the
  inverter's limit m U_dc / sqrt(6), times k_t, at most the peak torque;
- ``voltage``: the largest phase voltage the run needed against that limit (1 - it is the voltage reserve);
- ``rms_torque``: the run's rms torque against the S1 torque at its mean speed: the continuous (standstill)
  torque's copper loss 3 R I_0^2 less the iron loss k_h |w| + k_e w^2 at the mean speed, as a current, times k_t;
- ``winding_rise``: the winding's temperature rise, as a share of its rated rise, of a first-order thermal model
  (the motor's thermal time constant) in the periodic steady state of the run repeated: its loss (copper and
  iron) over the loss at the continuous current (:func:`periodic_peak`);
- ``speed``: the largest motor speed against the motor's maximum;
- ``drive_rms_current``, ``drive_peak_current``: the rms and largest current against the inverter's continuous
  and peak current;
- ``inertia_ratio``: the load's inertia seen at the motor (the joint's mass-matrix entry at the start over N^2,
  less the rotor's; the gear's input inertia counts as load) against INERTIA_GUIDELINE times the rotor's (a
  guideline of the sizing tools, not a hard limit);
- ``gear_rms_torque``, ``gear_peak_torque`` (where the gearbox states its rated and peak output torque): the gear's
  output torque, rms and largest, against them. The output torque is the motor's torque less its friction and the
  rotor's and gear input's inertia torque, through the gear: times N eta_forward where the motor drives, times
  N / eta_backward where the load drives (the iron loss's small drag is left in: a little conservative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: the load-to-motor inertia ratio the sizing tools recommend at most for a geared servo axis
INERTIA_GUIDELINE = 10.0


@dataclass(frozen=True)
class Utilisation:
    """One limit of one axis: its name, the run's value and the limit [unit], and their ratio."""

    name: str
    value: float
    limit: float
    unit: str

    @property
    def utilisation(self) -> float:
        """value / limit (inf for a zero limit with a positive value)."""
        return self.value / self.limit if self.limit > 0 else (math.inf if self.value > 0 else 0.0)


@dataclass(frozen=True)
class AxisSizing:
    """An axis' verdict: its utilisations (module docstring), and the names of those over 100 %."""

    axis: str
    limits: tuple[Utilisation, ...]

    @property
    def over(self) -> tuple[str, ...]:
        """The limits the run exceeds."""
        return tuple(u.name for u in self.limits if u.utilisation > 1.0)

    def to_dict(self) -> dict:
        """The verdict for summary.json: per limit value, limit, unit and utilisation; the limits over 100 %."""
        return {"limits": {u.name: {"value": u.value, "limit": u.limit, "unit": u.unit,
                                    "utilisation": u.utilisation} for u in self.limits},
                "over": list(self.over)}


def periodic_peak(loss: np.ndarray, step_s: float, tau_s: float) -> float:
    """The largest value of theta, tau theta' = loss(t) - theta, in the periodic steady state of ``loss``
    (samples every ``step_s``, repeated): exact for a loss held over each step, theta_k = loss_k + (theta_k-1 -
    loss_k) exp(-step/tau) (scipy.signal.lfilter runs the recursion)."""
    from scipy.signal import lfilter
    loss = np.asarray(loss, dtype=float)
    decay = math.exp(-step_s / tau_s)
    trace = lfilter([1.0 - decay], [1.0, -decay], loss)          # one period from theta = 0
    start = trace[-1] / (1.0 - decay ** len(loss))              # the periodic start: theta_0 = theta_T(0) + d^T theta_0
    return float(np.max(trace + start * decay ** np.arange(1, len(loss) + 1)))


def axis_sizing(study, result, k: int, params: dict) -> AxisSizing:
    """Axis ``k``'s verdict (module docstring) from the run ``result`` of ``study`` and the step's parameters."""
    axis = study.axes[k]
    dt = axis.drivetrain
    m, inv = dt.motor, dt.inverter
    N = dt.gearbox.gear_ratio
    tau = result.torque_nm[:, k]
    w = N * result.velocity[:, k]
    i = result.current_a[:, k]
    link = study.buses[[b for b, bus in enumerate(study.buses) if axis.name in bus.axes][0]]
    u_dc = result.bus_series[study.buses.index(link)].voltage_v
    R, L, p, ke, kt = (float(params[name][k]) for name in ("resistance", "inductance", "pole_pairs", "back_emf",
                                                           "torque_constant"))
    u_limit = float(params["voltage_limit_per_volt"][k]) * u_dc
    needed = np.hypot(R * i + ke * w, p * w * L * i)
    available = np.minimum(m.peak_torque_nm, kt * current_at_voltage(R, L * p * np.abs(w), ke * np.abs(w),
                                                                        np.sign(i * w), u_limit))
    i0 = m.continuous_torque_nm / kt
    iron = m.iron_hysteresis_coefficient_nm * np.abs(w) + m.iron_eddy_coefficient_nm_s_per_rad * w * w
    mean_w = float(np.mean(np.abs(w)))
    iron_mean = m.iron_hysteresis_coefficient_nm * mean_w + m.iron_eddy_coefficient_nm_s_per_rad * mean_w ** 2
    s1 = kt * math.sqrt(max(3 * R * i0 * i0 - iron_mean, 0.0) / (3 * R))
    loss = (3 * R * i * i + iron) / (3 * R * i0 * i0)
    inertia = float(study.mechanics.mass_matrix(np.array([a.initial_position for a in study.axes]))[k, k])
    load_at_motor = max(inertia - m.rotor_inertia_kg_m2 * N * N, 0.0) / (N * N)
    limits = (
        Utilisation("peak_torque", float(np.max(np.abs(tau))), m.peak_torque_nm, "N m"),
        Utilisation("torque_at_speed", float(np.max(np.abs(tau) / available)), 1.0, "1"),
        Utilisation("voltage", float(np.max(needed / u_limit)), 1.0, "1"),
        Utilisation("rms_torque", float(np.sqrt(np.mean(tau * tau))), s1, "N m"),
        Utilisation("winding_rise", periodic_peak(loss, result.step_s, m.thermal_time_constant_s), 1.0, "1"),
        Utilisation("speed", float(np.max(np.abs(w))), m.max_speed_rad_s, "rad/s"),
        Utilisation("drive_rms_current", float(np.sqrt(np.mean(i * i))), inv.continuous_current_a, "A"),
        Utilisation("drive_peak_current", float(np.max(np.abs(i))), inv.peak_current_a, "A"),
        Utilisation("inertia_ratio", load_at_motor / m.rotor_inertia_kg_m2, INERTIA_GUIDELINE, "1"),
    ) + gear_limits(dt, tau, w, result.step_s)
    return AxisSizing(axis.name, limits)


def gear_output_torque(drivetrain, tau: np.ndarray, w: np.ndarray, step_s: float) -> np.ndarray:
    """The gear's output torque [N m] from the motor's electromagnetic torque ``tau`` and speed ``w`` (module
    docstring)."""
    m, g = drivetrain.motor, drivetrain.gearbox
    accel = np.gradient(w, step_s) if len(w) > 1 else np.zeros_like(w)
    shaft = tau - (m.rotor_inertia_kg_m2 + g.input_inertia_kg_m2) * accel - (
        m.coulomb_friction_nm * np.sign(w) + m.viscous_friction_nm_s_per_rad * w)
    motoring = shaft * w >= 0.0
    N = abs(g.gear_ratio)
    return np.where(motoring, shaft * N * g.efficiency_forward, shaft * N / g.efficiency_backward)


def gear_limits(drivetrain, tau: np.ndarray, w: np.ndarray, step_s: float) -> tuple[Utilisation, ...]:
    """The gear's rms and peak output torque against its ratings, for the ratings the gearbox states."""
    g = drivetrain.gearbox
    if g.rated_output_torque_nm <= 0.0 and g.peak_output_torque_nm <= 0.0:
        return ()
    out = gear_output_torque(drivetrain, tau, w, step_s)
    rows = []
    if g.rated_output_torque_nm > 0.0:
        rows.append(Utilisation("gear_rms_torque", float(np.sqrt(np.mean(out * out))), g.rated_output_torque_nm, "N m"))
    if g.peak_output_torque_nm > 0.0:
        rows.append(Utilisation("gear_peak_torque", float(np.max(np.abs(out))), g.peak_output_torque_nm, "N m"))
    return tuple(rows)


def current_at_voltage(R: float, X: np.ndarray, e: np.ndarray, direction: np.ndarray, U: np.ndarray) -> np.ndarray:
    """The current magnitude at which sqrt((R i + e)^2 + (X i)^2) = U, i along the back-EMF when ``direction``
    >= 0 (motoring) and against it otherwise (braking): the root of (R^2 + X^2) i^2 + 2 s R e i + e^2 - U^2 = 0."""
    a = R * R + X * X
    s = np.where(direction >= 0, 1.0, -1.0)
    disc = np.maximum((R * e) ** 2 - a * (e * e - U * U), 0.0)
    return np.maximum((-s * R * e + np.sqrt(disc)) / a, 0.0)


def sizing(study, result) -> list[AxisSizing]:
    """Every axis' verdict of the run ``result`` of ``study`` (module docstring)."""
    from .setup import study_setup
    params = study_setup(study).params
    return [axis_sizing(study, result, k, params) for k in range(len(study.axes))]
