"""``optimise --vary trajectory,sequence``: a cell's positioning moves become minimum-energy trajectories inside
their sequence's time, and the sequences' offsets are searched again for the new power profiles.

Each sequence's spare time (the cycle minus its own span: moves back to back with their dwells, less the
stream's two bus cycles of latency) plus its moves' spare dwell (dwell_s - min_dwell_s) is shared among its
positioning moves in proportion to their present durations (core.move_budgets). In that budget each move gets
the optimal-control problem of trajectory_problem.py (the other mechanisms held: they meet this one only on
the DC link, where the sequence search places them). Three motions are sequenced (sequence.py) and simulated
in closed loop, and the closed loop decides:

- the study's own motion (``--vary sequence`` alone),
- the uniform stretch of each move into its budget (v, a, j limits times k, k^2, k^3: the practitioner's
  stretch into spare time, per move),
- the minimum-energy trajectories (a move whose problem ipopt does not solve keeps its uniform stretch).

Precedence (``after``) and the cycle time hold in every candidate: the sequence search treats precedence as
a constraint, and each sequence's budgets fit its cycle. The trajectories do not depend on the offsets (each
move's problem sees its own mechanism), so one round of motion then sequencing is the fixed point; with the
hardware decision, the composition (compose.py) alternates.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from typing import Any

from ..errors import InputError, SolverError
from ..study import Study, study_from_document
from ..sim.setup import axis_parameters
from .core import (OptimisationResult, Report, cycle_energy, move_budgets, peak_supply_current, score,
                   select_closed_loop)
from .sequence import rigid_schedule, optimise_sequence
from .trajectory import drive_profiles, move_starts, solve_moves, uniform_stretch

#: the reports of this module's kinds (core.Report; the registry's Kinds carry them)
TRAJECTORY_REPORT = Report("Trajectories and sequencing", ("sequences",))
TIMING_REPORT = Report("Path timing and sequencing", ("sequences",))


def cell_budgets(study: Study) -> tuple[dict[int, float], dict[int, float]]:
    """Per positioning move of the cell: (its present duration, its budget) [s] (module docstring)."""
    starts, ends = rigid_schedule(study)
    present, budgets = {}, {}
    for seq in study.sequences:
        chosen = [k for k in seq.moves if not study.moves[k].streamed]
        if not chosen:
            continue
        own = {k: ends[k] - starts[k] for k in chosen}
        present.update(own)
        budgets.update(move_budgets(study, own, _spare_s(study, seq, starts, ends, len(chosen))))
    return present, budgets


def _spare_s(study: Study, seq, starts, ends, moves: int) -> float:
    """A sequence's spare time in the cycle [s]: the cycle minus its own span, less two bus cycles of stream
    latency per shaped move."""
    last = seq.moves[-1]
    span = ends[last] + study.moves[last].dwell_s - starts[seq.moves[0]]
    return max(0.0, study.simulation.cycle_time_s - span - 2.0 * study.simulation.bus_cycle_s * moves)


def _require_cell(study: Study, vary: str, single: str) -> None:
    if len(study.sequences) < 2 or study.simulation.cycle_time_s is None:
        raise InputError(str(study.path), "sequences", f"{{{{vary={vary}}}}} shapes the moves of a cell's parallel "
                         f"sequences; this study has {len(study.sequences)}; allowed: a study with two or more "
                         f"[sequences.<name>] (a move list: {{{{vary={single}}}}})")


def _as_written(study: Study, objective: str, weight: float, seed: int):
    """The sequencing of the study's own motion (a candidate), its baseline and the objective's norm."""
    result = optimise_sequence(study, objective=objective, weight=weight, seed=seed)
    return result, result.baseline, (cycle_energy(result.baseline.summary()), peak_supply_current(result.baseline))


def _figures(runs: dict[str, Any]) -> dict[str, dict]:
    """Each motion's closed-loop figures after sequencing (or why it was not a candidate)."""
    return {n: ({"cycle_energy_j": cycle_energy(r.optimised.summary()),
                 "peak_supply_current_a": peak_supply_current(r.optimised),
                 "chopper_energy_j": float(sum(b.energies["e_chopper"][-1] for b in r.optimised.bus_series)),
                 "offsets_s": r.stats["sequence"]["offsets_s"]}
                if isinstance(r, OptimisationResult) else {"refused": getattr(r, "problem", str(r))})
            for n, r in runs.items()}


