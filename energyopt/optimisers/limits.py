"""Limit optimiser: per-move, per-axis v/a/j limits (and the split of dwell time) that minimise
grid energy and/or peak supply current at a given cycle time.

Search: seeded differential evolution (scipy) over the fast tier (``fast.py``), the whole
population evaluated as one batch; the baseline's own limits are in the first population, so the
search never ends worse than the baseline in the fast tier. Honesty: the best candidates are
re-simulated in closed loop (``simulate``) and the closed-loop numbers decide and are reported;
a candidate whose closed-loop run faults, overruns the cycle time or leaves the current limits
is rejected. Deterministic for a given seed.

Cycle time = time from the first command (after ``start_delay_s``) to the end of the last dwell.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Callable

import numpy as np
from scipy.optimize import differential_evolution

from ..errors import ArgumentError, InputError
from ..sim.fast import FastEvaluator, MoveLimits, moves_with, reference_with, study_limits
from ..motion.interpolator import interpolate, schedule
from ..sim.setup import max_samples
from ..sim.simulate import simulate
from ..study import Study, initial_positions
from .core import (MAX_CANDIDATES_PER_GENERATION, MAX_VARIABLES, OBJECTIVES, OptimisationResult, Report,
                   check_options, cycle_energy, objective_value, peak_supply_current, reject_periodic,
                   select_closed_loop, study_document)


#: the report of this kind (core.Report; the registry's Kind carries it)
REPORT = Report("Limit optimisation", ("limits",), bar="generations")

#: constraint margins in the fast tier (the closed loop needs a little more than the reference)
FAST_MARGIN = 0.95


# --------------------------------------------------------------------------- search space
class SearchSpace:
    """Maps x in [0, 1]^d to limit sets: log-scaled v, a, j per move and axis, plus dwell shares."""

    def __init__(self, study: Study):
        self.study = study
        mech = study.mechanics
        M0 = mech.mass_matrix(initial_positions(study))
        self.entries: list[tuple[int, str, str, float, float]] = []   # (move, axis, kind, lo, hi)
        self.axis_bounds = {}
        for k, axis in enumerate(study.axes):
            dt = axis.drivetrain
            N = abs(dt.gearbox.gear_ratio)
            v_hi = min(float(mech.velocity_limits[k]) or math.inf, dt.motor.max_speed_rad_s / N)
            # the fastest acceleration the torque limit could give the axis' own inertia
            a_hi = dt.torque_limit_nm * N / M0[k, k]
            j_hi = 50.0 * a_hi
            self.axis_bounds[axis.name] = {"velocity": v_hi, "acceleration": a_hi, "jerk": j_hi}
        for m, move in enumerate(study.moves):
            for a in move.targets:
                for kind in ("velocity", "acceleration", "jerk"):
                    hi = self.axis_bounds[a][kind]
                    base = getattr(move, f"max_{kind}")[a]
                    hi = max(hi, base)
                    self.entries.append((m, a, kind, min(0.05 * hi, base), hi))
        self.flexible = [m for m, move in enumerate(study.moves) if move.min_dwell_s < move.dwell_s]
        self.dim = len(self.entries) + len(self.flexible)

    def encode(self, limits: tuple[MoveLimits, ...]) -> np.ndarray:
        """A limit set as the search's decision vector (log-scaled limits, dwell shares) in [0, 1]."""
        x = []
        for m, a, kind, lo, hi in self.entries:
            value = getattr(limits[m], f"max_{kind}")[a]
            x.append(math.log(value / lo) / math.log(hi / lo))
        moves = self.study.moves
        slack = sum(limits[m].dwell_s - moves[m].min_dwell_s for m in self.flexible)
        for m in self.flexible:
            x.append((limits[m].dwell_s - moves[m].min_dwell_s) / slack if slack > 0 else 0.5)
        return np.clip(np.array(x), 0.0, 1.0)

    def _limits(self, x: np.ndarray, dwells: list[float]) -> tuple[MoveLimits, ...]:
        values = [dict(max_velocity={}, max_acceleration={}, max_jerk={}) for _ in self.study.moves]
        for (m, a, kind, lo, hi), xi in zip(self.entries, x[:len(self.entries)]):
            values[m][f"max_{kind}"][a] = lo * (hi / lo) ** float(xi)
        return tuple(MoveLimits(dwell_s=dwells[m], **values[m]) for m in range(len(self.study.moves)))

    def tightest(self, x: np.ndarray):
        """Limits of x with the minimal dwells, their ruckig trajectories and the cycle time [s] they need."""
        study = self.study
        sim = study.simulation
        minimal = self._limits(x, [move.min_dwell_s for move in study.moves])
        trajectories = interpolate(study.axis_names, initial_positions(study), moves_with(study, minimal),
                                   str(study.path))
        _, _, finish = schedule([t.duration for _, t in trajectories], [l.dwell_s for l in minimal],
                                sim.start_delay_s, sim.bus_cycle_s)
        return minimal, trajectories, finish - sim.start_delay_s

    def decode(self, x: np.ndarray, cycle_time_s: float, sample_s: float, sample: bool = True):
        """Limits and reference for x, with the dwell slack spread so the cycle takes ``cycle_time_s``.

        Returns (limits, reference, overrun_s); overrun > 0 when even the minimal dwells do not fit
        (then the reference is None unless ``sample``)."""
        study = self.study
        sim = study.simulation
        minimal, trajectories, used = self.tightest(x)
        # each command waits for a bus cycle: keep that much reserve when spreading the slack
        slack = cycle_time_s - used - len(study.moves) * sim.bus_cycle_s
        if slack < 0:
            ref = reference_with(study, minimal, sample_s, trajectories=trajectories) if sample else None
            return minimal, ref, -slack
        shares = np.array(x[len(self.entries):], dtype=float)
        if shares.size and shares.sum() > 0:
            shares = shares / shares.sum()
        else:
            shares = np.full(len(self.flexible), 1.0 / max(len(self.flexible), 1))
        dwell = [move.min_dwell_s for move in study.moves]
        for share, m in zip(shares, self.flexible):
            dwell[m] += share * slack
        limits = tuple(dataclasses.replace(minimal[m], dwell_s=dwell[m]) for m in range(len(study.moves)))
        ref = reference_with(study, limits, sample_s, min_duration_s=sim.start_delay_s + cycle_time_s,
                             trajectories=trajectories)
        # the run ends on a whole sample: compare with the sampled end of the cycle
        target = math.ceil((sim.start_delay_s + cycle_time_s) / sample_s - 1e-9) * sample_s
        overrun = ref.duration_s - target
        return limits, ref, max(overrun - 1e-9, 0.0)


