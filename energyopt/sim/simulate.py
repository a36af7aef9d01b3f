"""``simulate(study)``: the closed-loop forward simulation of drives + multibody dynamics.

The one small interface every optimiser, sweep and report calls. It plans the reference
(command sequence + drive interpolators), runs the compiled closed-loop step over the whole
run in one call (the one-lane step of energyopt.sim.lanes; without a C compiler casadi's step in
a few chunked ``mapaccum`` calls, the same numbers) and returns a :class:`SimulationResult`.
:func:`simulate_batch` runs several studies of one step together.
"""

from __future__ import annotations

import math
import os
import weakref
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from ..model.bus import BS, BUS_STATE, bus_parameter_matrix, steady_voltage
from .closed_loop import (DISABLED, PARAMS, READY, REF_CHANNELS, STATE, S, call_in_place, compiled_step,
                          parameter_matrix, ENERGY_STATES, BUS_ENERGY_STATES, FAULT)
from ..caches import remember
from ..errors import InputError
from .lanes import LANES, compiled_runner
from ..motion.interpolator import Reference, plan
from ..model.losses import (DERIVED_PARAMETERS, NUMPY, derived_parameters, inverter_loss, inverter_parameters,
                             switching_voltage_factor)
from .result import SimulationResult
from ..study import Study, bus_membership, initial_positions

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
    return StepKey(study.mechanics.fingerprint, study.simulation.substeps, supply_types, study.simulation.integrator)


def step_function(study: Study):
    """The compiled closed-loop step for this study's mechanics (built once per process)."""
    key = step_key(study)
    supply_types = key.supply_types
    if key not in _STEP_CACHE:
        remember(_STEP_CACHE, key, compiled_step(study.mechanics.symbolic(), study.simulation.substeps,
                                                 supply_types, study.simulation.integrator, key=repr(key)))
    return _STEP_CACHE[key]


def axis_parameters(study: Study) -> dict[str, np.ndarray]:
    """Per-axis values of every step parameter (see closed_loop.PARAMS), SI units.

    The velocity-loop gains are set the way a commissioning tool does: from the velocity-loop
    bandwidth and the axis' own inertia at the start configuration, motor side,
    J = M_kk(q0) / N^2 (links and rotor). Current loop: pole-zero cancellation, Kp = L w_c, Ki = R w_c.
    """
    q0 = initial_positions(study)
    M0 = study.mechanics.mass_matrix(q0)
    values: dict[str, list[float]] = {name: [] for name in PARAMS}
    for k, axis in enumerate(study.axes):
        dt = axis.drivetrain
        m, inv, c, g = dt.motor, dt.inverter, dt.controller, dt.gearbox
        N = g.gear_ratio
        inertia_motor_side = M0[k, k] / N ** 2
        w_c = 2 * math.pi * c.current_loop_bandwidth_hz
        kp_v = inertia_motor_side * 2 * math.pi * c.velocity_loop_bandwidth_hz
        row = {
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
            "lower_limit": study.mechanics.lower_limits[k], "upper_limit": study.mechanics.upper_limits[k],
        }
        for name in PARAMS:
            if name not in DERIVED_PARAMETERS:
                values[name].append(float(row[name]))
    out = {name: np.array(v) for name, v in values.items() if name not in DERIVED_PARAMETERS}
    out.update(derived_parameters(out))
    return out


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


#: chunk lengths of the cached multi-step functions; building a casadi mapaccum costs ~70 us per
#: step, so a few fixed lengths are built once and a run is split into them
_CHUNKS = (512, 64, 8, 1)
_RUNNERS: dict[tuple[int, int], tuple[Any, Any]] = {}


