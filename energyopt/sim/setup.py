"""What a study's run is made from: its compiled step (by the mechanics' fingerprint, shared by studies of one
robot), the per-axis parameters and initial states of the drives and DC links, the interpolator's reference and
its layout for the step, and the memory limits of one run."""

from __future__ import annotations

import math
import os
import weakref
from typing import NamedTuple

import numpy as np

from ..caches import remember
from ..errors import InputError
from ..model.bus import BS, BUS_STATE, bus_parameter_matrix, steady_voltage
from ..model.losses import (DERIVED_PARAMETERS, NUMPY, derived_parameters, inverter_loss, inverter_parameters,
                            switching_voltage_factor)
from ..motion.interpolator import Reference, plan
from ..study import Study, bus_membership, initial_positions
from .standby import enable_table
from .closed_loop import DISABLED, PARAMS, READY, REF_CHANNELS, STATE, S, compiled_step, parameter_matrix


_STEP_CACHE: dict[tuple, object] = {}


class StepKey(NamedTuple):
    """What the compiled step of a study depends on: studies with equal keys share one step (and may be
    simulated together, :func:`simulate_batch`)."""

    model: str
    substeps: int
    supply_types: tuple[str, ...]
    integrator: str


def step_key(study: Study) -> StepKey:
    """The study's :class:`StepKey`."""
    supply_types = tuple(bus.supply.type for bus in study.buses)
    return StepKey(study.mechanics.rigid_fingerprint, study.simulation.substeps, supply_types, study.simulation.integrator)


def step_function(study: Study):
    """The compiled closed-loop step for this study's mechanics (built once per process)."""
    key = step_key(study)
    supply_types = key.supply_types
    if key not in _STEP_CACHE:
        remember(_STEP_CACHE, key, compiled_step(study.mechanics.symbolic(), study.simulation.substeps,
                                                 supply_types, study.simulation.integrator, key=repr(key)))
    return _STEP_CACHE[key]


def axis_parameters(study: Study) -> dict[str, np.ndarray]:
    """Per-axis values of every step parameter (see closed_loop.PARAMS), SI units (:func:`drivetrain_parameters`
    of each axis, at its inertia in the start configuration)."""
    q0 = initial_positions(study)
    M0 = study.mechanics.mass_matrix(q0)
    rows = [drivetrain_parameters(axis.drivetrain, M0[k, k], study.mechanics.lower_limits[k],
                                  study.mechanics.upper_limits[k], float(study.mechanics.model.armature[k]))
            for k, axis in enumerate(study.axes)]
    return stacked_parameters(rows)


def stacked_parameters(rows: list[dict[str, float]]) -> dict[str, np.ndarray]:
    """Rows of :func:`drivetrain_parameters` (one per axis, or per candidate drive train) as arrays, with the
    derived parameters."""
    out = {name: np.array([row[name] for row in rows], dtype=float) for name in PARAMS if name not in DERIVED_PARAMETERS}
    out.update(derived_parameters(out))
    return out


def drivetrain_parameters(dt, joint_inertia: float, lower: float, upper: float, armature: float) -> dict[str, float]:
    """One drive train's step parameters (closed_loop.PARAMS, without the derived ones) on a joint whose inertia
    (links and reflected rotor, the mass-matrix entry) is ``joint_inertia`` [kg m^2], with its position limits and
    armature.

    The velocity-loop gains are set the way a commissioning tool does: from the velocity-loop
    bandwidth and the axis' own inertia at the start configuration, motor side,
    J = M_kk(q0) / N^2 (links and rotor). Current loop: pole-zero cancellation, Kp = L w_c, Ki = R w_c.
    """
    m, inv, c, g = dt.motor, dt.inverter, dt.controller, dt.gearbox
    N = g.gear_ratio
    inertia_motor_side = joint_inertia / N ** 2
    w_c = 2 * math.pi * c.current_loop_bandwidth_hz
    kp_v = inertia_motor_side * 2 * math.pi * c.velocity_loop_bandwidth_hz
    return {
        "gear_ratio": N, "efficiency_forward": g.efficiency_forward, "efficiency_backward": g.efficiency_backward,
        "joint_coulomb_nm": g.coulomb_friction_nm, "joint_viscous_nm_s": g.viscous_friction_nm_s_per_rad,
        "torque_constant": m.torque_constant_nm_per_a, "back_emf": m.back_emf_v_s_per_rad,
        "resistance": m.phase_resistance_ohm, "inductance": m.phase_inductance_h, "pole_pairs": m.pole_pairs,
        "motor_coulomb_nm": m.coulomb_friction_nm, "motor_viscous_nm_s": m.viscous_friction_nm_s_per_rad,
        "iron_hysteresis_nm": m.iron_hysteresis_coefficient_nm, "iron_eddy_nm_s": m.iron_eddy_coefficient_nm_s_per_rad,
        "current_limit": dt.current_limit_a, "torque_limit": dt.torque_limit_nm,
        "motor_continuous_current": m.continuous_torque_nm / m.torque_constant_nm_per_a,
        "motor_thermal_tau": m.thermal_time_constant_s,
        "inverter_continuous_current": inv.continuous_current_a, "inverter_overload_tau": inv.overload_time_constant_s,
        **inverter_parameters(inv), "max_modulation": inv.max_modulation,
        "kp_current": m.phase_inductance_h * w_c, "ki_current": m.phase_resistance_ohm * w_c,
        "kp_velocity": kp_v, "ki_velocity": kp_v / c.velocity_integral_time_s,
        "kv_position": c.position_loop_gain_per_s, "ff_velocity": c.velocity_feedforward,
        "ff_inertia": c.acceleration_feedforward * inertia_motor_side,
        "following_error_limit": c.following_error_limit_rad,
        "overspeed_limit": c.overspeed_factor * m.max_speed_rad_s,
        "overcurrent_limit": c.overcurrent_factor * dt.current_limit_a,
        "fault_deceleration": c.fault_deceleration_rad_s2,
        "lower_limit": lower, "upper_limit": upper, "armature": armature,
    }


