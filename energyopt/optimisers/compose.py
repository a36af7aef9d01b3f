"""Compositions with a design decision, the DC-link hardware or the drive trains: ``--vary hardware,sequence``,
``hardware,trajectory,sequence``, ``drivetrain,trajectory``, ``hardware,drivetrain``, ... — the motion (or another
decision) and the design decided together.

Each decision alone is run on the study as written; then the chain alternates the other stage (the kind without
the design) and the design stage: the design for the previous stage's optimum (loaded as a study, so every
stage's optimum re-simulates as written), the other decision from the study's own with the design just chosen (a
motion optimiser starts from the drive's own profiles), until a round gains nothing in closed loop (at most
MAX_ROUNDS). A :class:`Design` says how a design decision runs and carries over to another study; a study's
designs are priced by :func:`design_price`. Every single decision's optimum is a candidate of the composition too,
so the result is never worse than the best single one: the closed loop decides.

The steps (as written, each decision alone, the chain stage by stage) are the result's ``stats["steps"]``:
one change at a time, the same cycle time, closed loop.
"""

from __future__ import annotations

import copy
import inspect
import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from ..study import Study, study_from_document
from . import drivetrain as drivetrain_kind
from .core import (OptimisationResult, Report, cycle_energy, cycle_time_of, life_cost, objective_value,
                   pareto_front, peak_supply_current, study_price)
from .hardware import HardwareSearch, describe, optimise_hardware, payback as hardware_payback, setup_of, with_hardware

#: rounds of motion stage then hardware stage
MAX_ROUNDS = 3
#: a round that improves the score by less than this (relative) ends the chain
ROUND_TOLERANCE = 1e-4


def _chopper(result) -> float:
    return float(sum(b.energies["e_chopper"][-1] for b in result.bus_series))


@dataclass(frozen=True)
class Design:
    """A design decision a composition alternates with another: its name, how it runs on a study, how the
    design of one study is carried over to another (the study as written with that design), the design's own
    part of the composition's statistics, and the check that the study can take the decision at all."""

    name: str
    run: Callable[..., OptimisationResult]
    carry: Callable[[Study, Study], Study]
    stats: Callable[[Study, Study, Any], dict[str, Any]]
    check: Callable[[Study, str], Any]


def _hardware_carry(study: Study, designed: Study) -> Study:
    fitted = setup_of(designed).fitted
    return with_hardware(study, {link: fitted[link] for link in setup_of(study).links})


def _hardware_stats(study: Study, chosen: Study, base) -> dict[str, Any]:
    setup, fitted = setup_of(study), setup_of(chosen).fitted
    return {"hardware": {link: describe(setup, h) for link, h in fitted.items()},
            "baseline_hardware": {link: describe(setup, h) for link, h in setup.fitted.items()},
            "payback": hardware_payback(HardwareSearch(study, "energy", 1.0),
                                        {link: h for link, h in fitted.items() if link in setup.links},
                                        cycle_time_of(study, base))}


def _drivetrain_carry(study: Study, designed: Study) -> Study:
    choices = {axis: drivetrain_kind.Train(**drivetrain_kind.written_train(designed, axis))   # type: ignore[arg-type]
               for axis in drivetrain_kind.setup_of(study).axes}
    return drivetrain_kind.with_drivetrain(study, choices)


def _drivetrain_stats(study: Study, chosen: Study, base) -> dict[str, Any]:
    axes = drivetrain_kind.setup_of(study).axes
    return {"drivetrain": {axis: drivetrain_kind.written_train(chosen, axis) for axis in axes},
            "baseline_drivetrain": {axis: drivetrain_kind.written_train(study, axis) for axis in axes}}


def design_price(study: Study) -> float:
    """What a study's designs cost as written: its DC-link hardware and its decided axes' drive trains (the
    catalogues' prices; a part a catalogue does not list costs nothing here)."""
    trains = drivetrain_kind.written_price(study)[0] if study.drivetrain is not None else 0.0
    return study_price(study) + trains