def step_runner(step, size: int):
    """``size`` steps in one call, the constant inputs given once (mapaccum wants them repeated)."""
    x, xb, ref = (ca.MX.sym(name, step.size_in(k)[0], step.size_in(k)[1] * (size if k == 2 else 1))
                  for k, name in enumerate(("x", "xb", "ref")))
    constants = [ca.MX.sym(step.name_in(k), *step.size_in(k)) for k in range(3, step.n_in())]
    chained = step.mapaccum(f"energyopt_chain{size}", size, [0, 1], [0, 1])
    outputs = chained(x, xb, ref, *[ca.repmat(c, 1, size) for c in constants])
    return ca.Function(f"energyopt_run{size}", [x, xb, ref, *constants], list(outputs))


def run_steps(step, x0: np.ndarray, xb0: np.ndarray, ref_matrix: np.ndarray, pm: np.ndarray, pbm: np.ndarray,
              membership: np.ndarray, h: float, n_steps: int):
    """Advance the compiled step ``n_steps`` times; returns axis states, bus states and outputs,
    each horizontally stacked over the steps (evaluated in place, see closed_loop.call_in_place)."""
    cols = ref_matrix.shape[1] // n_steps
    n, nx = x0.shape
    nb, nxb = xb0.shape
    ny, cy = step.size1_out(2), step.size2_out(2)
    x_all = np.empty((n, n_steps * nx), order="F")
    xb_all = np.empty((nb, n_steps * nxb), order="F")
    y_all = np.empty((ny, n_steps * cy), order="F")
    constants = [pm, pbm, membership, np.array([[h]])]
    x, xb = x0, xb0
    done = 0
    for size in _CHUNKS:
        key = (id(step), size)
        while n_steps - done >= size:
            if key not in _RUNNERS:
                remember(_RUNNERS, key, (step, step_runner(step, size)))
            ref_chunk = ref_matrix[:, done * cols:(done + size) * cols]
            out_x, out_xb, out_y = call_in_place(_RUNNERS[key][1], [x, xb, ref_chunk, *constants])
            x_all[:, done * nx:(done + size) * nx] = out_x
            xb_all[:, done * nxb:(done + size) * nxb] = out_xb
            y_all[:, done * cy:(done + size) * cy] = out_y
            x, xb = out_x[:, -nx:], out_xb[:, -nxb:]
            done += size
    return x_all, xb_all, y_all


def simulate(study: Study, reference: Reference | None = None) -> SimulationResult:
    """Closed-loop simulation of the study; returns named arrays and the summary.

    Parameters
    ----------
    study :
        From :func:`energyopt.load_study`.
    reference :
        Optional precomputed interpolator output (from :func:`reference_for`), e.g. when an
        optimiser has built it already.
    """
    if not isinstance(study, Study):
        hint = f"energyopt.load_study({str(study)!r})" if isinstance(study, (str, os.PathLike)) else "energyopt.load_study(...)"
        raise TypeError(f"simulate takes a Study, got {type(study).__name__}; load one with {hint}")
    sim = study.simulation
    if sim.cycle_time_s is not None:
        return _simulate_periodic(study, reference)
    ref = reference if reference is not None else reference_for(study)
    n_steps = _run_steps_of(study, ref)
    params, pm, x0, xb0, pbm, membership = study_setup(study)
    x_all, xb_all, y_all = _run(study, x0, xb0, ref, n_steps)
    return _result(study, ref, params, x0, xb0, pbm, x_all, xb_all, y_all, n_steps)


def _run_steps_of(study: Study, ref: Reference) -> int:
    """Steps of a (single, not periodic) run of the study; more than 10^7 is an input error."""
    n_steps = int(math.ceil(ref.duration_s / study.simulation.step_s - 1e-9))
    if n_steps > 10_000_000:
        raise InputError(str(study.path), "moves", f"the run lasts {ref.duration_s:g} s; allowed: up to 10^7 steps")
    return n_steps


