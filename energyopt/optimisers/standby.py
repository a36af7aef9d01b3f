"""``optimise --vary standby``: the power-saving mode of each axis in each of its dwells (``hold``, ``brake``,
``drive_off``) and of each DC link while all its drives rest (``on``, ``hibernate``), decided in closed loop with
the motion fixed (docs/standby.md; the modes' physics and transitions: energyopt.sim.standby).

The sites are (axis, dwell) pairs; a site's candidates are the modes whose transitions fit in its dwell and whose
brake holds the joint's static load there (energyopt.sim.standby); every candidate is a closed-loop run. The
sites are searched one at a time with the others held (coordinate descent), until a round changes nothing: the
sites interact only through the DC link's voltage, weakly. A tie in the objective goes to the mode with less
drive-electronics energy (``drive_off`` saves only there, and the cycle energy does not count the electronics:
they are reported beside it). Then each link's rests are offered ``hibernate`` the same way.

Beside the optimum, the practitioner's rule is simulated and reported: the brake in every dwell longer than the
brake's engage plus release time (where it holds), nothing else.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

from ..sim.fast import study_limits
from ..sim.setup import reference_for
from ..sim.simulate import simulate
from ..sim.standby import brake_holds, dwell_windows, link_rests, transitions_s
from ..study import Standby, Study, portable_document, study_from_document
from .core import OptimisationResult, Report, cycle_time_of, objective_value
from ..sim.result import SimulationResult, cycle_energy, peak_supply_current

#: the report of this kind (core.Report; the registry's Kind carries it)
REPORT = Report("Power-saving modes", ("method", "standby"))
#: rounds of site-by-site search
MAX_ROUNDS = 3


def _reference(study: Study):
    if study.simulation.cycle_time_s is not None:
        from ..motion.sequences import plan_cycle
        return plan_cycle(study)
    return reference_for(study)


def sites(study: Study) -> list[tuple[int, int, tuple[str, ...]]]:
    """Every (axis index, dwell, modes it may take) of the study: hold always; brake and drive_off where the
    transitions fit in the dwell and the brake holds the static load there."""
    ref = _reference(study)
    periodic = study.simulation.cycle_time_s is not None
    out = []
    for k, axis in enumerate(study.axes):
        for dwell, (start, end, sample) in enumerate(dwell_windows(ref, k, periodic, study.simulation.bus_cycle_s)):
            modes = ["hold"]
            if axis.drivetrain.brake is not None and brake_holds(study, ref, sample, k):
                modes += [m for m in ("brake", "drive_off") if end - start >= transitions_s(study, k, m)
                          and (m != "drive_off" or axis.drivetrain.control.electronics_power_w > 0)]
            out.append((k, dwell, tuple(modes)))
    return out


def with_standby(study: Study, standby: Standby) -> Study:
    """The study with these modes (an in-memory variant: its document is the study's own)."""
    return dataclasses.replace(study, standby=standby)


def _key(standby: Standby) -> tuple:
    """A choice as a hashable key: what is not the default, by axis and link."""
    table = standby.to_table()
    return tuple((part, tuple((name, tuple(modes)) for name, modes in sorted(table.get(part, {}).items())))
                 for part in ("axes", "links"))


def _changed(standby: Standby, axis: str, dwell: int, mode: str, dwells: int) -> Standby:
    modes = [standby.axis_mode(axis, d) for d in range(dwells)]
    modes[dwell] = mode
    return Standby({**standby.axes, axis: tuple(modes)}, standby.links)


class StandbySearch:
    """Closed-loop runs of mode choices on one study's motion, kept by choice."""

    def __init__(self, study: Study, objective: str, weight: float):
        self.study, self.objective, self.weight = study, objective, weight
        self.seen: dict[tuple, SimulationResult] = {}
        self.baseline = self.run(study.standby)
        self.norm = (cycle_energy(self.baseline.summary()), peak_supply_current(self.baseline))

    def run(self, standby: Standby) -> SimulationResult:
        """The closed-loop run of these modes (cached)."""
        key = _key(standby)
        if key not in self.seen:
            self.seen[key] = simulate(with_standby(self.study, standby))
        return self.seen[key]

    def score(self, standby: Standby) -> tuple[float, float]:
        """(objective, electronics energy) of a choice; inf when a drive faulted."""
        result = self.run(standby)
        summary = result.summary()
        if summary["faults"]:
            return math.inf, math.inf
        value = objective_value(self.objective if self.objective != "cost" else "energy", cycle_energy(summary),
                                peak_supply_current(result), self.norm, self.weight)
        return float(value), float(summary["control_supply"]["electronics_energy_j"])

    def better(self, one: Standby, other: Standby) -> bool:
        """``one`` scores lower than ``other`` (ties: less electronics energy)."""
        (a, ea), (b, eb) = self.score(one), self.score(other)
        return a < b - 1e-9 * max(abs(b), 1.0) or (abs(a - b) <= 1e-9 * max(abs(b), 1.0) and ea < eb - 1e-9)

    def search(self, progress=None) -> Standby:
        """Site by site, every mode the site may take with the others held, until a round changes nothing; then
        the links' rests."""
        best, clock = self.study.standby, time.perf_counter()
        found = sites(self.study)
        dwells = {k: 1 + max([d for kk, d, _ in found if kk == k], default=-1) for k in range(len(self.study.axes))}
        for _ in range(MAX_ROUNDS):
            changed = False
            for k, dwell, modes in found:
                name = self.study.axes[k].name
                for mode in modes:
                    candidate = _changed(best, name, dwell, mode, dwells[k])
                    if self.better(candidate, best):
                        best, changed = candidate, True
                if progress:
                    progress(f"modes of {name} dwell {dwell}", self.score(best)[0], len(self.seen),
                             time.perf_counter() - clock)
            if not changed:
                break
        return self._links(best)

    def _links(self, best: Standby) -> Standby:
        """Each link's rests offered hibernate, one at a time (kept where the closed loop's books gain)."""
        plan = self.run(best).control
        spans = link_rests(with_standby(self.study, best), plan.rests if plan is not None else ())
        for link, rests_of in spans.items():
            for j in range(len(rests_of)):
                modes = [best.link_mode(link, r) for r in range(len(rests_of))]
                modes[j] = "hibernate"
                candidate = Standby(best.axes, {**best.links, link: tuple(modes)})
                if self.better(candidate, best):
                    best = candidate
        return best


def rule_of_thumb(study: Study) -> Standby:
    """The practitioner's rule: the brake in every dwell longer than the brake's engage + release time, where it
    holds the load; nothing else."""
    ref = _reference(study)
    periodic = study.simulation.cycle_time_s is not None
    axes: dict[str, tuple[str, ...]] = {}
    for k, axis in enumerate(study.axes):
        brake = axis.drivetrain.brake
        if brake is None:
            continue
        axes[axis.name] = tuple(
            "brake" if end - start > brake.engage_time_s + brake.release_time_s and brake_holds(study, ref, s, k)
            and end - start >= transitions_s(study, k, "brake") else "hold"
            for start, end, s in dwell_windows(ref, k, periodic, study.simulation.bus_cycle_s))
    return Standby(axes, {})


def standby_document(study: Study, standby: Standby) -> dict[str, Any]:
    """The study's document with these modes as its ``[standby]`` table (data files as absolute paths)."""
    doc = portable_document(study)
    doc.pop("standby", None)
    table = standby.to_table()
    if table:
        doc["standby"] = table
    doc.setdefault("study", {})["name"] = f"{study.name}_optimised"
    return doc


def _figures(result: SimulationResult) -> dict[str, float]:
    s = result.summary()
    return {"cycle_energy_j": cycle_energy(s), "peak_supply_current_a": peak_supply_current(result),
            "brake_coil_energy_j": s["control_supply"]["brake_coil_energy_j"],
            "electronics_energy_j": s["control_supply"]["electronics_energy_j"], "faults": len(s["faults"])}


def optimise_standby(study: Study, *, objective: str = "energy", weight: float = 1.0,
                     progress=None) -> OptimisationResult:
    """The power-saving modes of the study's dwells (module docstring), closed loop throughout."""
    t_start = time.perf_counter()
    search = StandbySearch(study, objective, weight)
    best = search.search(progress)
    document = standby_document(study, best)
    chosen = study_from_document(document, study.path, dict(study.origins))
    optimised = simulate(chosen)
    rule = rule_of_thumb(study)
    rule_result = search.run(rule)
    cycle = cycle_time_of(study, search.baseline)
    stats = {"method": "every mode whose transitions fit each axis' dwell (and whose brake holds there) in closed "
                       "loop, the other dwells held, dwell by dwell until a round changes nothing; then each DC "
                       "link's rests offered hibernation",
             "candidates_evaluated": len(search.seen),
             "standby": best.to_table(),
             "schedule": schedule_rows(optimised),
             "rule_of_thumb": {"standby": rule.to_table(), **_figures(rule_result)},
             "figures": {"baseline": _figures(search.baseline), "optimised": _figures(optimised)},
             "wall_time_s": time.perf_counter() - t_start}
    limits = study_limits(study)
    return OptimisationResult(study=study, objective=objective, weight=weight, cycle_time_s=cycle,
                              baseline=search.baseline, optimised=optimised, baseline_limits=limits, limits=limits,
                              optimised_document=document, stats=stats, vary="standby", report=REPORT)


def schedule_rows(result: SimulationResult) -> list[dict[str, Any]]:
    """The PLC's schedule of a run's rests: one row per dwell and axis (the mode run, when to command it and its
    end [s from the run's start, or the cycle's], the transitions' instants, and why a dwell holds)."""
    rows = []
    for r in (result.control.rests if result.control is not None else ()):
        rows.append({"axis": r.axis, "dwell": r.dwell, "mode": r.effective, "asked": r.mode,
                     "dwell_start_s": r.start_s, "dwell_end_s": r.end_s,
                     "command_s": r.brake_on_s if r.effective != "hold" else None,
                     "command_end_s": r.command_end_s if r.effective != "hold" else None,
                     "power_stage_off_s": r.disable_s if r.effective != "hold" else None,
                     "power_stage_on_s": r.enable_s if r.effective != "hold" else None,
                     "brake_release_s": r.brake_off_s if r.effective != "hold" else None,
                     "rest_s": r.rest_s, "note": r.note})
    return rows
