"""Compositions with the power-saving modes: ``--vary limits,standby``, ``trajectory,standby``,
``hardware,trajectory,sequence,standby``, ... — the motion (and what else the other kind decides) and the modes of
the dwells decided together (docs/standby.md).

The trade-off is real: a slower move leaves a shorter dwell to rest in, and the motion kinds spend the spare time
(a move's dwell beyond its ``min_dwell_s``, a cell sequence's slack in the cycle) on slower moves by their own
measure, which knows no rests. So the split of the spare time between moving and resting is searched: the other
kind runs with all of it (as alone), with half and with a quarter of it (the rest kept in the dwells: the moves' least
dwells raised, a sequence's slack made part of its last dwell), each time on the study with the modes already
chosen (its closed-loop runs rest; a kind that also decides the hardware runs its motion part there, on the
hardware it chose alone, and the hardware is chosen again for that motion), and the modes are decided again for
each optimum. The written optimum keeps
the study's own least dwells (the process' times). Every stage's optimum is a candidate (loaded back as a study,
so it re-simulates as written), the closed loop decides; the steps are ``stats["steps"]``: one change at a time,
the same cycle time.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from ..errors import InputError, SolverError
from ..study import Study
from .compose import Scorer, Stages, step_row
from .core import OptimisationResult, Report
from .hardware import optimise_hardware, with_hardware
from .sequence import rigid_schedule
from .standby import optimise_standby, schedule_rows


#: the shares of the spare time the other kind may spend on the moves, besides all of it (the kind alone)
SHARES = (0.5, 0.25)


def spare_share_study(study: Study, share: float) -> Study:
    """The study with only ``share`` of its spare time open to the moves: each move's least dwell raised to
    dwell - share (dwell - least dwell); in a cell each sequence's slack in the cycle (1 - share) made part of its
    last move's dwell (the motion as before: the sequence waits there either way)."""
    changes: dict[str, Any] = {}
    if not study.sequences:
        for k, move in enumerate(study.moves):
            changes[f"moves.{k}.min_dwell_s"] = move.dwell_s - share * (move.dwell_s - move.min_dwell_s)
        return study.with_changes(changes)
    starts, ends = rigid_schedule(study)
    cycle = float(study.simulation.cycle_time_s or 0.0)
    for seq in study.sequences:
        last = seq.moves[-1]
        slack = max(0.0, cycle - (ends[last] + study.moves[last].dwell_s - starts[seq.moves[0]]))
        for i, k in enumerate(seq.moves):
            move = study.moves[k]
            extra = (1.0 - share) * slack if k == last else 0.0
            if extra:
                changes[f"sequences.{seq.name}.moves.{i}.dwell_s"] = move.dwell_s + extra
            changes[f"sequences.{seq.name}.moves.{i}.min_dwell_s"] = (move.dwell_s + extra
                                                                      - share * (move.dwell_s - move.min_dwell_s))
    return study.with_changes(changes)


def with_least_dwells(result: OptimisationResult, study: Study) -> OptimisationResult:
    """The result with its optimum's least dwells back at the study's own (the process' times; never above the
    optimum's dwells), the moves as the optimum has them."""
    document = copy.deepcopy(result.optimised_document)
    if study.sequences:                  # a sequence's moves by name (the sequencing may reorder free moves)
        tables = [(t, study.moves[seq.moves[list(seq.names).index(t["name"])]] if "name" in t else study.moves[k])
                  for seq in study.sequences for t, k in zip(document["sequences"][seq.name]["moves"], seq.moves)]
    else:
        tables = list(zip(document["moves"], study.moves))
    for table, move in tables:
        table["min_dwell_s"] = min(move.min_dwell_s, float(table.get("dwell_s", move.dwell_s)))
    return dataclasses.replace(result, optimised_document=document)


def _motion_stage(motion: Callable[..., OptimisationResult], study: Study, resting: Study, moved: Study, share: float,
                  objective: str, options: dict[str, Any]) -> OptimisationResult:
    """A share's stage of a composition with the hardware: its motion part alone, on the resting study with the
    hardware the composition chose alone (``moved``), with the options the motion kind takes."""
    chosen = with_hardware(resting, {link: moved.hardware.fitted[link] for link in study.hardware.links})
    taken = inspect.signature(motion).parameters
    return motion(spare_share_study(chosen, share), objective="energy" if objective == "cost" else objective,
                  **{k: v for k, v in options.items() if k in taken})