def _run(study: Study, x0: np.ndarray, xb0: np.ndarray, ref: Reference, n_steps: int):
    """``n_steps`` closed-loop steps of one study from the given states: the one-lane compiled step
    (energyopt.sim.lanes: the same numbers as casadi's compiled step, faster), or casadi's step chained by
    :func:`run_steps` without a C compiler. Returns what run_steps returns."""
    _, pm, _, _, pbm, membership = study_setup(study)
    h = study.simulation.substep_s
    runner = lane_runner(study, lanes=1)
    if runner is None:
        return run_steps(step_function(study), x0, xb0, _reference_matrix(study, ref, n_steps), pm, pbm, membership,
                         h, n_steps)
    x_all, xb_all, y_all = runner.simulate([x0], [xb0], [_reference_channels(study, ref, n_steps)], [pm], [pbm],
                                           membership, h, n_steps)
    return x_all[0], xb_all[0], y_all[0]


#: mapped steps (several scenarios in one call), by (step, number of scenarios)
_MAPPED: dict[tuple[int, int], object] = {}


def simulate_batch(studies: list[Study]) -> list[SimulationResult]:
    """Several studies that share one compiled step (equal :func:`step_key`; they may differ in every drive,
    motor, gear, bus and move parameter) simulated together: blocks of scenarios advanced by one stream of
    vector instructions (energyopt.lanes), the whole run in one call. Each result equals :func:`simulate` of
    its study to the last bit (the same IEEE operations in the same order on the same numbers); runs of
    different lengths run to the longest, each result cut to its own. Periodic studies are batched cycle by
    cycle (:func:`_simulate_periodic_batch`); a batch that mixes periodic and single runs, or of periodic
    studies without a C compiler, is simulated one by one."""
    if len(studies) <= 1:
        return [simulate(st) for st in studies]
    keys = {step_key(st) for st in studies}
    if len(keys) != 1 or len({(len(st.axes), len(st.buses), st.simulation.substep_s) for st in studies}) != 1:
        raise ValueError("simulate_batch: the studies do not share one compiled step (group them by step_key)")
    periodic = [st.simulation.cycle_time_s is not None for st in studies]
    if any(periodic):
        runner = lane_runner(studies[0])
        if not all(periodic) or runner is None:
            return [simulate(st) for st in studies]
        return _simulate_periodic_batch(studies, runner)
    refs = [reference_for(st) for st in studies]
    lengths = [_run_steps_of(st, r) for r, st in zip(refs, studies)]
    N = max(lengths)
    setups = [study_setup(st) for st in studies]
    sim = studies[0].simulation
    runner = lane_runner(studies[0])
    if runner is not None:      # one stream of vector instructions for a block of scenarios (energyopt.sim.lanes)
        runs = runner.simulate([s.initial_state for s in setups], [s.initial_bus_state for s in setups],
                               [_reference_channels(st, r, N) for st, r in zip(studies, refs)],
                               [s.parameter_matrix for s in setups], [s.bus_parameters for s in setups],
                               setups[0].membership, sim.substep_s, N)
    else:                       # no C compiler: casadi's map of the step over the scenarios
        runs = _mapped_run(studies[0], setups, [_reference_matrix(st, r, N) for st, r in zip(studies, refs)], N)
    n, nb = len(studies[0].axes), len(studies[0].buses)
    results = []
    for s_idx, (st, ref, setup, steps) in enumerate(zip(studies, refs, setups, lengths)):
        params, _, x0, xb0, pbm, _ = setup
        x_all, xb_all, y_all = _first_steps([out[s_idx] for out in runs], n, nb, N, steps)
        results.append(_result(st, ref, params, x0, xb0, pbm, x_all, xb_all, y_all, steps))
    return results


def _first_steps(run, n: int, nb: int, N: int, steps: int):
    """The first ``steps`` of a batched run of N steps (a shorter run's own): axis states, link states, outputs."""
    x_all, xb_all, y_all = run
    if steps == N:
        return x_all, xb_all, y_all
    return (x_all.reshape(n, N, -1)[:, :steps].reshape(n, -1), xb_all.reshape(nb, N, -1)[:, :steps].reshape(nb, -1),
            y_all[:, :steps])