def study_with(study: Study, limits: tuple[MoveLimits, ...], cycle_time_s: float) -> Study:
    """The study with these limits and dwells, padded to the cycle time (a periodic study: that cycle time)."""
    moves = tuple(dataclasses.replace(move, max_velocity=l.max_velocity, max_acceleration=l.max_acceleration,
                                      max_jerk=l.max_jerk, dwell_s=l.dwell_s) for move, l in zip(study.moves, limits))
    if study.simulation.cycle_time_s is not None:
        return dataclasses.replace(study, moves=moves, simulation=dataclasses.replace(study.simulation,
                                                                                      cycle_time_s=cycle_time_s))
    sim = dataclasses.replace(study.simulation, min_duration_s=study.simulation.start_delay_s + cycle_time_s)
    return dataclasses.replace(study, moves=moves, simulation=sim)


def _check_search_size(study: Study, space: SearchSpace, population: int, cycle_time_s: float) -> None:
    """Bounds before work: variables, candidates per generation and the memory of one generation's batch."""
    if space.dim > MAX_VARIABLES:
        raise InputError(str(study.path), "moves", f"the search has {space.dim} decision variables (3 per moving axis "
                         f"and move, plus dwell shares); allowed: at most {MAX_VARIABLES} (optimise fewer moves)")
    candidates = max(population, 5) * space.dim
    if candidates > MAX_CANDIDATES_PER_GENERATION:
        raise ArgumentError("population", f"gives {candidates} candidates per generation ({space.dim} variables); "
                         f"allowed: at most {MAX_CANDIDATES_PER_GENERATION}")
    sim = study.simulation
    longest = max_samples(study, sim.substep_s) * sim.substep_s - sim.start_delay_s   # of one closed-loop run
    if cycle_time_s > longest:
        raise ArgumentError("max_cycle_time_s", f"is {cycle_time_s:.6g} s; allowed: at most {longest:.6g} s for this "
                            "study (the memory limit of one closed-loop run, docs/study-format.md)")