HARDWARE = Design("hardware", lambda s, **o: optimise_hardware(s, **o), _hardware_carry, _hardware_stats, setup_of)
DRIVETRAIN = Design("drivetrain", lambda s, pareto=False, **o: drivetrain_kind.optimise_drivetrain(s, **o),
                    _drivetrain_carry, _drivetrain_stats, lambda s, vary: drivetrain_kind.setup_of(s))
DESIGNS = {d.name: d for d in (HARDWARE, DRIVETRAIN)}


class Scorer:
    """The objective of a (study, closed-loop run) pair against the study as written: energy, peak-current and
    weighted as the other kinds score; cost from the study's hardware price and energy over the life."""

    def __init__(self, study: Study, baseline, objective: str, weight: float):
        self.objective, self.weight = objective, weight
        self.norm = (cycle_energy(baseline.summary()), peak_supply_current(baseline))
        self.cost0 = self.cost(study, baseline)

    def cost(self, study: Study, result) -> float:
        """A run's cost over the machine's life (hardware price + energy), the cost objective's figure."""
        return life_cost(study, cycle_energy(result.summary()), cycle_time_of(study, result),
                         design_price(study))["total"]

    def __call__(self, study: Study, result) -> float:
        if result.summary()["faults"]:
            return math.inf
        if self.objective == "cost":
            return self.cost(study, result) / self.cost0
        return float(objective_value(self.objective, cycle_energy(result.summary()), peak_supply_current(result),
                                     self.norm, self.weight))


class Stages:
    """Runs decision kinds one after another on studies loaded from each other's optima (in one work folder
    that holds the setpoint files a motion optimum writes)."""

    def __init__(self, folder: Path):
        self.folder, self.count = folder, 0

    def load(self, result: OptimisationResult) -> Study:
        """The optimum of ``result`` as a study, read back from its document and files."""
        self.count += 1
        stage = self.folder / f"stage_{self.count}"
        stage.mkdir()
        for name, text in result.extra_files.items():
            (stage / name).write_text(text)
        document = copy.deepcopy(result.optimised_document)
        for table in _setpoint_tables(document):        # named from the stage's folder, wherever it is read
            if not Path(table["setpoints"]).is_absolute():
                table["setpoints"] = str(stage / table["setpoints"])
        return study_from_document(document, stage / "optimised_study.toml")

    def files(self, document: dict[str, Any]) -> tuple[dict[str, Any], dict[str, str]]:
        """The document with setpoint files of the work folder named by their file name alone, and those files."""
        doc, files = copy.deepcopy(document), {}
        for table in _setpoint_tables(doc):
            path = Path(table["setpoints"])
            if self.folder in path.parents:
                files[path.name] = path.read_text()
                table["setpoints"] = path.name
        return doc, files


def _setpoint_tables(doc: dict[str, Any]):
    for move in doc.get("moves", []):
        if "setpoints" in move:
            yield move
    for seq in doc.get("sequences", {}).values():
        for move in seq.get("moves", []):
            if "setpoints" in move:
                yield move


def step_row(name: str, study: Study, result, base) -> dict[str, Any]:
    """One row of the steps table: a closed-loop run on ``study``'s hardware, against the study as written."""
    return _figures_step(name, study, {"cycle_energy_j": cycle_energy(result.summary()),
                                       "peak_supply_current_a": peak_supply_current(result),
                                       "chopper_energy_j": _chopper(result)}, base,
                         cycle_time_of(study, result), result.summary()["faults"])