def lane_runner(study: Study, lanes: int = LANES):
    """The lane-parallel run of this study's step on blocks of ``lanes`` scenarios (energyopt.sim.lanes), or None
    without a C compiler."""
    key = step_key(study)
    return compiled_runner(study.mechanics.symbolic, study.simulation.substeps, key.supply_types,
                           study.simulation.integrator, repr(key), lanes)


def _mapped_run(study: Study, setups: list, ref_matrices: list[np.ndarray], N: int):
    """simulate_batch without a C compiler: the step mapped over the scenarios by casadi (serial) and chained
    over time by :func:`run_steps`; per scenario the arrays energyopt.sim.lanes.LaneRunner.simulate returns."""
    S, n, sim = len(setups), len(study.axes), study.simulation
    cols = REF_CHANNELS * sim.substeps
    step = step_function(study)
    key = (id(step), S)
    if key not in _MAPPED:
        # the membership of axes in links and the controller cycle are one for all: not repeated
        remember(_MAPPED, key, step.map(f"energyopt_batch{S}", "serial", S, [5, 6], []))
    # per step, the scenarios' inputs side by side: (n, N, S, cols) -> (n, N * S * cols)
    refs = np.stack([r.reshape(n, N, cols) for r in ref_matrices], axis=2).reshape(n, N * S * cols)
    x0, xb0, pm, pbm = (np.hstack([getattr(s, name) for s in setups]) for name in     # side by side
                        ("initial_state", "initial_bus_state", "parameter_matrix", "bus_parameters"))
    x_all, xb_all, y_all = run_steps(_MAPPED[key], x0, xb0, refs, pm, pbm, setups[0].membership, sim.substep_s, N)
    nb, ny = len(study.buses), y_all.shape[0]
    x4, xb4, y3 = x_all.reshape(n, N, S, len(STATE)), xb_all.reshape(nb, N, S, len(BUS_STATE)), y_all.reshape(ny, N, S)
    return ([x4[:, :, k].reshape(n, -1) for k in range(S)], [xb4[:, :, k].reshape(nb, -1) for k in range(S)],
            [y3[:, :, k] for k in range(S)])


def _result(study, ref, params, x0, xb0, pbm, x_all, xb_all, y_all, n_steps, cycles: int | None = None):
    n, nb = len(study.axes), len(study.buses)
    x_all = x_all.reshape(n, n_steps, len(STATE)).transpose(1, 0, 2)          # (steps, n, nstate)
    xb_all = xb_all.reshape(nb, n_steps, len(BUS_STATE)).transpose(1, 0, 2)  # (steps, nb, nbstate)
    if not (np.all(np.isfinite(x_all)) and np.all(np.isfinite(xb_all))):
        from ..errors import SimulationError
        raise SimulationError("the simulation diverged (non-finite state); reduce simulation.step_s or check gains")
    return SimulationResult.from_run(study, ref, x0, x_all, y_all, params, xb0, xb_all, pbm, periodic_cycles=cycles)


#: the most axis steps one cycle of a periodic run may have (the run holds a few cycles' states at once)
MAX_CYCLE_AXIS_STEPS = 10_000_000


def check_cycle_length(study: Study) -> None:
    """A periodic study's cycle within the run limits, from its length alone, before its reference is built:
    at most :data:`MAX_CYCLE_AXIS_STEPS` axis steps, and its reference at the controller cycle within the
    memory limit of one run (:func:`max_samples`); else an InputError naming simulation.cycle_time_s."""
    sim = study.simulation
    assert sim.cycle_time_s is not None, "a periodic study"
    n = len(study.axes)
    longest = min(MAX_CYCLE_AXIS_STEPS / n * sim.step_s, max_samples(study, sim.substep_s) * sim.substep_s)
    if sim.cycle_time_s > longest + 1e-9:
        raise InputError(str(study.origins.get("simulation", study.path)), "simulation.cycle_time_s",
                         f"is {sim.cycle_time_s:g} s = {int(round(sim.cycle_time_s / sim.substep_s))} controller cycles of {sim.substep_s * 1e6:g} us "
                         f"for {n} axes; allowed: at most {longest:.6g} s for this study (10^7 axis steps per cycle "
                         "and the memory limit of one run, docs/study-format.md)")


