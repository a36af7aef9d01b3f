"""``optimise --vary hardware``: which supply, brake resistor and capacitor modules each DC link gets, from the
study's catalogue (``[hardware]``, energyopt/model/hardware.py), for the least energy, peak supply current,
weighted sum or cost over the machine's life (``--objective cost``: hardware price + energy cost).

Decision per link: a catalogue supply x a catalogue brake resistor x a multiset of at most
``hardware.max_modules`` capacitor modules. Every candidate is a closed-loop simulation with the motion fixed:
the supply type changes the link voltage and with it the inverters' losses, the capacitance what the link
stores before the chopper burns, so no quasi-static shortcut would be exact; a run of a cell takes 0.1 s, and
a link's options are tens, not thousands. One link's options are searched exhaustively with the other links
held; with several links, link after link until a round changes nothing (coordinate descent: exact for links
that share no energy, which separate links do not; the closed loop scores every candidate).

A link whose supply changes loses its ``supply_overrides`` (they were the replaced unit's); the study's own
hardware is the baseline as it is written.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
import time
from typing import Any

from ..errors import InputError
from ..model.bus import Bus, check_link
from ..model.hardware import HardwareSetup, LinkHardware
from ..sim.fast import study_limits
from ..sim.simulate import simulate
from ..study import Study, portable_document
from .core import (OptimisationResult, Report, cycle_energy, cycle_time_of, life_cost, objective_value,
                   pareto_front, peak_supply_current)

#: the report of this kind (core.Report; the registry's Kind carries it)
REPORT = Report("DC-link hardware", ("method",))

#: the most closed-loop runs one link's options may take (the product of supplies, resistors and module sets)
MAX_LINK_OPTIONS = 2000
#: rounds of link-by-link search
MAX_ROUNDS = 3


def setup_of(study: Study, vary: str = "hardware") -> HardwareSetup:
    """The study's hardware decision setup (``[hardware]``); InputError when the study has none."""
    if study.hardware is None:
        raise InputError(str(study.path), "hardware", f"{{{{vary={vary}}}}} chooses DC-link hardware from a catalogue; this "
                         "study has no [hardware] table; allowed: [hardware] catalogue = \"dc_link_400v\" (a file of "
                         "robots/catalogues/ or a path), docs/study-format.md")
    setup = study.hardware
    for link in setup.links:
        field = "bus" if "bus" in study.document else f"buses.{link}"
        fitted, bus = setup.fitted[link], next(b for b in study.buses if b.name == link)
        if fitted.supply is None:
            raise InputError(str(study.path), f"{field}.supply", f"is {bus.supply_file}, which catalogue "
                             f"{setup.catalogue.path} does not list, so the link's hardware has no price; allowed: one "
                             f"of its [supplies] ({', '.join(setup.catalogue.supplies)}), or leave the link out of "
                             "hardware.links")
        if bus.chopper is not None and fitted.resistor is None and setup.catalogue.brake_resistors:
            raise InputError(str(study.path), f"{field}.chopper", f"is {bus.chopper_file}, which catalogue "
                             f"{setup.catalogue.path} does not list; allowed: one of its [brake_resistors] "
                             f"({', '.join(setup.catalogue.brake_resistors)}), or leave the link out of hardware.links")
    return setup


def link_options(setup: HardwareSetup, link: str) -> list[LinkHardware]:
    """Every choice the catalogue offers one link: supply x resistor x module multiset (at most max_modules)."""
    c = setup.catalogue
    resistors = list(c.brake_resistors) or [setup.fitted[link].resistor]
    module_sets = [combo for n in range(setup.max_modules + 1)
                   for combo in itertools.combinations_with_replacement(sorted(c.capacitor_modules), n)]
    count = len(c.supplies) * len(resistors) * len(module_sets)
    if count > MAX_LINK_OPTIONS:
        raise InputError(str(c.path), "capacitor_modules", f"{len(c.supplies)} supplies x {len(resistors)} resistors x "
                         f"{len(module_sets)} module sets (hardware.max_modules = {setup.max_modules}) = {count} "
                         f"options for link {link!r}; allowed: at most {MAX_LINK_OPTIONS} (fewer modules or a smaller "
                         "max_modules)")
    return [LinkHardware(s, r, m) for s in c.supplies for r in resistors for m in module_sets]