def _figures_step(name: str, study: Study, figures: dict[str, float], base, cycle_time_s: float | None = None,
                  faults=()) -> dict[str, Any]:
    """A row of the steps table from a run's figures (also a candidate inside another kind's search, of which
    only the figures are kept), on the study's hardware."""
    e0, i0 = cycle_energy(base.summary()), peak_supply_current(base)
    e, i = figures["cycle_energy_j"], figures["peak_supply_current_a"]
    price = design_price(study)
    cycle = cycle_time_of(study, base) if cycle_time_s is None else cycle_time_s
    return {"step": name, "cycle_energy_j": e, "energy_percent": 100.0 * (e - e0) / e0 if e0 else 0.0,
            "peak_supply_current_a": i, "current_percent": 100.0 * (i - i0) / i0 if i0 else 0.0,
            "chopper_energy_j": figures["chopper_energy_j"], "hardware_price": price,
            "cost": life_cost(study, e, cycle, price)["total"], "faults": list(faults)}


def composed_report(motion: str, design: str = "hardware") -> Report:
    """The report of the design decision ``design`` composed with the kind ``motion``."""
    title = {"hardware": "DC-link hardware", "drivetrain": "Drive trains"}[design]
    return Report(f"{title} with {motion}", ("method",))


def compose(study: Study, motion: Callable[..., OptimisationResult], motion_name: str, vary: str, *,
            design: Design = HARDWARE, objective: str = "energy", weight: float = 1.0, pareto: bool = False,
            progress=None, **motion_options) -> OptimisationResult:
    """The kind ``motion`` (with its own ``motion_options``: seed, generations, ...) and the ``design`` decision
    together (module docstring)."""
    t_start = time.perf_counter()
    design.check(study, vary)
    motion_objective = objective if objective != "cost" or motion_name in DESIGNS else "energy"
    if "weight" in inspect.signature(motion).parameters:
        motion_options["weight"] = weight

    def run_motion(s: Study) -> OptimisationResult:
        return motion(s, objective=motion_objective, **motion_options)

    hardware_points: list[dict[str, Any]] = []     # every design stage's Pareto set, labelled by its motion

    def run_hardware(s: Study, motion_label: str) -> OptimisationResult:
        r = design.run(s, objective=objective, weight=weight, pareto=pareto)
        hardware_points.extend(dict(p, label=f"{motion_label}; {_decision(p)}") for p in r.pareto)
        return r

    def note(label: str, value: float) -> None:
        if progress:
            progress(label, value, len(steps), time.perf_counter() - t_start)

    with tempfile.TemporaryDirectory(prefix="energyopt-compose-") as tmp:
        stages = Stages(Path(tmp))
        alone_motion = run_motion(study)
        base = alone_motion.baseline
        scorer = Scorer(study, base, objective, weight)
        steps = [step_row("as written", study, base, base)]
        if "study's motion" in alone_motion.stats.get("motions", {}):      # the sequencing alone, inside the motion
            steps.append(_figures_step("sequence alone", study, alone_motion.stats["motions"]["study's motion"], base))
        candidates = []                            # (score, name, study, closed-loop run, result)
        motion_study = stages.load(alone_motion)
        steps.append(step_row(f"{motion_name} alone", motion_study, alone_motion.optimised, base))
        candidates.append((scorer(motion_study, alone_motion.optimised), steps[-1]["step"], motion_study,
                           alone_motion.optimised, alone_motion))
        note(steps[-1]["step"], candidates[-1][0])
        alone_hardware = run_hardware(study, "as written")
        hardware_study = stages.load(alone_hardware)
        steps.append(step_row(f"{design.name} alone", hardware_study, alone_hardware.optimised, base))
        candidates.append((scorer(hardware_study, alone_hardware.optimised), steps[-1]["step"], hardware_study,
                           alone_hardware.optimised, alone_hardware))
        note(steps[-1]["step"], candidates[-1][0])
        _alternate(study, (motion_name, design), motion_study, candidates[0][0], stages, scorer, run_motion,
                   run_hardware, note, steps, candidates, base)
        best = min(candidates, key=lambda c: c[0])
        chosen_score, chosen_name, chosen_study, optimised, _ = best
        document, files = stages.files(chosen_study.document)
        stats = _composition_stats(study, motion_name, chosen_name, steps, chosen_study, optimised, base, design)
    stats["wall_time_s"] = time.perf_counter() - t_start
    front = _front(candidates, hardware_points) if pareto else []
    return OptimisationResult(study=study, objective=objective, weight=weight, cycle_time_s=alone_motion.cycle_time_s,
                              baseline=base, optimised=optimised, baseline_limits=alone_motion.baseline_limits,
                              limits=alone_motion.limits, optimised_document=document, stats=stats, pareto=front,
                              vary=vary, extra_files=files, report=composed_report(motion_name, design.name))