def _periodic_setup(study: Study, reference: Reference | None):
    """What every cycle of a periodic run uses: (reference, steps per cycle, the first cycle's axis and link
    states). The first cycle starts where the reference starts (a sequence may be moving there);
    the cycles that follow settle what this start does not match (controller integrators, link voltage)."""
    from ..motion.sequences import plan_cycle
    sim = study.simulation
    assert sim.cycle_time_s is not None, "a periodic study"
    n_steps = int(round(sim.cycle_time_s / sim.step_s))
    check_cycle_length(study)
    ref = reference if reference is not None else plan_cycle(study)
    params, _, x0, xb0, _, _ = study_setup(study)
    x = initial_state(study, params, ref.position[0], ref.velocity[0]) if sim.enable_time_s == 0 else x0.copy()
    return ref, n_steps, x, xb0.copy()


def _cycle_start(x: np.ndarray, xb: np.ndarray) -> None:
    """A cycle's energies counted from its start; its link voltage extremes from its start voltage (in place)."""
    x[:, [S[k] for k in ENERGY_STATES]] = 0.0
    xb[:, [BS[k] for k in BUS_ENERGY_STATES]] = 0.0
    xb[:, BS["min_voltage"]] = xb[:, BS["max_voltage"]] = xb[:, BS["voltage"]]


def _cycle_verdict(xb: np.ndarray, x_end: np.ndarray, xb_end: np.ndarray) -> tuple[bool, float]:
    """(done, drift [V]) of a cycle from link state ``xb`` to the end states: done when a drive faulted, or when
    every link's voltage is back within SETTLED_V and its chopper in the same state."""
    drift = float(np.max(np.abs(xb_end[:, BS["voltage"]] - xb[:, BS["voltage"]])))
    faulted = bool(np.any(x_end[:, S["drive_state"]] == FAULT))
    settled = drift <= SETTLED_V and bool(np.all(xb_end[:, BS["chopper_state"]] == xb[:, BS["chopper_state"]]))
    return faulted or settled, drift


def _simulate_periodic(study: Study, reference: Reference | None) -> SimulationResult:
    """Periodic operation: the cycle's reference (sequences.plan_cycle) run cycle after cycle, each from the
    state the last one ended in, until the DC links repeat: every link's voltage at the end of a cycle within
    SETTLED_V of its value at the cycle's start and its chopper in the same state. Returns that steady cycle
    (its energies counted from its start); more than simulation.max_cycles is an input error."""
    sim = study.simulation
    ref, n_steps, x, xb = _periodic_setup(study, reference)
    params, _, _, _, pbm, _ = study_setup(study)
    drift = math.inf
    for cycle in range(1, sim.max_cycles + 1):
        _cycle_start(x, xb)
        x_all, xb_all, y_all = _run(study, x, xb, ref, n_steps)
        x_end, xb_end = x_all[:, -len(STATE):], xb_all[:, -len(BUS_STATE):]
        done, drift = _cycle_verdict(xb, x_end, xb_end)
        if done:
            return _result(study, ref, params, x, xb, pbm, x_all, xb_all, y_all, n_steps, cycle)
        if not np.all(np.isfinite(x_end)):
            break
        x, xb = np.array(x_end), np.array(xb_end)
    raise InputError(str(study.path), "simulation.max_cycles", f"the DC links did not settle in {sim.max_cycles} cycles "
                     f"(the voltage at a cycle's start still moved by {drift:.3g} V in the last); allowed: more cycles, "
                     f"or a cycle the links can repeat")