def fitted_bus(study: Study, bus: Bus, choice: LinkHardware) -> Bus:
    """The link with ``choice`` fitted (its own drives' capacitance kept); InputError naming the catalogue when
    the supply and the resistor do not fit together (checked as the study loader checks a link)."""
    setup = study.hardware
    if choice == setup.fitted[bus.name]:
        return bus
    c = setup.catalogue
    option = c.supplies[choice.supply] if choice.supply else None
    supply = option.supply if option else bus.supply
    resistor = c.brake_resistors[choice.resistor] if choice.resistor else None
    chopper = resistor.chopper if resistor else (bus.chopper if choice.resistor == setup.fitted[bus.name].resistor
                                                 else None)
    extra = sum(c.capacitor_modules[m].capacitance_f for m in choice.modules)
    capacitance = bus.own_capacitance_f + supply.dc_link_capacitance_f + extra
    check_link(supply, chopper, capacitance, study.simulation.substep_s, str(c.path),
               f"supplies.{choice.supply} with brake_resistors.{choice.resistor}", f"supplies.{choice.supply}")
    return dataclasses.replace(bus, supply=supply, chopper=chopper, capacitance_f=capacitance,
                               supply_file=option.file if option else bus.supply_file,
                               chopper_file=resistor.file if resistor else bus.chopper_file, extra_capacitance_f=extra,
                               sources={})


def with_hardware(study: Study, choices: dict[str, LinkHardware], document: bool = True) -> Study:
    """The study with each link's hardware as chosen; with ``document`` its document too, so that it writes as
    it runs (a search's candidates, only simulated, leave it out)."""
    buses = tuple(fitted_bus(study, bus, choices.get(bus.name, study.hardware.fitted[bus.name]))
                  for bus in study.buses)
    setup = dataclasses.replace(study.hardware, fitted={b: choices.get(b, h) for b, h in study.hardware.fitted.items()})
    variant = dataclasses.replace(study, buses=buses, hardware=setup)
    return dataclasses.replace(variant, document=hardware_document(study, choices)) if document else variant


def hardware_document(study: Study, choices: dict[str, LinkHardware]) -> dict[str, Any]:
    """The study's document with the chosen hardware written into its links and ``[hardware.modules]``
    (data-file paths absolute, as every optimum's)."""
    doc = portable_document(study)
    c = study.hardware.catalogue
    for bus in study.buses:
        choice = choices.get(bus.name)
        if choice is None or choice == study.hardware.fitted[bus.name]:
            continue
        table = doc["bus"] if "bus" in doc else doc["buses"][bus.name]
        if choice.supply != study.hardware.fitted[bus.name].supply:
            table["supply"] = str(c.supplies[choice.supply].file.resolve())
            table.pop("supply_overrides", None)
        if choice.resistor != study.hardware.fitted[bus.name].resistor:
            table["chopper"] = str(c.brake_resistors[choice.resistor].file.resolve())
            table.pop("chopper_overrides", None)
        table["extra_capacitance_f"] = float(sum(c.capacitor_modules[m].capacitance_f for m in choice.modules))
        doc.setdefault("hardware", {}).setdefault("modules", {})[bus.name] = list(choice.modules)
    return doc


def describe(setup: HardwareSetup, choice: LinkHardware) -> dict[str, Any]:
    """A link's hardware choice as written in the results: supply, brake resistor, capacitor modules, price."""
    c = setup.catalogue
    return {"supply": choice.supply, "brake_resistor": choice.resistor, "capacitor_modules": list(choice.modules),
            "extra_capacitance_f": float(sum(c.capacitor_modules[m].capacitance_f for m in choice.modules)),
            "price": setup.price(choice)}


@dataclasses.dataclass(frozen=True)
class Candidate:
    """One closed-loop evaluation of a hardware choice (every link's)."""

    choices: tuple[tuple[str, LinkHardware], ...]
    energy_j: float
    peak_a: float
    price: float
    cost: float
    faults: tuple
    result: Any = dataclasses.field(repr=False, compare=False, default=None)


class HardwareSearch:
    """Closed-loop evaluations of hardware choices on one study's motion, kept by choice (the search, the
    Pareto set and the payback of single changes read them)."""

    def __init__(self, study: Study, objective: str, weight: float):
        self.study, self.objective, self.weight = study, objective, weight
        self.setup = setup_of(study)
        self.seen: dict[tuple, Candidate] = {}
        self.refused: dict[str, str] = {}
        self.baseline = self.evaluate(dict(self.setup.fitted))
        b = self.baseline
        self.norm = (b.energy_j, b.peak_a, b.cost)

    def evaluate(self, choices: dict[str, LinkHardware]) -> Candidate | None:
        """The closed-loop candidate of the links' ``choices`` (cached; None when the combination is refused)."""
        key = tuple(sorted(choices.items()))
        if key in self.seen:
            return self.seen[key]
        try:
            variant = with_hardware(self.study, choices, document=False)
        except InputError as exc:                   # a supply and a resistor that do not fit: not a candidate
            self.refused[str(key)] = exc.problem
            return None
        result = simulate(variant)
        energy, peak = cycle_energy(result.summary()), peak_supply_current(result)
        price = sum(self.setup.price(h) for h in variant.hardware.fitted.values())
        cost = life_cost(self.study, energy, cycle_time_of(self.study, result), price)["total"]
        candidate = Candidate(key, energy, peak, price, cost, tuple(result.summary()["faults"]), result)
        self.seen[key] = candidate
        return candidate

    def score(self, c: Candidate | None) -> float:
        """A candidate's objective (inf when it faulted or was refused)."""
        if c is None or c.faults:
            return math.inf
        if self.objective == "cost":
            return c.cost / self.norm[2] if self.norm[2] else c.cost
        return float(objective_value(self.objective, c.energy_j, c.peak_a, self.norm[:2], self.weight))

    def search(self, progress=None) -> Candidate:
        """Link by link, every option of the link with the others held, until a round changes nothing."""
        current = dict(self.setup.fitted)
        best, clock = self.baseline, time.perf_counter()
        for round_ in range(MAX_ROUNDS):
            changed = False
            for link in self.setup.links:
                for option in link_options(self.setup, link):
                    c = self.evaluate({**current, link: option})
                    if self.score(c) < self.score(best) - 1e-12:
                        best, current, changed = c, {**current, link: option}, True
                if progress:
                    progress(f"hardware of link {link}", self.score(best), len(self.seen), time.perf_counter() - clock)
            if not changed:
                break
        return best