# --------------------------------------------------------------------------- optimiser
class _Problem:
    """Vectorised objective over the fast tier, with a record of every evaluation."""

    def __init__(self, study, space, evaluator, cycle_time_s, objective, weight, norm):
        self.study, self.space, self.evaluator = study, space, evaluator
        self.cycle_time_s, self.objective, self.weight, self.norm = cycle_time_s, objective, weight, norm
        self.records: list[tuple[np.ndarray, float, float, float, bool]] = []
        self.evaluations = 0

    def score(self, energy, current):
        return objective_value(self.objective, energy, current, self.norm, self.weight)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(X.T).T if X.ndim == 1 else X
        cols = X.shape[1]
        decoded = [self.space.decode(X[:, c], self.cycle_time_s, self.evaluator.sample_s, sample=False)
                   for c in range(cols)]
        self.evaluations += cols
        overrun = np.array([d[2] for d in decoded])
        fits = np.nonzero(overrun <= 0)[0]           # only candidates that meet the cycle time are evaluated
        energy, current = np.full(cols, np.inf), np.full(cols, np.inf)
        violation = overrun.copy()
        if fits.size:
            fast = self.evaluator.evaluate([decoded[c][1] for c in fits])
            violation[fits] = (np.clip(fast.current_ratio - FAST_MARGIN, 0, None)
                               + np.clip(fast.torque_ratio - FAST_MARGIN, 0, None)
                               + np.clip(fast.voltage_ratio - FAST_MARGIN, 0, None)
                               + np.clip(fast.speed_ratio - 1.0, 0, None))
            energy[fits], current[fits] = fast.cycle_energy_j, fast.peak_supply_current_a
        feasible = violation <= 0
        score = np.where(feasible, self.score(energy, current), 10.0 + 10.0 * violation)
        for c in range(cols):
            self.records.append((X[:, c].copy(), float(score[c]), float(energy[c]), float(current[c]), bool(feasible[c])))
        return score


def _search(problem: _Problem, x0: np.ndarray, seed: int, population: int, generations: int,
            progress: Callable | None) -> dict[str, Any]:
    dim = problem.space.dim
    rng = np.random.default_rng(seed)
    pop = max(population, 5) * dim
    init = rng.random((pop, dim))
    init[0] = x0
    t0 = time.perf_counter()
    state = {"generation": 0}

    def callback(intermediate_result):
        state["generation"] += 1
        if progress:
            progress(state["generation"], float(intermediate_result.fun), problem.evaluations, time.perf_counter() - t0)

    result = differential_evolution(problem, bounds=[(0.0, 1.0)] * dim, init=init, seed=seed, maxiter=generations,
                                    tol=0.0, atol=0.0, polish=False, vectorized=True, updating="deferred",
                                    mutation=(0.5, 1.0), recombination=0.8, callback=callback)
    return {"method": "scipy differential_evolution (vectorised over the fast tier)", "seed": seed,
            "population": pop, "generations": int(result.nit), "candidates_evaluated": problem.evaluations,
            "fast_tier_seconds": time.perf_counter() - t0, "converged": bool(result.success),
            "message": str(result.message), "best_fast_objective": float(result.fun), "x": result.x}


