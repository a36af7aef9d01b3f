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
from typing import Any

import casadi as ca
import numpy as np

from ..model.bus import BS, BUS_STATE
from .closed_loop import REF_CHANNELS, STATE, S, ENERGY_STATES, BUS_ENERGY_STATES, FAULT
from .compile import call_in_place
from ..caches import remember
from ..errors import InputError
from .lanes import LANES, compiled_runner
from ..motion.interpolator import Reference
from .result import SimulationResult
from .setup import (SETTLED_V, initial_state, max_samples, reference_channels, reference_for, reference_matrix,
                    step_function, step_key, study_setup)
from ..study import Study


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
        return run_steps(step_function(study), x0, xb0, reference_matrix(study, ref, n_steps), pm, pbm, membership,
                         h, n_steps)
    x_all, xb_all, y_all = runner.simulate([x0], [xb0], [reference_channels(study, ref, n_steps)], [pm], [pbm],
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
                               [reference_channels(st, r, N) for st, r in zip(studies, refs)],
                               [s.parameter_matrix for s in setups], [s.bus_parameters for s in setups],
                               setups[0].membership, sim.substep_s, N)
    else:                       # no C compiler: casadi's map of the step over the scenarios
        runs = _mapped_run(studies[0], setups, [reference_matrix(st, r, N) for st, r in zip(studies, refs)], N)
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
        refs = [reference_channels(studies[k], runs[k][0], N) for k in active]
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