def initial_state(study: Study, params: dict[str, np.ndarray], q0: np.ndarray | None = None,
                  v0: np.ndarray | None = None) -> np.ndarray:
    """Drives enabled and holding the start configuration in steady state (ready), or, with
    ``simulation.enable_time_s`` > 0, disabled with the brakes holding (no current). ``q0``, ``v0``: another
    start (the reference at a periodic cycle's start, where axes may be moving) [rad, rad/s]."""
    q0 = initial_positions(study) if q0 is None else np.asarray(q0, dtype=float)
    n = len(q0)
    if study.simulation.enable_time_s > 0:
        x = np.zeros((n, len(STATE)))
        x[:, S["q"]] = q0
        x[:, S["drive_state"]] = DISABLED
        x[:, S["hold_position"]] = q0
        x[:, S["motor_load"]] = study.simulation.initial_thermal_load
        x[:, S["inverter_load"]] = study.simulation.initial_thermal_load
        return x
    holding_joint = study.mechanics.gravity_torque(q0)
    shaft = holding_joint / params["gear_ratio"]       # no gear loss at standstill (see losses.py)
    current = shaft / params["torque_constant"]
    for k, axis in enumerate(study.axes):
        if abs(current[k]) > params["current_limit"][k]:
            raise InputError(str(study.path), f"axes.{axis.name}.initial_position_rad",
                             f"holding this position needs {abs(current[k]):.3g} A, above the current limit "
                             f"{params['current_limit'][k]:.3g} A; allowed: a position the drive can hold")
    x = np.zeros((n, len(STATE)))
    x[:, S["q"]] = q0
    x[:, S["i"]] = current
    x[:, S["vel_integral"]] = shaft
    x[:, S["cur_integral"]] = params["resistance"] * current
    x[:, S["motor_load"]] = study.simulation.initial_thermal_load
    x[:, S["inverter_load"]] = study.simulation.initial_thermal_load
    x[:, S["drive_state"]] = READY
    x[:, S["hold_position"]] = q0
    if v0 is not None:
        x[:, S["v"]] = v0
    return x


def initial_bus_state(study: Study, params: dict[str, np.ndarray], x0: np.ndarray) -> np.ndarray:
    """Each DC link in steady state with the drives' holding power and its standby drawn."""
    current = x0[:, S["i"]]
    voltage_q = x0[:, S["cur_integral"]]
    A = bus_membership(study)
    xb = np.zeros((len(study.buses), len(BUS_STATE)))
    for b, bus in enumerate(study.buses):
        on_bus = A[b] > 0
        voltage = bus.supply.nominal_voltage_v
        for _ in range(4):  # fixed point: the inverter loss depends on the DC voltage
            p_inv = inverter_loss(NUMPY, current, voltage_q, 0.0, voltage, switching_voltage_factor(NUMPY, voltage, params),
                                  params)
            load = float(np.sum((3.0 * voltage_q * current + p_inv)[on_bus])) + bus.supply.standby_power_w
            voltage = steady_voltage(bus, load)
        xb[b, BS["voltage"]] = voltage
        xb[b, BS["min_voltage"]] = voltage
        xb[b, BS["max_voltage"]] = voltage
    return xb


#: a periodic cycle has settled when every DC link ends it within this of the voltage it started with [V]
SETTLED_V = 0.1


#: the most memory the time series of one run may take [bytes] (docs/study-format.md); the run's
#: length is checked against it before anything is allocated. ENERGYOPT_MAX_RUN_MB changes it.
DEFAULT_MAX_RUN_BYTES = 2 * 1024 ** 3


def max_run_bytes() -> float:
    """The memory limit of one run [bytes]: $ENERGYOPT_MAX_RUN_MB (megabytes) or 2 GiB."""
    text = os.environ.get("ENERGYOPT_MAX_RUN_MB")
    if not text:
        return DEFAULT_MAX_RUN_BYTES
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 1.0 <= value <= 1e7:
        raise InputError("ENERGYOPT_MAX_RUN_MB", "", f"is {text!r}; allowed: a number of megabytes from 1 to 1e7")
    return value * 1024 ** 2


