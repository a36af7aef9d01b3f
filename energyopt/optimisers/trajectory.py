"""``optimise --vary trajectory``: minimum-energy point-to-point trajectories, streamed in CSP mode.

Each chosen positioning move (all of them, or ``moves``) gets a time budget like a path move under
``--vary timing``: its present duration plus its share of the spare dwell and of any extra cycle time
(optimise.move_budgets). In that budget the optimal-control problem of trajectory.py finds the motion of
least DC-side energy (the route and its timing free within the limits), and the move becomes the CSP
stream of that motion. Candidates, all simulated in closed loop, with the closed loop deciding:

- the baseline (the study as it is, padded to the cycle time),
- the uniform stretch of each chosen move into its budget: its v, a, j limits scaled by k, k^2, k^3, which
  slows the drive's own jerk-limited profile by exactly 1/k (what a practitioner does with spare time),
- the minimum-energy trajectories.

The result is an :class:`energyopt.optimisers.core.OptimisationResult` like the other optimisers'; its study
re-simulates exactly, and the optimum's setpoint streams are written beside it.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import multiprocessing
import os
import time

import numpy as np

from ..errors import ArgumentError, InputError, SolverError
from ..sim.fast import study_limits
from .core import (OptimisationResult, Report, baseline_and_cycle, cycle_energy, move_budgets,
                   peak_supply_current, reject_periodic, score, select_closed_loop, stretched, study_document)
from ..sim.setup import axis_parameters
from ..sim.simulate import simulate
from ..stopping import signals_deferred, worker_initializer
from ..model.bus import regeneration_credit_and_voltage
from ..study import Study, initial_positions
from .trajectory_problem import INTERVAL_S, ruckig_rest_to_rest, minimum_energy_trajectory


#: the report of this kind (core.Report; the registry's Kind carries it)
REPORT = Report("Trajectory optimisation", ("trajectory_moves", "candidates"))

def positioning_moves(study: Study, chosen: list[int] | None) -> list[int]:
    """The moves to optimise: ``chosen`` (checked) or every positioning move."""
    positioning = [k for k, move in enumerate(study.moves) if not move.streamed]
    if chosen is None:
        if not positioning:
            raise InputError(str(study.path), "moves", "{{vary=trajectory}} shapes positioning moves (moves with "
                             "targets_rad); this study has none")
        return positioning
    for k in chosen:
        if k not in positioning:
            raise ArgumentError("moves", f"names move {k}; allowed: the study's positioning moves "
                             f"({', '.join(map(str, positioning)) or 'none'})")
    return sorted(set(chosen))


def move_starts(study: Study) -> list[np.ndarray]:
    """Every axis' position when each move starts [rad] (a move leaves its axes at its targets)."""
    q = initial_positions(study).copy()
    names = study.axis_names
    out = []
    for move in study.moves:
        out.append(q.copy())
        for name, target in move.targets.items():
            q[names.index(name)] = target
    return out


def drive_profiles(study: Study, chosen: list[int], starts: list[np.ndarray]) -> dict:
    """The drive's own jerk-limited profile of each chosen move from its start (ruckig): for the uniform stretch
    and as the trajectory problem's warm start."""
    names = study.axis_names
    profiles = {}
    for k in chosen:
        move, columns = study.moves[k], [names.index(a) for a in study.moves[k].targets]
        profiles[k] = ruckig_rest_to_rest(starts[k][columns], np.array([move.targets[names[c]] for c in columns]),
                                          *(np.array([getattr(move, attr)[names[c]] for c in columns])
                                            for attr in ("max_velocity", "max_acceleration", "max_jerk")))
    return profiles


def link_energy(result, study: Study, t0: float, t1: float) -> float:
    """The closed loop's counterpart of the trajectory problem's energy over [t0, t1] [s]: per DC link the
    drives' net DC power plus standby, braking at face value on a diode link (its capacitor) and credited
    at the supply's share otherwise [J]."""
    i0, i1 = (int(round(t / result.step_s)) for t in (t0, t1))
    total = 0.0
    for bus in study.buses:
        members = [k for k, name in enumerate(result.axis_names) if name in bus.axes]
        P = result.power_w[i0 + 1:i1 + 1, members].sum(axis=1) + bus.supply.standby_power_w
        credit = 1.0 if bus.supply.type == "diode" else regeneration_credit_and_voltage(study.buses, bus.axes[0])[0]
        total += float(np.sum(credit * P + (1.0 - credit) * np.maximum(P, 0.0)) * result.step_s)
    return total


def uniform_stretch(study: Study, k: int, budget: float, present: float):
    """Move k with its limits scaled so that the drive's profile takes ``budget`` instead of ``present``."""
    move = study.moves[k]
    return dataclasses.replace(stretched(move, present / budget), dwell_s=move.min_dwell_s)


#: a problem that does not converge is tried once more on a grid this much coarser (fewer, longer intervals)
COARSER_GRID = 2.0


