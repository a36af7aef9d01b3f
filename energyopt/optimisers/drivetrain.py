"""``optimise --vary drivetrain``: which motor, gear ratio and drive each decided axis gets, from the study's
catalogue (``[drivetrain]``, energyopt/model/drivetrain.py), for the least energy, peak supply current, weighted
sum or cost over the machine's life (devices' prices + energy).

Per axis the catalogue offers motors x gearboxes x drives. The fast screen (drivetrain_screen.py) runs every one
of them on the study's motion at once and ranks them; the closed loop then decides among each axis' shortlist
(the best SHORTLIST by the screen among those it finds within every limit), axis by axis with the others held,
until a round changes nothing (the axes' energies add up but for what they share on the DC link, which the
closed loop counts). A candidate survives only without a fault and with every utilisation of its sizing verdict
(sim/sizing.py) at most 100 %. The study as written is the baseline; its parts that the catalogue does not list
have no price (stated in the results).

The written study names the chosen devices: each decided axis' ``motor`` and ``drive`` files and its gear as
``gearbox_overrides`` (the joint's own friction kept); overrides of a replaced motor or drive go with it.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
import time
from typing import Any

from ..errors import InputError
from ..model.drivetrain import GEAR_FIELDS, DrivetrainSetup
from ..model.parameters import DriveTrain
from ..paths import resolve
from ..sim.fast import study_limits
from ..sim.setup import study_setup
from ..sim.simulate import simulate, simulate_batch
from ..sim.sizing import AxisSizing, sizing
from ..study import Study, portable_document, study_from_document
from .core import (OptimisationResult, Report, cycle_energy, cycle_time_of, life_cost, objective_value,
                   peak_supply_current)
from .drivetrain_screen import motion_of, screen_axis

#: the report of this kind (core.Report; the registry's Kind carries it)
REPORT = Report("Drive trains", ("method",))
#: trains per axis the closed loop verifies, and the screen's utilisation that still counts as within the limits
SHORTLIST = 12
SCREEN_MARGIN = 1.1
MAX_ROUNDS = 3
#: a replaced motor's or drive's own override tables (they were the old device's)
MOTOR_TABLES = ("motor_overrides", "brake_overrides")
DRIVE_TABLES = ("inverter_overrides", "control_overrides")


@dataclasses.dataclass(frozen=True, order=True)
class Train:
    """One axis' drive train by catalogue names."""

    motor: str
    gearbox: str
    drive: str


def setup_of(study: Study) -> DrivetrainSetup:
    """The study's drive-train decision (``[drivetrain]``); InputError when the study has none."""
    if study.drivetrain is None:
        raise InputError(str(study.path), "drivetrain", "{{vary=drivetrain}} chooses each axis' motor, gear and drive "
                         "from a catalogue; this study has no [drivetrain] table; allowed: [drivetrain] catalogue = "
                         "\"drivetrain_400v\" (a file of robots/catalogues/ or a path), docs/sizing.md")
    return study.drivetrain


def trains(setup: DrivetrainSetup) -> list[Train]:
    """Every train the catalogue offers one axis."""
    c = setup.catalogue
    return [Train(m, g, d) for m, g, d in itertools.product(c.motors, c.gearboxes, c.drives)]


def price(setup: DrivetrainSetup, train: Train) -> float:
    """A train's price: motor + gearbox + drive [currency]."""
    c = setup.catalogue
    return c.motors[train.motor].price_eur + c.gearboxes[train.gearbox].price_eur + c.drives[train.drive].price_eur


def built(study: Study, axis: str, train: Train) -> DriveTrain:
    """The drive train of ``axis`` with ``train`` fitted (the screen's; the closed loop's comes from the written
    study): the catalogue's motor and brake, drive and gear, the axis' controller settings and joint friction."""
    c = setup_of(study).catalogue
    dt = study.axis(axis).drivetrain
    motor, drive = c.motors[train.motor], c.drives[train.drive]
    return dataclasses.replace(dt, motor=motor.motor, brake=motor.brake, inverter=drive.inverter,
                               controller=drive.controller, control=drive.control,
                               gearbox=c.gearboxes[train.gearbox].fitted(dt.gearbox), sources={})


def drivetrain_document(study: Study, choices: dict[str, Train]) -> dict[str, Any]:
    """The study's document with each axis' chosen train written in (data files as absolute paths)."""
    doc = portable_document(study)
    c = setup_of(study).catalogue
    for axis, train in choices.items():
        table = doc["axes"][axis]
        for key, option, own_tables in (("motor", c.motors[train.motor], MOTOR_TABLES),
                                        ("drive", c.drives[train.drive], DRIVE_TABLES)):
            if resolve(table[key], key, study.path.parent).resolve() != option.file.resolve():
                table[key] = option.written
                for name in own_tables:
                    table.pop(name, None)
        kept = {k: v for k, v in table.get("gearbox_overrides", {}).items() if k not in GEAR_FIELDS}
        table["gearbox_overrides"] = {**kept, **c.gearboxes[train.gearbox].overrides()}
    return doc