def bytes_per_sample(study: Study, sample_s: float) -> float:
    """Memory one sample of the run costs [bytes], counting the planner's reference (t, position, velocity,
    acceleration, target, tracking, move index: 3 + 4n values), the step's input channels and their
    copies (~16n), and per 1 ms step the states, outputs and result arrays (~60n + 30 per DC link)."""
    n, nb = len(study.axes), len(study.buses)
    per_step = 60.0 * n + 30.0 * nb
    samples_per_step = max(study.simulation.step_s / sample_s, 1.0)
    return 8.0 * (3.0 + 20.0 * n + per_step / samples_per_step)


def max_samples(study: Study, sample_s: float, copies: int = 1) -> int:
    """How many samples at ``sample_s`` one run (``copies`` runs at once) may have within :func:`max_run_bytes`."""
    return int(max_run_bytes() / (bytes_per_sample(study, sample_s) * max(copies, 1)))


def reference_for(study: Study) -> Reference:
    """The drives' interpolator output for the study's move sequence, at the controller cycle."""
    sim = study.simulation
    return plan(study.axis_names, initial_positions(study), list(study.moves), start_delay_s=sim.start_delay_s,
                bus_cycle_s=sim.bus_cycle_s, sample_s=sim.substep_s, min_duration_s=sim.min_duration_s,
                origin=str(study.path), max_samples=max_samples(study, sim.substep_s))


def enable_channel(study: Study, ref: Reference, n_steps: int) -> np.ndarray:
    """The enable per controller cycle of a run of ``n_steps``: on from ``simulation.enable_time_s``, and per axis
    off while it rests in a power-saving mode (sim.standby; then a (cycles, n) table)."""
    sim = study.simulation
    cycles = n_steps * sim.substeps
    table = enable_table(study, ref, cycles)
    if table is not None:
        return table
    return (np.arange(cycles) * sim.substep_s >= sim.enable_time_s - 1e-12).astype(float)


def reference_channels(study: Study, ref: Reference, n_steps: int) -> list[np.ndarray]:
    """The reference channels per controller cycle (position, velocity, acceleration, start trigger, enable;
    REF_CHANNELS), as the lane-parallel run reads them: (cycles, n) or (cycles,) tables, a run longer than a
    table holding its last row; the enable channel for the run's n_steps steps. The same values
    :func:`reference_matrix` lays out for casadi's step."""
    enabled = enable_channel(study, ref, n_steps)
    return [np.ascontiguousarray(c, dtype=float)
            for c in (ref.position, ref.velocity, ref.acceleration, ref.tracking, enabled)]


def reference_matrix(study: Study, ref: Reference, n_steps: int) -> np.ndarray:
    """The step's reference input for n_steps steps from the reference at the controller cycle."""
    sim = study.simulation
    n, ns = len(study.axes), sim.substeps
    needed = n_steps * ns
    # layout per step: n x (REF_CHANNELS * ns), channel-major, substep-minor; steps stacked horizontally.
    # Filled through a (n, steps, channels, ns) view, each channel written once (a reference shorter than
    # the run holds its last sample)
    ref_matrix = np.empty((n, n_steps * REF_CHANNELS * ns))
    view = ref_matrix.reshape(n, n_steps, REF_CHANNELS, ns)
    enabled = enable_channel(study, ref, n_steps)
    for c, source in enumerate((ref.position, ref.velocity, ref.acceleration, ref.tracking, enabled)):
        source = np.asarray(source, dtype=float)
        if source.ndim == 1:
            source = source[:, None]
        if len(source) < needed:                 # a reference shorter than the run holds its last sample
            source = np.concatenate([source, np.repeat(source[-1:], needed - len(source), axis=0)])
        view[:, :, c, :] = np.broadcast_to(source[:needed], (needed, n)).reshape(n_steps, ns, n).transpose(2, 0, 1)
    return ref_matrix


class StudySetup(NamedTuple):
    """What a run of a study starts from: its per-axis parameters (by name and as the step's matrix), the
    initial plant and DC-link states, the links' parameter matrix and the axis-to-link membership."""

    params: dict
    parameter_matrix: np.ndarray
    initial_state: np.ndarray
    initial_bus_state: np.ndarray
    bus_parameters: np.ndarray
    membership: np.ndarray


#: set-ups by study object (its id: equal studies are not one object, and an optimiser's in-memory variants share
#: a document): pure functions of the (immutable) study, computed once per study and dropped with it
_SETUPS: dict[int, StudySetup] = {}


def study_setup(study: Study) -> StudySetup:
    """The :class:`StudySetup` of a study, computed once per study object (a study simulated again, e.g. by the
    online twin, skips it)."""
    cached = _SETUPS.get(id(study))
    if cached is None:
        params = axis_parameters(study)
        x0 = initial_state(study, params)
        cached = StudySetup(params, parameter_matrix(params), x0, initial_bus_state(study, params, x0),
                            bus_parameter_matrix(study.buses), bus_membership(study))
        _SETUPS[id(study)] = cached
        weakref.finalize(study, _SETUPS.pop, id(study), None)
    return cached
