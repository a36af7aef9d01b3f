"""Compositions with the power-saving modes: ``--vary limits,standby``, ``trajectory,standby``,
``hardware,trajectory,sequence,standby``, ... — the motion (and what else the other kind decides) and the modes of
the dwells decided together (docs/standby.md).

The trade-off is real: a slower move leaves a shorter dwell to rest in. So the other kind runs twice: on the study
as written, and on the study with the modes already chosen, where every closed-loop run of its search has the
axes rest in their dwells (a dwell too short for its mode then holds). Each optimum gets the modes decided again
for its motion. Every stage's optimum is a candidate (loaded back as a study, so it re-simulates as written), the
closed loop decides; the steps (as written, each alone, the chain) are ``stats["steps"]``: one change at a time,
the same cycle time.
"""

from __future__ import annotations

import inspect
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from ..study import Study
from .compose import Scorer, Stages, step_row
from .core import OptimisationResult, Report
from .standby import optimise_standby, schedule_rows


def composed_standby_report(other: str) -> Report:
    """The report of the modes composed with the kind ``other``."""
    return Report(f"{other} with power-saving modes", ("method", "standby"))


def compose_standby(study: Study, other: Callable[..., OptimisationResult], other_name: str, vary: str, *,
                    objective: str = "energy", weight: float = 1.0, progress=None,
                    **options: Any) -> OptimisationResult:
    """The kind ``other`` (with its own ``options``) and the power-saving modes together (module docstring)."""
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
        moved_resting = add(f"standby, then {other_name} with the axes resting", run_other(resting))
        add(f"standby, {other_name}, standby again", run_standby(moved_resting))
        chosen_score, chosen_name, chosen_study, chosen = min(candidates, key=lambda c: c[0])
        document, files = stages.files(chosen_study.document)
    stats = {"method": f"the power-saving modes and {other_name} each alone on the study as written; the modes "
                       f"for {other_name}'s optimum; {other_name} again on the study with the modes (its "
                       "closed-loop runs resting), and the modes again for that optimum; every optimum a candidate, "
                       "the closed loop deciding",
             "chosen": chosen_name, "steps": steps, "standby": chosen_study.standby.to_table(),
             "schedule": schedule_rows(chosen.optimised),
             "rule_of_thumb": alone.stats["rule_of_thumb"],
             "figures": {"baseline": alone.stats["figures"]["baseline"]},
             "wall_time_s": time.perf_counter() - t_start}
    for key in ("hardware", "baseline_hardware", "cost", "payback"):
        if key in chosen.stats:
            stats[key] = chosen.stats[key]
    return OptimisationResult(study=study, objective=objective, weight=weight, cycle_time_s=other_alone.cycle_time_s,
                              baseline=base, optimised=chosen.optimised, baseline_limits=other_alone.baseline_limits,
                              limits=chosen.limits, optimised_document=document, stats=stats, vary=vary,
                              extra_files=files, report=composed_standby_report(other_name))
