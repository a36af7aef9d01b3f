"""A small decision kind written as docs/architecture.md says a new kind is written: one module, one registry
entry. It decides whether the axes of the study's positioning moves finish together (time synchronisation) or
each at its own pace: the move takes as long either way, the closed loop deciding (core.select_closed_loop)."""

from __future__ import annotations

import dataclasses

from energyopt.optimisers.core import OptimisationResult, Report, score, select_closed_loop, study_document
from energyopt.sim.fast import study_limits
from energyopt.sim.simulate import simulate

REPORT = Report("Synchronisation choice", ("method",))


def optimise_example(study, *, objective: str = "energy", weight: float = 1.0, progress=None) -> OptimisationResult:
    """The study's moves synchronised as written, or not: the closed loop decides."""
    baseline = simulate(study)
    free = dataclasses.replace(study, moves=tuple(dataclasses.replace(m, synchronized=not m.synchronized)
                                                  for m in study.moves))
    candidates = {"as written": (study, baseline), "synchronisation flipped": (free, simulate(free))}
    norm = (baseline.cycle_energy_j, baseline.peak_supply_current_a)
    name, (chosen, optimised) = select_closed_loop("example", candidates, lambda c: c[1],
                                                   lambda name, c: score(c[1], objective, norm, weight))
    cycle = baseline.duration_s - study.simulation.start_delay_s
    document = study_document(study, study_limits(study), cycle)
    for move, chosen_move in zip(document["moves"], chosen.moves):
        move["synchronized"] = chosen_move.synchronized
    return OptimisationResult(study=study, objective=objective, weight=weight, cycle_time_s=cycle, baseline=baseline,
                              optimised=optimised, baseline_limits=study_limits(study), limits=study_limits(chosen),
                              optimised_document=document, stats={"method": "synchronised or not, closed loop "
                                                                            "deciding", "chosen": name,
                                                                  "wall_time_s": 0.0},
                              vary="example", report=REPORT)
