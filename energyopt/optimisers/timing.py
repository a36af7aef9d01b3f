"""``optimise --vary timing``: the energy-optimal timing of every path move at the study's cycle time.

Each path move's timing budget is its present duration plus its spare dwell (dwell_s - min_dwell_s) and its
share of any extra cycle time (``--max-cycle-time`` beyond the study's own), the shares in proportion to the
moves' present durations; the dwell after it becomes min_dwell_s, so the cycle keeps its length. Candidates,
all simulated in closed loop, with the closed loop deciding:

- the baseline (the study as it is, padded to the cycle time),
- the uniform stretch of each path move into its budget (what a practitioner would do with spare time),
- the energy-optimal timing of each path move in its budget (energy_timing.energy_optimal_sd).

The result is an :class:`energyopt.optimisers.core.OptimisationResult` like the limit optimiser's; its study
re-simulates exactly, and the streams of the optimum are written beside it as CSV files.
"""

from __future__ import annotations

import copy
import dataclasses
import time

from ..errors import ArgumentError, InputError
from ..sim.fast import study_limits
from .core import (OptimisationResult, Report, baseline_and_cycle, cycle_energy, move_budgets,
                   peak_supply_current, reject_periodic, select_closed_loop, study_document)
from ..sim.simulate import simulate
from ..study import Study, study_from_document


#: the report of this kind (core.Report; the registry's Kind carries it)
REPORT = Report("Path timing optimisation", ("path_moves", "candidates"))


def _path_moves(study: Study) -> list[int]:
    return [k for k, move in enumerate(study.document.get("moves", [])) if isinstance(move, dict) and "path" in move]


def _timing_duration(study: Study, k: int) -> float:
    """The present duration of path move k's stream [s] (its ``duration_s``; without the drive latency)."""
    move = study.document["moves"][k]
    if move.get("timing", "time-optimal") != "time-optimal":
        return float(move["duration_s"])
    stream = study.moves[k].setpoints()
    return stream.duration - stream.latency_s


def optimise_timing(study: Study, *, objective: str = "energy", max_cycle_time_s: float | None = None,
                    progress=None) -> OptimisationResult:
    """Energy-optimal timing of the study's path moves at its cycle time (see the module docstring)."""
    if objective != "energy":
        raise ArgumentError("objective", f"is {objective!r}; {{{{vary=timing}}}} minimises the cycle energy; allowed: energy")
    moves = _path_moves(study)
    if not moves:
        raise InputError(str(study.path), "moves", "{{vary=timing}} times path moves (moves with a path); this study "
                         "has none")
    reject_periodic(study, "timing")
    t_start = time.perf_counter()
    sim = study.simulation
    baseline, own_cycle, cycle = baseline_and_cycle(study, max_cycle_time_s, "timing")
    present = {k: _timing_duration(study, k) for k in moves}
    budget = move_budgets(study, present, cycle - own_cycle)

    def variant(timing: str) -> tuple[dict, Study]:
        document = copy.deepcopy(study.document)
        for k in moves:
            document["moves"][k].update(timing=timing, duration_s=budget[k], dwell_s=study.moves[k].min_dwell_s)
        document.setdefault("simulation", {})["min_duration_s"] = sim.start_delay_s + cycle
        return document, study_from_document(document, study.path, study.origins)

    candidates = {}
    padded_doc = copy.deepcopy(study.document)
    padded_doc.setdefault("simulation", {})["min_duration_s"] = sim.start_delay_s + cycle
    candidates["baseline"] = (padded_doc, baseline if cycle <= own_cycle + 1e-9 else
                              simulate(dataclasses.replace(study, simulation=dataclasses.replace(
                                  sim, min_duration_s=sim.start_delay_s + cycle))))
    solve = {}
    for timing in ("uniform", "energy-optimal"):
        clock = time.perf_counter()
        document, candidate = variant(timing)
        solve[timing] = time.perf_counter() - clock
        candidates[timing] = (document, simulate(candidate))
        if progress:
            progress(f"{timing} timing", cycle_energy(candidates[timing][1].summary()), len(candidates), 0.0)
    chosen, (document, optimised) = select_closed_loop(
        "timing", candidates, lambda c: c[1], lambda name, c: cycle_energy(c[1].summary()),
        limit_s=sim.start_delay_s + cycle + sim.step_s + 1e-9)
    figures = {name: {"cycle_energy_j": cycle_energy(r.summary()), "peak_supply_current_a": peak_supply_current(r),
                      "faults": r.summary()["faults"]} for name, (_, r) in candidates.items()}
    stats = {"method": "energy-optimal path timing (second-order cone program, clarabel) against the uniform stretch "
                       "and the baseline, closed loop deciding", "chosen": chosen, "candidates": figures,
             "path_moves": [{"move": k, "present_duration_s": present[k], "duration_s": budget[k],
                             "dwell_s": study.moves[k].min_dwell_s} for k in moves],
             "solve_seconds": solve, "wall_time_s": time.perf_counter() - t_start, "baseline_cycle_time_s": own_cycle}
    limits = study_limits(study)
    # the chosen document as a study file: data-file paths made absolute, the path moves as chosen
    written = study_document(dataclasses.replace(study, document=document), limits, cycle, keep_moves=True)
    optimised_study = study_from_document(document, study.path, study.origins)
    streams = {f"move_{k}_setpoints.csv": optimised_study.moves[k].setpoints().to_csv() for k in moves}
    return OptimisationResult(study=study, objective=objective, weight=0.0, cycle_time_s=cycle, baseline=baseline,
                              optimised=optimised, baseline_limits=limits, limits=limits, optimised_document=written,
                              stats=stats, vary="timing", extra_files=streams, report=REPORT)