#: processes that solve the moves' problems side by side (None: one per core); the problems are independent and
#: each is solved exactly as alone, so the numbers do not depend on it
WORKERS: int | None = None


def _solve(study: Study, k: int, start, duration_s: float, params: dict, objective: str, weight: float):
    """Move k's minimum-energy trajectory (warm-started from the drive's own profile); if ipopt does not converge,
    once more on a coarser grid (a smaller problem that converges where the fine one stalls); (solution or the
    SolverError of the second attempt, solve time [s])."""
    clock = time.perf_counter()
    try:
        try:
            solution = minimum_energy_trajectory(study, k, start, duration_s, params, objective=objective,
                                                 weight=weight)
        except SolverError:
            solution = minimum_energy_trajectory(study, k, start, duration_s, params,
                                                 interval_s=COARSER_GRID * INTERVAL_S, objective=objective,
                                                 weight=weight)
    except (SolverError, InputError) as exc:       # a SolverError: this move keeps its uniform stretch
        return exc, time.perf_counter() - clock
    return solution, time.perf_counter() - clock


def _solve_move(item: tuple[int, tuple]):
    k, args = item
    return (k, *_solve(*args))


def solve_moves(problems: dict[int, tuple], progress) -> tuple[dict, dict]:
    """Every move's problem, in a process pool when there are several moves and cores (each problem is one
    process's work: the moves of kr10_six_axis take 10-100 s each); (solutions, SolverErrors) by move."""
    workers = min(len(problems), WORKERS or os.cpu_count() or 1)
    if multiprocessing.current_process().daemon:   # inside a pool's worker (a sweep's case): no children allowed
        workers = 1
    solutions, failed = {}, {}
    refused = {}                                   # InputErrors: the study's time is too short for the move

    def record(k, outcome, seconds):
        if isinstance(outcome, InputError):
            refused[k] = outcome
            return
        (failed if isinstance(outcome, SolverError) else solutions)[k] = outcome
        if progress:
            note = f": {outcome.solver} {outcome.status}, keeps its uniform stretch" if k in failed else ""
            energy = math.nan if k in failed else outcome.predicted_energy_j
            progress(f"move {k} trajectory{note}", energy, len(solutions) + len(failed), seconds)
    if workers <= 1:
        for k, args in problems.items():
            record(k, *_solve(*args))
            if refused:
                raise refused[k]
        return solutions, failed
    # a pool's exit terminates its processes: stopped (Ctrl-C, SIGTERM: energyopt.stopping) or on an error, no
    # problem is left running
    # the largest problems first (moving axes x duration), so that the long ones run side by side
    largest = sorted(problems.items(), key=lambda kv: -len(kv[1][0].moves[kv[0]].targets) * kv[1][3])
    with signals_deferred():                       # a stop while the workers are forked waits for the pool
        pool = multiprocessing.get_context("fork").Pool(workers, initializer=worker_initializer)
    with pool:
        for k, outcome, seconds in pool.imap_unordered(_solve_move, largest):
            record(k, outcome, seconds)
    if refused:                                    # the first move's, whatever order the pool finished in
        raise refused[min(refused)]
    return dict(sorted(solutions.items())), dict(sorted(failed.items()))