def with_drivetrain(study: Study, choices: dict[str, Train], decision: bool = True) -> Study:
    """The study with each axis of ``choices`` built from its train, loaded and checked as a study file is
    (InputError naming the field when a train does not fit the axis, e.g. its speed limit). Without
    ``decision`` the study leaves out its ``[drivetrain]`` table (a search's candidates, only simulated, need
    not read the catalogue again)."""
    doc = drivetrain_document(study, choices)
    if not decision:
        doc.pop("drivetrain", None)
    return study_from_document(doc, study.path)


def written_train(study: Study, axis: str) -> dict[str, str | None]:
    """An axis' train as written, by catalogue names (None: a part the catalogue does not list)."""
    c = setup_of(study).catalogue
    table = portable_document(study)["axes"][axis]
    return {"motor": c.motor_of(resolve(table["motor"], "motor", study.path.parent)),
            "gearbox": c.gearbox_of(study.axis(axis).drivetrain.gearbox),
            "drive": c.drive_of(resolve(table["drive"], "drive", study.path.parent))}


def written_price(study: Study) -> tuple[float, list[str]]:
    """The price of the decided axes' trains as written and the parts it leaves out (not in the catalogue)."""
    setup = setup_of(study)
    c, total, unpriced = setup.catalogue, 0.0, []
    prices: dict[str, dict[str, float]] = {
        "motor": {k: m.price_eur for k, m in c.motors.items()},
        "gearbox": {k: g.price_eur for k, g in c.gearboxes.items()},
        "drive": {k: d.price_eur for k, d in c.drives.items()}}
    for axis in setup.axes:
        for part, name in written_train(study, axis).items():
            if name is None:
                unpriced.append(f"{axis} {part}")
            else:
                total += prices[part][name]
    return total, unpriced


@dataclasses.dataclass(frozen=True)
class Candidate:
    """One closed-loop evaluation of a choice of trains (an axis the choice does not name as written)."""

    choices: tuple[tuple[str, Train], ...]
    energy_j: float
    peak_a: float
    price: float
    cost: float
    faults: tuple
    over: tuple[str, ...]
    verdicts: tuple[AxisSizing, ...] = dataclasses.field(repr=False, compare=False, default=())
    result: Any = dataclasses.field(repr=False, compare=False, default=None)
    study: Any = dataclasses.field(repr=False, compare=False, default=None)