def _closed_loop_candidates(study, problem, cycle_time_s, top):
    """Re-simulate the best distinct fast-tier candidates in closed loop: (score, valid, limits, result)."""
    records = sorted((r for r in problem.records if r[4]), key=lambda r: r[1])
    chosen, seen = [], []
    for x, *_ in records:
        if any(np.max(np.abs(x - s)) < 1e-3 for s in seen):
            continue
        seen.append(x)
        chosen.append(x)
        if len(chosen) >= top:
            break
    tried = []
    for x in chosen:
        limits, ref, overrun = problem.space.decode(x, cycle_time_s, problem.evaluator.sample_s)
        result = simulate(study_with(study, limits, cycle_time_s))
        summary = result.summary()
        ok = (not summary["faults"] and result.duration_s <= study.simulation.start_delay_s + cycle_time_s
              + study.simulation.step_s + 1e-9)
        score = problem.score(cycle_energy(summary), peak_supply_current(result))
        tried.append((score, ok, limits, result))
    return tried


def optimise(study: Study, *, objective: str = "energy", max_cycle_time_s: float | None = None, weight: float = 1.0,
             pareto: bool = False, seed: int = 0, population: int = 8, generations: int = 40, closed_loop_top: int = 5,
             progress: Callable | None = None) -> OptimisationResult:
    """Choose per-move, per-axis limits (and dwell split) for the objective at the cycle time.

    Parameters
    ----------
    objective :
        ``"energy"`` (cycle grid energy [J]), ``"peak-current"`` (peak supply current [A]) or
        ``"weighted"``: E/E_0 + weight * I/I_0 (both relative to the baseline).
    max_cycle_time_s :
        Cycle time to meet [s]; default: the study's own (same cycle time, less energy).
    pareto :
        Also compute the front energy <-> peak supply current <-> cycle time (closed-loop points).
    seed, population, generations :
        Differential evolution settings (population = ``population`` x number of variables).
    progress :
        ``callable(generation, best, evaluations, elapsed_s)``, e.g. :func:`energyopt.progress.optimiser_progress`.
    """
    _check_study(study, objective, seed=seed, population=population, generations=generations,
                 max_cycle_time_s=max_cycle_time_s, weight=weight)
    t_start = time.perf_counter()
    baseline_limits = study_limits(study)
    baseline = simulate(study)
    # the cycle: of a periodic study its cycle_time_s (the moves and dwells may take all of it), else the run
    # from the first command to the end of the last dwell
    periodic = study.simulation.cycle_time_s is not None
    own_cycle = study.simulation.cycle_time_s if periodic else baseline.duration_s - study.simulation.start_delay_s
    cycle_time_s = own_cycle if max_cycle_time_s is None else float(max_cycle_time_s)
    space = SearchSpace(study)
    _check_search_size(study, space, population, max(cycle_time_s, own_cycle))
    evaluator = FastEvaluator(study)
    # fastest possible cycle: every limit at its bound, minimal dwells
    _, _, fastest_cycle = space.tightest(np.ones(space.dim))
    if not cycle_time_s > 0 or fastest_cycle > cycle_time_s + 1e-9:
        raise ArgumentError("max_cycle_time_s",
                            f"a cycle time of {cycle_time_s:.3f} s cannot be met: even at the drives' limits with the "
                         f"minimal dwells the sequence takes {fastest_cycle:.3f} s; allowed: >= {fastest_cycle:.3f} s")
    base_summary = baseline.summary()
    norm = (max(cycle_energy(base_summary), 1e-9), max(peak_supply_current(baseline), 1e-9))
    problem = _Problem(study, space, evaluator, cycle_time_s, objective, weight, norm)
    x0 = space.encode(baseline_limits)
    stats = _search(problem, x0, seed, population, generations, progress)
    tried = _closed_loop_candidates(study, problem, cycle_time_s, closed_loop_top)
    limits, optimised = _chosen(study, problem, tried, baseline, baseline_limits, cycle_time_s, own_cycle)
    stats.pop("x")
    stats.update({"closed_loop_candidates": len(tried), "closed_loop_valid": sum(1 for t in tried if t[1]),
                  "wall_time_s": time.perf_counter() - t_start,
                  "fastest_cycle_time_s": fastest_cycle, "baseline_cycle_time_s": own_cycle})
    front = pareto_front(study, space, evaluator, own_cycle, fastest_cycle, norm, seed, progress) if pareto else []
    return OptimisationResult(study=study, objective=objective, weight=weight, cycle_time_s=cycle_time_s,
                              baseline=baseline, optimised=optimised, baseline_limits=baseline_limits, limits=limits,
                              optimised_document=study_document(study, limits, cycle_time_s), stats=stats, pareto=front,
                              report=REPORT)