def _stats(other_name: str, steps: list, skipped: dict, chosen_name: str, chosen_study: Study,
           chosen: OptimisationResult, alone: OptimisationResult) -> dict[str, Any]:
    """The composition's statistics: its method, the steps one change at a time, the modes chosen and their schedule,
    the rule of thumb, and the hardware and cost of the chosen stage where it decided them."""
    shares = " and ".join(f"{s:.0%}" for s in SHARES)
    stats = {"method": f"the power-saving modes and {other_name} each alone on the study as written, and the modes for "
                       f"{other_name}'s optimum; {other_name} again with {shares} of the spare time on the study with "
                       "the modes (its closed-loop runs resting), the modes again for each optimum; every optimum a "
                       "candidate, the closed loop deciding",
             "chosen": chosen_name, "steps": steps, "stages_not_possible": skipped,
             "standby": chosen_study.standby.to_table(), "schedule": schedule_rows(chosen.optimised),
             "rule_of_thumb": alone.stats["rule_of_thumb"], "figures": {"baseline": alone.stats["figures"]["baseline"]}}
    for key in ("hardware", "baseline_hardware", "cost", "payback"):
        if key in chosen.stats:
            stats[key] = chosen.stats[key]
    return stats


def composed_standby_report(other: str) -> Report:
    """The report of the modes composed with the kind ``other``."""
    return Report(f"{other} with power-saving modes", ("method", "standby"))


def compose_standby(study: Study, other: Callable[..., OptimisationResult], other_name: str, vary: str, *,
                    objective: str = "energy", weight: float = 1.0, progress=None,
                    motion: tuple[str, Callable[..., OptimisationResult]] | None = None,
                    **options: Any) -> OptimisationResult:
    """The kind ``other`` (with its own ``options``) and the power-saving modes together (module docstring).
    ``motion``: (name, function) of ``other``'s motion part when ``other`` also decides the hardware: the shares'
    stages then run only it, on the hardware ``other`` chose alone."""
    t_start = time.perf_counter()
    if "weight" in inspect.signature(other).parameters:
        options["weight"] = weight

    def run_other(s: Study) -> OptimisationResult:
        return other(s, objective=objective, **options)

    def run_standby(s: Study) -> OptimisationResult:
        return optimise_standby(s, objective="energy" if objective == "cost" else objective, weight=weight)

    with tempfile.TemporaryDirectory(prefix="energyopt-standby-") as tmp:
        stages = Stages(Path(tmp))
        alone = run_standby(study)
        base = alone.baseline
        scorer = Scorer(study, base, objective, weight)
        steps = [step_row("as written", study, base, base)]
        candidates: list[tuple[float, str, Study, OptimisationResult]] = []

        def add(label: str, result: OptimisationResult) -> Study:
            loaded = stages.load(result)
            steps.append(step_row(label, loaded, result.optimised, base))
            candidates.append((scorer(loaded, result.optimised), label, loaded, result))
            if progress:
                progress(label, candidates[-1][0], len(steps), time.perf_counter() - t_start)
            return loaded

        resting = add("standby alone", alone)
        other_alone = run_other(study)
        moved = add(f"{other_name} alone", other_alone)
        add(f"{other_name}, then standby", run_standby(moved))
        skipped = {}
        for share in SHARES:
            decided = other_name if motion is None else f"{motion[0]} then the hardware"
            label = f"standby, {decided} with {share:.0%} of the spare time, standby again"
            try:
                result = (run_other(spare_share_study(resting, share)) if motion is None else
                          _motion_stage(motion[1], study, resting, moved, share, objective, options))
            except (InputError, SolverError) as exc:     # no motion fits that little time: not a candidate
                skipped[label] = str(exc)
                continue
            moved_share = stages.load(with_least_dwells(result, study))
            if motion is not None:                       # the hardware again for this motion, then the modes
                moved_share = stages.load(optimise_hardware(moved_share, objective=objective, weight=weight))
            add(label, run_standby(moved_share))
        chosen_score, chosen_name, chosen_study, chosen = min(candidates, key=lambda c: c[0])
        document, files = stages.files(chosen_study.document)
    stats = _stats(other_name, steps, skipped, chosen_name, chosen_study, chosen, alone)
    stats["wall_time_s"] = time.perf_counter() - t_start
    return OptimisationResult(study=study, objective=objective, weight=weight, cycle_time_s=other_alone.cycle_time_s,
                              baseline=base, optimised=chosen.optimised, baseline_limits=other_alone.baseline_limits,
                              limits=chosen.limits, optimised_document=document, stats=stats, vary=vary,
                              extra_files=files, report=composed_standby_report(other_name))