class DrivetrainSearch:
    """Closed-loop evaluations of drive-train choices on one study's motion, kept by choice (the search, the
    steps table and the test of the search read them)."""

    def __init__(self, study: Study, objective: str, weight: float):
        self.study, self.objective, self.weight = study, objective, weight
        self.setup = setup_of(study)
        self.seen: dict[tuple, Candidate] = {}
        self.refused: dict[str, str] = {}
        #: per axis the sizing tool's pick (the cheapest train the quasi-static screen finds within every limit)
        self.rule: dict[str, Train] = {}
        self.baseline = self._candidate((), study, simulate(study), written_price(study)[0])
        b = self.baseline
        self.norm = (b.energy_j, b.peak_a)

    def _candidate(self, key: tuple, variant: Study, result, price_: float) -> Candidate:
        energy, peak = cycle_energy(result.summary()), peak_supply_current(result)
        verdicts = tuple(sizing(variant, result))
        over = tuple(f"{v.axis} {name}" for v in verdicts if v.axis in self.setup.axes for name in v.over)
        cost = life_cost(self.study, energy, cycle_time_of(self.study, result), price_)["total"]
        return Candidate(key, energy, peak, price_, cost, tuple(result.summary()["faults"]), over, verdicts, result,
                         variant)

    def evaluate(self, choices_list: list[dict[str, Train]]) -> list[Candidate | None]:
        """The closed-loop candidates of several choices (cached; simulated together in one batch; None: a
        choice refused at loading, its reason in ``refused``)."""
        keys = [tuple(sorted(ch.items())) for ch in choices_list]
        todo = {}
        for key, ch in zip(keys, choices_list):
            if key in self.seen or key in todo or str(key) in self.refused:
                continue
            try:
                variant = with_drivetrain(self.study, ch, decision=False)
                study_setup(variant)                # a start the drives cannot hold is refused here too
                todo[key] = variant
            except InputError as exc:
                self.refused[str(key)] = f"{exc.field}: {exc.problem}"
        studies = list(todo.values())
        for key, variant, result in zip(todo, studies, simulate_batch(studies) if studies else []):
            self.seen[key] = self._candidate(key, variant, result, sum(price(self.setup, t) for _, t in key))
        return [self.seen.get(key) for key in keys]

    def score(self, c: Candidate | None) -> float:
        """A candidate's objective (inf when refused, faulted, or over any limit of its verdict)."""
        if c is None or c.faults or c.over:
            return math.inf
        if self.objective == "cost":
            return c.cost
        return float(objective_value(self.objective, c.energy_j, c.peak_a, self.norm, self.weight))

    def shortlists(self) -> dict[str, list[Train]]:
        """Per decided axis, the trains the closed loop verifies: the screen's best within its limits (margin
        SCREEN_MARGIN), topped up with the nearest to them when fewer pass."""
        options = trains(self.setup)
        motion = motion_of(self.study)
        names = self.study.axis_names
        out = {}
        for axis in self.setup.axes:
            screened = screen_axis(self.study, names.index(axis), [built(self.study, axis, t) for t in options],
                                   motion)
            fits = [j for j in range(len(options)) if screened.worst[j] <= 1.0]
            if fits:                                # a sizing tool's pick: the cheapest train its check passes
                self.rule[axis] = options[min(fits, key=lambda j: (price(self.setup, options[j]),
                                                                   float(screened.energy_j[j])))]
            proxy = self._proxy(screened, options)
            order = sorted(range(len(options)), key=lambda j: (screened.worst[j] > SCREEN_MARGIN,
                                                                proxy[j] if screened.worst[j] <= SCREEN_MARGIN
                                                                else screened.worst[j]))
            out[axis] = [options[j] for j in order[:SHORTLIST]]
        return out

    def _proxy(self, screened, options: list[Train]) -> list[float]:
        """The screen's stand-in for the objective, per train of one axis: the price and the energy over the life
        for ``cost``, else the energy (the peak supply current is a link's, which one axis' screen does not know;
        the closed loop scores every shortlisted train by the objective itself)."""
        if self.objective == "cost":
            cycle = cycle_time_of(self.study, self.baseline.result)
            return [price(self.setup, t) + self.study.economics.energy_cost(float(e), cycle)
                    for t, e in zip(options, screened.energy_j)]
        return [float(e) for e in screened.energy_j]

    def search(self, progress=None) -> Candidate | None:
        """Axis by axis, each shortlisted train with the others held, until a round changes nothing (None: no
        train was loaded at all)."""
        lists = self.shortlists()
        current = {axis: trains_[0] for axis, trains_ in lists.items()}
        best = self.evaluate([current])[0]
        clock = time.perf_counter()
        for _ in range(MAX_ROUNDS):
            changed = False
            for axis in self.setup.axes:
                tried = [{**current, axis: t} for t in lists[axis]]
                for ch, c in zip(tried, self.evaluate(tried)):
                    if self.score(c) < self.score(best) - 1e-12:
                        best, current, changed = c, ch, True
                if progress:
                    progress(f"drive train of axis {axis}", self.score(best), len(self.seen),
                             time.perf_counter() - clock)
            if not changed:
                break
        return best


def most_often_over(search: DrivetrainSearch, count: int = 3) -> str:
    """The limits (axis and limit), faults and reasons for refusal at loading that the candidates met most often,
    with how often."""
    tally: dict[str, int] = {}
    for c in search.seen.values():
        for name in list(c.over) + [f"{f['axis']} fault {f['cause']}" for f in c.faults]:
            tally[name] = tally.get(name, 0) + 1
    for reason in search.refused.values():
        tally[f"refused, {reason}"] = tally.get(f"refused, {reason}", 0) + 1
    total = len(search.seen) + len(search.refused)
    top = sorted(tally.items(), key=lambda kv: (-kv[1], kv[0]))[:count]
    return ", ".join(f"{name} ({n} of {total})" for name, n in top)


def describe(setup: DrivetrainSetup, train: Train) -> dict[str, Any]:
    """A train as written in the results: its devices, the gear ratio and the price."""
    c = setup.catalogue
    return {"motor": train.motor, "gearbox": train.gearbox, "drive": train.drive,
            "gear_ratio": c.gearboxes[train.gearbox].gear_ratio, "price": price(setup, train)}