def optimise_cell_trajectory(study: Study, *, objective: str = "energy", weight: float = 1.0, seed: int = 0,
                             progress=None) -> OptimisationResult:
    """Minimum-energy trajectories of a cell's positioning moves with the sequences' offsets (module docstring)."""
    _require_cell(study, "trajectory,sequence", "trajectory")
    t_start = time.perf_counter()
    motion_objective = "energy" if objective == "cost" else objective
    as_written, baseline, norm = _as_written(study, motion_objective, weight, seed)
    present, budget = cell_budgets(study)
    chosen = sorted(present)
    starts = move_starts(study)
    profiles = drive_profiles(study, chosen, starts)
    latency = 2 * study.simulation.bus_cycle_s
    params = axis_parameters(study)
    problems = {k: (study, k, starts[k], budget[k] - latency, params, motion_objective, weight) for k in chosen}
    solutions, failed = solve_moves(problems, progress)
    streams = {k: s.stream(study.simulation.bus_cycle_s) for k, s in solutions.items()}

    def uniform(k):
        return uniform_stretch(study, k, profiles[k].duration + budget[k] - present[k], profiles[k].duration)

    def streamed(k):
        if k in failed:
            return uniform(k)
        return dataclasses.replace(study.moves[k], targets={a: streams[k].final(c) for c, a in enumerate(streams[k].axes)},
                                   stream=streams[k], dwell_s=study.moves[k].min_dwell_s)

    def variant(replace):
        return dataclasses.replace(study, moves=tuple(replace(k) if k in present else m
                                                      for k, m in enumerate(study.moves)))

    runs = {"study's motion": (as_written, {})}
    for name, replace, patch in (("uniform stretch", uniform, {k: "uniform" for k in chosen}),
                                 ("trajectories", streamed, {k: "uniform" if k in failed else "stream" for k in chosen})):
        if name == "trajectories" and not solutions:
            continue
        try:
            runs[name] = (optimise_sequence(variant(replace), objective=motion_objective, weight=weight, seed=seed),
                          patch)
        except InputError as exc:                  # the stretched sequences do not fit the cycle: not a candidate
            runs[name] = (exc, patch)
        if progress:
            progress(f"{name} sequenced", math.nan, len(runs), time.perf_counter() - t_start)
    best, (result, patch) = select_closed_loop(
        "trajectory,sequence", runs, lambda r: r[0].optimised if isinstance(r[0], OptimisationResult) else None,
        lambda n, r: score(r[0].optimised, motion_objective, norm, weight))
    written, extra = cell_document(study, result, patch, uniform, streams)
    figures = _figures({n: r for n, (r, _) in runs.items()})
    per_move = [{"move": k, "present_duration_s": present[k], "budget_s": budget[k],
                 "status": solutions[k].status if k in solutions else failed[k].status,
                 "predicted_energy_j": solutions[k].predicted_energy_j if k in solutions else None,
                 "solve_s": solutions[k].solve_s if k in solutions else None} for k in chosen]
    stats = dict(result.stats)
    stats.update({"method": "minimum-energy trajectories (casadi + ipopt) in each sequence's spare time against the "
                            "uniform stretch and the study's motion, each sequenced again; " + result.stats["method"],
                  "chosen_motion": best, "motions": figures, "trajectory": per_move,
                  "wall_time_s": time.perf_counter() - t_start})
    return OptimisationResult(study=study, objective=objective, weight=weight, cycle_time_s=result.cycle_time_s,
                              baseline=baseline, optimised=result.optimised, baseline_limits=result.baseline_limits,
                              limits=result.limits, optimised_document=written, stats=stats, vary="trajectory,sequence",
                              extra_files=extra, report=TRAJECTORY_REPORT)


def cell_document(study: Study, result: OptimisationResult, patch: dict[int, str], uniform, streams):
    """The sequencing optimum's document with each patched move as it ran: a uniform stretch's limits, or a
    setpoint file (written beside the study); (document, files)."""
    doc = copy.deepcopy(result.optimised_document)
    order = result.stats["sequence"]["order"]
    extra = {}
    for seq in study.sequences:
        tables = doc["sequences"][seq.name]["moves"]
        for k, name in zip(seq.moves, seq.names):
            if k not in patch:
                continue
            table = tables[order[seq.name].index(name)]
            move = study.moves[k]
            if patch[k] == "uniform":
                m = uniform(k)
                table.update(max_velocity_rad_s=dict(m.max_velocity), max_acceleration_rad_s2=dict(m.max_acceleration),
                             max_jerk_rad_s3=dict(m.max_jerk), dwell_s=m.dwell_s)
                continue
            file = f"{seq.name}_{name}_setpoints.csv"
            keep = {key: table[key] for key in ("name", "after", "after_delay_s") if key in table}
            table.clear()
            table.update(keep, setpoints=file, dwell_s=move.min_dwell_s, min_dwell_s=move.min_dwell_s)
            extra[file] = streams[k].to_csv()
    return doc, extra