def _check_study(study: Study, objective: str, **options) -> None:
    """The objective, the options and the study fit the limit optimiser (positioning moves, one move list)."""
    if objective not in OBJECTIVES:
        raise ArgumentError("objective", f"is {objective!r}; allowed: {', '.join(OBJECTIVES)}")
    check_options(**options)
    if not study.moves:
        raise InputError(str(study.path), "moves", "the study has no moves to optimise")
    streamed = [k for k, move in enumerate(study.moves) if move.streamed]
    if streamed:
        raise InputError(str(study.path), f"moves[{streamed[0]}]", "the limit optimiser chooses the limits of "
                         "positioning moves; this move is a setpoint stream (CSP) or a path; allowed: a study whose "
                         "moves all have targets_rad (path moves are timed by {{vary=timing}})")
    reject_periodic(study, "limits")


def _chosen(study: Study, problem, tried: list, baseline, baseline_limits, cycle_time_s: float, own_cycle: float):
    """The closed loop's choice among the re-simulated candidates and the study's own limits (with the extra
    time as dwell: if nothing beats them in closed loop, that is the honest answer): (limits, result)."""
    candidates = {f"candidate {k + 1}": (score, limits, result) if ok else (score, limits, None)
                  for k, (score, ok, limits, result) in enumerate(tried)}
    if cycle_time_s >= own_cycle - 1e-9:
        padded = baseline if cycle_time_s <= own_cycle + 1e-9 else simulate(study_with(study, baseline_limits, cycle_time_s))
        candidates["baseline"] = (problem.score(cycle_energy(padded.summary()), peak_supply_current(padded)),
                                  baseline_limits, padded)
    _, (_, limits, optimised) = select_closed_loop("limits", candidates, lambda c: c[2], lambda name, c: c[0])
    return limits, optimised


def pareto_front(study, space, evaluator, own_cycle, fastest_cycle, norm, seed, progress, points: int = 8):
    """Non-dominated (cycle energy, peak supply current, cycle time) points, each re-simulated in closed loop."""
    shortest = max(1.05 * fastest_cycle, 0.8 * own_cycle)
    cycles = sorted({own_cycle, 0.5 * (own_cycle + shortest), shortest})
    records = []
    for cycle in cycles:
        for objective, weight in (("energy", 0.0), ("weighted", 1.0), ("peak-current", 0.0)):
            problem = _Problem(study, space, evaluator, cycle, objective, weight, norm)
            _search(problem, space.encode(study_limits(study)), seed, 5, 12, None)
            records += [(r[0], r[2], r[3], cycle) for r in problem.records if r[4]]
            if progress:
                progress(f"pareto {objective} at {cycle:.3f} s", min(r[1] for r in problem.records),
                         problem.evaluations, 0.0)
    pts = np.array([[e, i, c] for _, e, i, c in records])
    order = np.argsort(pts[:, 0])
    front_idx = []
    for k in order:
        dominated = np.any(np.all(pts <= pts[k], axis=1) & np.any(pts < pts[k], axis=1))
        if not dominated:
            front_idx.append(k)
    if len(front_idx) > points:
        front_idx = [front_idx[int(round(j))] for j in np.linspace(0, len(front_idx) - 1, points)]
    front = []
    for k in front_idx:
        x, _, _, cycle = records[k]
        limits, _, _ = space.decode(x, cycle, evaluator.sample_s)
        result = simulate(study_with(study, limits, cycle))
        summary = result.summary()
        front.append({"cycle_time_s": cycle, "cycle_energy_j": cycle_energy(summary),
                      "peak_supply_current_a": peak_supply_current(result), "faults": summary["faults"],
                      "fast_cycle_energy_j": float(pts[k, 0]), "fast_peak_supply_current_a": float(pts[k, 1])})
    return front