def optimise_drivetrain(study: Study, *, objective: str = "energy", weight: float = 1.0,
                        progress=None) -> OptimisationResult:
    """Each decided axis' motor, gear and drive (module docstring), closed loop throughout."""
    t_start = time.perf_counter()
    search = DrivetrainSearch(study, objective, weight)
    best = search.search(progress)
    if best is None or not math.isfinite(search.score(best)):
        raise InputError(str(study.path), "drivetrain.catalogue", "no train of the catalogue runs the study's motion "
                         f"within every limit ({len(search.seen)} checked in closed loop, {len(search.refused)} "
                         "refused at loading; most often: "
                         f"{most_often_over(search)}); allowed: a catalogue with larger motors, other gear ratios or "
                         "drives, docs/sizing.md")
    choices = dict(best.choices)
    optimum = with_drivetrain(study, choices)
    cycle = cycle_time_of(study, search.baseline.result)
    written, unpriced = written_price(study)
    stats = {"method": f"the fast screen ranks every train of each decided axis ({search.setup.catalogue.size} an "
                       f"axis); the closed loop decides among each axis' {SHORTLIST} best, axis by axis with the "
                       "others held, until a round changes nothing; no fault, no utilisation over 100 %",
             "catalogue": str(search.setup.catalogue.path), "axes": list(search.setup.axes),
             "trains_screened": search.setup.catalogue.size * len(search.setup.axes),
             "candidates_evaluated": len(search.seen), "refused_candidates": len(search.refused),
             "drivetrain": {axis: describe(search.setup, t) for axis, t in choices.items()},
             "baseline_drivetrain": {axis: written_train(study, axis) for axis in search.setup.axes},
             "sizing": {"baseline": {v.axis: v.to_dict() for v in search.baseline.verdicts},
                        "optimised": {v.axis: v.to_dict() for v in best.verdicts}},
             "cost": {"baseline": life_cost(study, search.baseline.energy_j, cycle, written),
                      "optimised": life_cost(study, best.energy_j, cycle, best.price),
                      "baseline_unpriced": unpriced},
             "changes": changes(search, choices), "sizing_tool_rule": sizing_tool_rule(search),
             "wall_time_s": time.perf_counter() - t_start}
    limits = study_limits(study)
    return OptimisationResult(study=study, objective=objective, weight=weight, cycle_time_s=cycle,
                              baseline=search.baseline.result, optimised=best.result, baseline_limits=limits,
                              limits=limits, optimised_document=copy.deepcopy(dict(optimum.document)), stats=stats,
                              vary="drivetrain", report=REPORT)


def changes(search: DrivetrainSearch, choices: dict[str, Train]) -> list[dict[str, Any]]:
    """One change at a time against the study as written (closed loop): each axis' whole train alone, then each
    of its devices alone where the axis' own device is in the catalogue (the others as written)."""
    study, base = search.study, search.baseline
    rows = []
    for axis, train in choices.items():
        written = written_train(study, axis)
        singles = [("train", train)]
        for part in ("motor", "gearbox", "drive"):
            others = {k: v for k, v in written.items() if k != part}
            single = Train(**{**others, part: getattr(train, part)}) if all(
                v is not None for v in others.values()) else None     # type: ignore[arg-type]
            if single is not None and single != train and getattr(train, part) != written[part]:
                singles.append((part, single))
        for what, t in singles:
            c = search.evaluate([{axis: t}])[0]
            rows.append({"axis": axis, "change": what, "train": describe(search.setup, t),
                         "cycle_energy_j": None if c is None else c.energy_j,
                         "energy_saved_j": None if c is None else base.energy_j - c.energy_j,
                         "within_limits": c is not None and not c.faults and not c.over,
                         "over": [] if c is None else list(c.over) + [f["cause"] for f in c.faults]})
    return rows


def sizing_tool_rule(search: DrivetrainSearch) -> dict[str, Any]:
    """What a quasi-static sizing tool would fit, run in closed loop beside the decision: per axis the cheapest
    train whose quasi-static check (the screen, no margin) passes; its energy and whether the closed loop finds
    it within every limit."""
    rule = "per axis the cheapest train a quasi-static check (the screen) finds within every limit"
    if set(search.rule) != set(search.setup.axes):
        return {"rule": rule, "drivetrain": {}, "cycle_energy_j": None, "within_limits": False,
                "over": [f"{axis}: no train passes the quasi-static check" for axis in search.setup.axes
                         if axis not in search.rule]}
    c = search.evaluate([dict(search.rule)])[0]
    return {"rule": rule, "drivetrain": {axis: describe(search.setup, t) for axis, t in search.rule.items()},
            "cycle_energy_j": None if c is None else c.energy_j,
            "price": sum(price(search.setup, t) for t in search.rule.values()),
            "within_limits": c is not None and not c.faults and not c.over,
            "over": [] if c is None else list(c.over) + [f["cause"] for f in c.faults]}