def _cell_path_moves(study: Study) -> dict[int, tuple[str, int]]:
    """The cell's path moves: flat index -> (sequence, position in its table of moves)."""
    out = {}
    for seq in study.sequences:
        tables = study.document["sequences"][seq.name]["moves"]
        for i, k in enumerate(seq.moves):
            if isinstance(tables[i], dict) and "path" in tables[i]:
                out[k] = (seq.name, i)
    return out


def optimise_cell_timing(study: Study, *, objective: str = "energy", weight: float = 1.0, seed: int = 0,
                         progress=None) -> OptimisationResult:
    """``--vary timing,sequence``: the cell's path moves timed energy-optimally in their sequence's spare time
    (each sequence's budgets as for its positioning moves under trajectory,sequence, energy_timing.energy_optimal_sd
    in each), the offsets searched again; against the uniform stretch of each path move into its budget and the
    study's own timing, each sequenced, the closed loop deciding."""
    _require_cell(study, "timing,sequence", "timing")
    paths = _cell_path_moves(study)
    if not paths:
        raise InputError(str(study.path), "sequences", "{{vary=timing,sequence}} times path moves (moves with a path); "
                         "this cell has none; allowed: a cell with path moves, or {{vary=trajectory,sequence}}")
    t_start = time.perf_counter()
    motion_objective = "energy" if objective == "cost" else objective
    as_written, baseline, norm = _as_written(study, motion_objective, weight, seed)
    budget = _path_budgets(study, paths)
    runs = {"study's timing": as_written}
    for timing in ("uniform", "energy-optimal"):
        document = copy.deepcopy(study.document)
        for k, (name, i) in paths.items():
            document["sequences"][name]["moves"][i].update(timing=timing, duration_s=budget[k],
                                                          dwell_s=study.moves[k].min_dwell_s)
        try:
            variant = study_from_document(document, study.path, study.origins)
            runs[timing] = optimise_sequence(variant, objective=motion_objective, weight=weight, seed=seed)
        except (InputError, SolverError) as exc:   # the timing cannot be planned in its budget: not a candidate
            runs[timing] = exc
        if progress:
            progress(f"{timing} timing sequenced", math.nan, len(runs), time.perf_counter() - t_start)
    best, result = select_closed_loop(
        "timing,sequence", runs, lambda r: r.optimised if isinstance(r, OptimisationResult) else None,
        lambda n, r: score(r.optimised, motion_objective, norm, weight))
    figures = _figures(runs)
    stats = dict(result.stats)
    stats.update({"method": "energy-optimal path timing (clarabel) in each sequence's spare time against the uniform "
                            "stretch and the study's timing, each sequenced again; " + result.stats["method"],
                  "chosen_motion": best, "motions": figures,
                  "path_moves": [{"move": k, "sequence": name, "duration_s": budget[k]} for k, (name, _) in paths.items()],
                  "wall_time_s": time.perf_counter() - t_start})
    return OptimisationResult(study=study, objective=objective, weight=weight, cycle_time_s=result.cycle_time_s,
                              baseline=baseline, optimised=result.optimised, baseline_limits=result.baseline_limits,
                              limits=result.limits, optimised_document=result.optimised_document, stats=stats,
                              vary="timing,sequence", report=TIMING_REPORT)


def _path_budgets(study: Study, paths: dict[int, tuple[str, int]]) -> dict[int, float]:
    """Each path move's timing budget [s]: its present duration plus its share of its sequence's spare time."""
    starts, ends = rigid_schedule(study)
    budgets = {}
    for seq in study.sequences:
        chosen = [k for k in seq.moves if k in paths]
        if not chosen:
            continue
        present = {}
        for k in chosen:
            stream = study.moves[k].setpoints()
            present[k] = stream.duration - stream.latency_s
        budgets.update(move_budgets(study, present, _spare_s(study, seq, starts, ends, len(chosen))))
    return budgets