def _alternate(study: Study, names: tuple[str, Design], current: Study, current_score: float, stages, scorer,
               run_motion, run_hardware, note, steps: list, candidates: list, base) -> None:
    """The other decision and the design alternated from each other's optima until a round gains less than
    ROUND_TOLERANCE (at most MAX_ROUNDS): each stage a step and a candidate."""
    motion_name, design = names
    for round_ in range(MAX_ROUNDS):
        label = f"{motion_name}" if round_ == 0 else f"round {round_ + 1}: {motion_name} again"
        if round_ > 0:                         # the other decision again from the study's own, with this design
            r = run_motion(design.carry(study, current))
            current = stages.load(r)
            steps.append(step_row(label, current, r.optimised, base))
            candidates.append((scorer(current, r.optimised), label, current, r.optimised, r))
        r = run_hardware(current, label)
        current, label = stages.load(r), f"{label} + {design.name}"
        steps.append(step_row(label, current, r.optimised, base))
        candidates.append((scorer(current, r.optimised), label, current, r.optimised, r))
        note(label, candidates[-1][0])
        gain = current_score - candidates[-1][0]
        current_score = min(current_score, candidates[-1][0])
        if gain <= ROUND_TOLERANCE * abs(current_score):
            break


def _composition_stats(study: Study, motion_name: str, chosen_name: str, steps: list, chosen_study: Study,
                       optimised, base, design: Design) -> dict[str, Any]:
    """The composition's statistics: its method, the steps one change at a time, the cost over the machine's
    life of the study as written and of the choice, and the design's own (the hardware or the trains chosen and
    as written, the payback of each link's change)."""
    return {"method": f"each decision alone on the study as written, then {motion_name} and {design.name} alternated "
                      "from each other's optima until a round gains nothing; every optimum a candidate, the closed "
                      "loop deciding", "chosen": chosen_name, "steps": steps + [dict(step_row(
                          f"chosen: {chosen_name}", chosen_study, optimised, base), step="chosen")],
            "cost": {"baseline": life_cost(study, cycle_energy(base.summary()), cycle_time_of(study, base),
                                           design_price(study)),
                     "optimised": life_cost(chosen_study, cycle_energy(optimised.summary()),
                                            cycle_time_of(chosen_study, optimised), design_price(chosen_study))},
            **design.stats(study, chosen_study, base)}


def _decision(point: dict[str, Any]) -> str:
    return "; ".join(f"{link}: {h['supply']}, {h['brake_resistor']}, {', '.join(h['capacitor_modules']) or 'no module'}"
                     for link, h in point["hardware"].items())


def _front(candidates, hardware_points: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The closed-loop non-dominated set in (cycle energy, peak supply current, hardware price) of the stages'
    optima and every hardware stage's own Pareto set."""
    points = [{"cycle_energy_j": cycle_energy(r.summary()), "peak_supply_current_a": peak_supply_current(r),
               "hardware_price": design_price(s), "label": name}
              for _, name, s, r, _ in candidates if not r.summary()["faults"]] + hardware_points
    points.sort(key=lambda p: (p["cycle_energy_j"], p["peak_supply_current_a"], p["hardware_price"]))
    keep = pareto_front([(p["cycle_energy_j"], p["peak_supply_current_a"], p["hardware_price"]) for p in points])
    return [points[k] for k in keep]