def _simulate_periodic_batch(studies: list[Study], runner) -> list[SimulationResult]:
    """Periodic studies of one step simulated together: every unsettled study's next cycle in one lane-parallel
    run (to the longest cycle; each ends at its own), a settled study leaving the batch with its steady cycle.
    The same cycles as :func:`_simulate_periodic` to the last bit; a study that does not settle in its
    max_cycles is run alone there, for its error."""
    setups = [study_setup(st) for st in studies]
    runs = [list(_periodic_setup(st, None)) for st in studies]          # ref, n_steps, x, xb
    results: list[SimulationResult | None] = [None] * len(studies)
    active = list(range(len(studies)))
    h = studies[0].simulation.substep_s
    for cycle in range(1, max(st.simulation.max_cycles for st in studies) + 1):
        active = [k for k in active if cycle <= studies[k].simulation.max_cycles]
        if not active:
            break
        N = max(runs[k][1] for k in active)
        for k in active:
            _cycle_start(runs[k][2], runs[k][3])
        refs = [_reference_channels(studies[k], runs[k][0], N) for k in active]
        outs = runner.simulate([runs[k][2] for k in active], [runs[k][3] for k in active], refs,
                               [setups[k].parameter_matrix for k in active],
                               [setups[k].bus_parameters for k in active], setups[0].membership, h, N)
        still = []
        for j, k in enumerate(active):
            study, (ref, n_steps, x, xb) = studies[k], runs[k]
            n, nb = len(study.axes), len(study.buses)
            x_all, xb_all, y_all = _first_steps([o[j] for o in outs], n, nb, N, n_steps)
            x_end, xb_end = x_all[:, -len(STATE):], xb_all[:, -len(BUS_STATE):]
            done, _ = _cycle_verdict(xb, x_end, xb_end)
            if done:
                params, _, _, _, pbm, _ = setups[k]
                results[k] = _result(study, ref, params, x, xb, pbm, x_all, xb_all, y_all, n_steps, cycle)
            elif np.all(np.isfinite(x_end)):
                runs[k][2], runs[k][3] = np.array(x_end), np.array(xb_end)
                still.append(k)
        active = still
    return [result if result is not None else _simulate_periodic(st, None) for result, st in zip(results, studies)]


def _reference_channels(study: Study, ref: Reference, n_steps: int) -> list[np.ndarray]:
    """The reference channels per controller cycle (position, velocity, acceleration, start trigger, enable;
    REF_CHANNELS), as the lane-parallel run reads them: (cycles, n) or (cycles,) tables, a run longer than a
    table holding its last row; the enable channel for the run's n_steps steps. The same values
    :func:`_reference_matrix` lays out for casadi's step."""
    sim = study.simulation
    enabled = (np.arange(n_steps * sim.substeps) * sim.substep_s >= sim.enable_time_s - 1e-12).astype(float)
    return [np.ascontiguousarray(c, dtype=float)
            for c in (ref.position, ref.velocity, ref.acceleration, ref.tracking, enabled)]


def _reference_matrix(study: Study, ref: Reference, n_steps: int) -> np.ndarray:
    """The step's reference input for n_steps steps from the reference at the controller cycle."""
    sim = study.simulation
    n, ns = len(study.axes), sim.substeps
    needed = n_steps * ns
    # layout per step: n x (REF_CHANNELS * ns), channel-major, substep-minor; steps stacked horizontally.
    # Filled through a (n, steps, channels, ns) view, each channel written once (a reference shorter than
    # the run holds its last sample)
    ref_matrix = np.empty((n, n_steps * REF_CHANNELS * ns))
    view = ref_matrix.reshape(n, n_steps, REF_CHANNELS, ns)
    enabled = (np.arange(needed) * sim.substep_s >= sim.enable_time_s - 1e-12).astype(float)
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