def optimise_hardware(study: Study, *, objective: str = "energy", weight: float = 1.0, pareto: bool = False,
                      progress=None) -> OptimisationResult:
    """The hardware of each decided link (module docstring), closed loop throughout."""
    t_start = time.perf_counter()
    search = HardwareSearch(study, objective, weight)
    best = search.search(progress)
    choices = dict(best.choices)
    setup = search.setup
    optimised_study = with_hardware(study, choices)
    cycle = cycle_time_of(study, search.baseline.result)
    stats = {"method": "every catalogue option of each decided link in closed loop, the others held, link by link "
                       "until a round changes nothing",
             "catalogue": str(setup.catalogue.path), "links": list(setup.links),
             "candidates_evaluated": len(search.seen), "refused_combinations": len(search.refused),
             "hardware": {link: describe(setup, h) for link, h in choices.items()},
             "baseline_hardware": {link: describe(setup, h) for link, h in setup.fitted.items()},
             "cost": cost_table(study, search.baseline, best, cycle),
             "payback": payback(search, choices, cycle), "wall_time_s": time.perf_counter() - t_start}
    limits = study_limits(study)
    return OptimisationResult(study=study, objective=objective, weight=weight, cycle_time_s=cycle,
                              baseline=search.baseline.result, optimised=best.result, baseline_limits=limits,
                              limits=limits, optimised_document=copy.deepcopy(optimised_study.document), stats=stats,
                              pareto=front(search) if pareto else [], vary="hardware", report=REPORT)


def cost_table(study: Study, baseline: Candidate, best: Candidate, cycle_time_s: float) -> dict[str, Any]:
    """The cost over the machine's life of the study's hardware and of the choice: total and its split."""
    return {"baseline": life_cost(study, baseline.energy_j, cycle_time_s, baseline.price),
            "optimised": life_cost(study, best.energy_j, cycle_time_s, best.price)}


def payback(search: HardwareSearch, choices: dict[str, LinkHardware], cycle_time_s: float) -> list[dict[str, Any]]:
    """Each link's change alone against the study's hardware (closed loop): its price difference, energy a cycle
    and a year, and the years it takes to pay back (inf: never; 0: it saves money at once)."""
    out = []
    base = search.baseline
    economics = search.study.economics
    per_year = economics.cycles_over_life(cycle_time_s) / max(economics.years, 1e-12)
    for link, choice in choices.items():
        if choice == search.setup.fitted[link]:
            continue
        alone = search.evaluate({**search.setup.fitted, link: choice})
        d_price = alone.price - base.price
        saved_j = base.energy_j - alone.energy_j
        saved_per_year = saved_j / 3.6e6 * economics.energy_price_per_kwh * per_year
        if d_price <= 0.0:
            years = 0.0
        elif saved_per_year <= 0.0:
            years = math.inf
        else:
            years = d_price / saved_per_year
        out.append({"link": link, "change": describe(search.setup, choice), "price_difference": d_price,
                    "energy_saved_per_cycle_j": saved_j, "money_saved_per_year": saved_per_year,
                    "payback_years": years})
    return out


def front(search: HardwareSearch) -> list[dict[str, Any]]:
    """The closed-loop non-dominated set of every evaluated choice in (cycle energy, peak supply current,
    hardware price), each with its decision."""
    points = sorted((c for c in search.seen.values() if not c.faults), key=lambda c: (c.energy_j, c.peak_a, c.price))
    keep = pareto_front([(c.energy_j, c.peak_a, c.price) for c in points])
    decided = search.setup.links
    return [{"cycle_energy_j": points[k].energy_j, "peak_supply_current_a": points[k].peak_a,
             "hardware_price": points[k].price, "cost": points[k].cost,
             "hardware": {link: describe(search.setup, h) for link, h in points[k].choices if link in decided}}
            for k in keep]