def optimise_trajectory(study: Study, *, objective: str = "energy", max_cycle_time_s: float | None = None,
                        moves: list[int] | None = None, weight: float = 1.0, progress=None) -> OptimisationResult:
    """Minimum-energy (or least peak supply current, or weighted) trajectories of the study's positioning
    moves at its cycle time (module docstring); candidates are scored like the limit optimiser's, by the
    cycle energy, the peak supply current or E / E0 + weight * I / I0 with the baseline's E0, I0."""
    if objective not in ("energy", "peak-current", "weighted"):
        raise ArgumentError("objective", f"is {objective!r}; allowed: energy, peak-current, weighted")
    chosen = positioning_moves(study, moves)
    reject_periodic(study, "trajectory")
    t_start = time.perf_counter()
    sim = study.simulation
    baseline, own_cycle, cycle = baseline_and_cycle(study, max_cycle_time_s, "trajectory")
    present = {k: baseline.move_ends_s[k] - baseline.move_starts_s[k] for k in chosen}
    budget = move_budgets(study, present, cycle - own_cycle)
    padded = dataclasses.replace(sim, min_duration_s=sim.start_delay_s + cycle)
    starts = move_starts(study)
    params = axis_parameters(study)
    profiles = drive_profiles(study, chosen, starts)
    latency = 2 * sim.bus_cycle_s                  # the stream's cubic fine interpolation (setpoints.py)
    problems = {k: (study, k, starts[k], budget[k] - latency, params, objective, weight) for k in chosen}
    solutions, failed = solve_moves(problems, progress)
    streams = {k: solution.stream(sim.bus_cycle_s) for k, solution in solutions.items()}

    def variant(replace) -> Study:
        new_moves = tuple(replace(k) if k in chosen else move for k, move in enumerate(study.moves))
        return dataclasses.replace(study, moves=new_moves, simulation=padded)

    def uniform_move(k):
        return uniform_stretch(study, k, profiles[k].duration + budget[k] - present[k], profiles[k].duration)

    def stream_move(k):
        if k in failed:
            return uniform_move(k)
        move = study.moves[k]
        return dataclasses.replace(move, targets={a: streams[k].final(c) for c, a in enumerate(streams[k].axes)},
                                   stream=streams[k], dwell_s=move.min_dwell_s)

    candidates = {
        "baseline": baseline if cycle <= own_cycle + 1e-9 else simulate(dataclasses.replace(study, simulation=padded)),
        "uniform": simulate(variant(uniform_move)),
    }
    if solutions:
        candidates["trajectory"] = simulate(variant(stream_move))
    norm = (cycle_energy(baseline.summary()), peak_supply_current(baseline))
    chosen_name, optimised = select_closed_loop("trajectory", candidates, lambda r: r,
                                                lambda name, r: score(r, objective, norm, weight),
                                                limit_s=sim.start_delay_s + cycle + sim.step_s + 1e-9)
    figures = {name: {"cycle_energy_j": cycle_energy(r.summary()), "peak_supply_current_a": peak_supply_current(r),
                      "faults": r.summary()["faults"], "duration_s": r.duration_s} for name, r in candidates.items()}
    per_move = _move_figures(study, chosen, solutions, failed, present, budget, streams, candidates.get("trajectory"))
    stats = {"method": "minimum-energy trajectories (optimal control, casadi Opti + ipopt) against the uniform "
                       "stretch and the baseline, closed loop deciding", "chosen": chosen_name,
             "candidates": figures, "trajectory": per_move, "wall_time_s": time.perf_counter() - t_start,
             "baseline_cycle_time_s": own_cycle}
    limits = study_limits(study)
    written, extra = _written(study, limits, cycle, chosen, chosen_name, solutions, streams, uniform_move)
    return OptimisationResult(study=study, objective=objective, weight=weight, cycle_time_s=cycle, baseline=baseline,
                              optimised=optimised, baseline_limits=limits, limits=limits,
                              optimised_document=copy.deepcopy(written), stats=stats, vary="trajectory",
                              extra_files=extra, report=REPORT)

def _move_figures(study: Study, chosen: list[int], solutions: dict, failed: dict, present: dict, budget: dict,
                  streams: dict, trajectory) -> list[dict]:
    """Per move: its budget and its solve (or why it kept its uniform stretch), the program's predicted energy
    beside the closed loop's (``trajectory``: the run with the trajectories streamed)."""
    per_move = [{"move": k, "present_duration_s": present[k], "budget_s": budget[k], "status": exc.status,
                 "solver": exc.solver, "kept": "uniform stretch"} for k, exc in failed.items()]
    for k in [k for k in chosen if k in solutions]:
        sol = solutions[k]
        t0 = trajectory.move_starts_s[k] + streams[k].latency_s
        closed = link_energy(trajectory, study, t0, t0 + sol.duration_s)
        per_move.append({"move": k, "present_duration_s": present[k], "budget_s": budget[k],
                         "motion_s": float(sol.t[-1]), "intervals": len(sol.jerk), "status": sol.status,
                         "iterations": sol.iterations, "solve_s": sol.solve_s,
                         "warm_start_energy_j": sol.warm_start_energy_j, "predicted_energy_j": sol.predicted_energy_j,
                         "closed_loop_energy_j": closed,
                         "predicted_error_percent": 100.0 * (sol.predicted_energy_j - closed) / abs(closed)
                         if closed else 0.0, "predicted_peak_supply_current_a": sol.predicted_peak_current_a})
    return per_move


def _written(study: Study, limits, cycle: float, chosen: list[int], chosen_name: str, solutions: dict,
             streams: dict, uniform_move) -> tuple[dict, dict]:
    """The optimum as a study document, each move as the chosen candidate runs it (a stream, or the uniform
    stretch's limits), and its setpoint files by name."""
    written = study_document(study, limits, cycle, keep_moves=True)
    extra = {}
    # the written study: each move as the chosen candidate runs it (a stream, or the uniform stretch's limits)
    streamed = [k for k in chosen if k in solutions] if chosen_name == "trajectory" else []
    stretched_moves = [k for k in chosen if k not in streamed] if chosen_name != "baseline" else []
    for k in stretched_moves:
        move = uniform_move(k)
        written["moves"][k].update(max_velocity_rad_s=dict(move.max_velocity),
                                   max_acceleration_rad_s2=dict(move.max_acceleration),
                                   max_jerk_rad_s3=dict(move.max_jerk), dwell_s=move.dwell_s)
    for k in streamed:
        name = f"move_{k}_setpoints.csv"
        written["moves"][k] = {"setpoints": name, "dwell_s": study.moves[k].min_dwell_s,
                               "min_dwell_s": study.moves[k].min_dwell_s}
        extra[name] = streams[k].to_csv()
    return written, extra

