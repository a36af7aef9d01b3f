"""The optimisers' shared core: objectives, the closed-loop baseline and cycle time, time budgets, the optimum
as a study document, and the one result type every decision kind returns (see registry.py for the kinds).

A decision kind (limits.py, timing.py, trajectory.py, sequence.py) searches its own decision variables and
returns an :class:`OptimisationResult` whose numbers are closed-loop simulations; this module holds what they
share, so that each is written once.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, TypeVar

import numpy as np

from ..errors import ArgumentError, InputError, SolverError
from ..frozen import FrozenDict, freeze
from ..study import Study, portable_document, study_from_document
from ..sim.compile import cache_dir
from ..sim.fast import MoveLimits
from ..sim.result import SimulationResult, cycle_energy, peak_supply_current
from ..sim.simulate import simulate


OBJECTIVES = ("energy", "peak-current", "weighted", "cost")
#: documented bounds of the search (docs/cli.md): options, decision variables, candidates per generation
MAX_GENERATIONS = 10_000
MAX_POPULATION = 1_000
MAX_VARIABLES = 600
MAX_CANDIDATES_PER_GENERATION = 20_000
MAX_CYCLE_TIME_S = 3600.0


@dataclass(frozen=True)
class Option:
    """A keyword option of the decision kinds: its name (the Python keyword; the CLI's flag for it is in
    energyopt.cli.FLAGS) and its range."""

    name: str
    check: Callable[[Any], bool]
    allowed: str


def _integer(low: int, high: int) -> Callable[[Any], bool]:
    return lambda v: not isinstance(v, bool) and isinstance(v, int) and low <= v <= high


def _number_in(low: float, high: float, low_open: bool = False) -> Callable[[Any], bool]:
    return lambda v: (not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
                      and (low < v if low_open else low <= v) and v <= high)


#: every option of every kind, with its documented range (docs/cli.md); registry.KINDS says which kind takes which
OPTIONS = {o.name: o for o in (
    Option("max_cycle_time_s", lambda v: v is None or _number_in(0.0, MAX_CYCLE_TIME_S, True)(v),
           f"a cycle time > 0 and <= {MAX_CYCLE_TIME_S:g} s"),
    Option("weight", _number_in(0.0, 1e6), "a finite number >= 0 and <= 1e6"),
    Option("seed", _integer(0, 2 ** 32 - 1), f"an integer from 0 to {2 ** 32 - 1}"),
    Option("population", _integer(1, MAX_POPULATION), f"an integer from 1 to {MAX_POPULATION}"),
    Option("generations", _integer(1, MAX_GENERATIONS), f"an integer from 1 to {MAX_GENERATIONS}"),
    Option("pareto", lambda v: isinstance(v, bool), "true or false"),
    Option("moves", lambda v: v is None or (isinstance(v, (list, tuple)) and all(
        isinstance(k, int) and not isinstance(k, bool) and k >= 0 for k in v)), "a list of move indices from 0"),
    Option("progress", lambda v: v is None or callable(v), "a callable or None"),
)}


def check_options(**options: Any) -> None:
    """Reject option values outside their documented ranges (ArgumentError naming the option)."""
    for name, value in options.items():
        option = OPTIONS[name]
        if not option.check(value):
            raise ArgumentError(name, f"is {value!r}; allowed: {option.allowed}")


def cycle_time_of(study: Study, result: SimulationResult) -> float:
    """The time one cycle takes [s]: a periodic study's cycle time, else the run from its first command."""
    if study.simulation.cycle_time_s is not None:
        return float(study.simulation.cycle_time_s)
    return float(result.duration_s - study.simulation.start_delay_s)


def life_cost(study: Study, energy_j: float, cycle_time_s: float, hardware_price: float) -> dict[str, Any]:
    """The cost over the machine's life (study.economics): hardware price + the energy of every cycle at the
    energy price; its split and the figures it comes from."""
    e = study.economics
    energy = e.energy_cost(energy_j, cycle_time_s)
    return {"total": hardware_price + energy, "hardware": hardware_price, "energy": energy,
            "energy_over_life_kwh": energy_j / 3.6e6 * e.cycles_over_life(cycle_time_s),
            "cycles_over_life": e.cycles_over_life(cycle_time_s), "currency": e.currency}


def study_price(study: Study) -> float:
    """The catalogue price of the study's DC-link hardware as written (0 without a [hardware] table)."""
    setup = study.hardware
    return 0.0 if setup is None else float(sum(setup.price(h) for h in setup.fitted.values()))


def priced(result: "OptimisationResult") -> "OptimisationResult":
    """A motion optimum under ``--objective cost``: the hardware stays, so its price is the study's; the cost
    over the machine's life of the baseline and the optimum in ``stats["cost"]``."""
    study, price = result.study, study_price(result.study)
    cycle = cycle_time_of(study, result.baseline)
    stats = dict(result.stats)
    stats["cost"] = {"baseline": life_cost(study, cycle_energy(result.baseline.summary()), cycle, price),
                     "optimised": life_cost(study, cycle_energy(result.optimised.summary()),
                                            cycle_time_of(study, result.optimised), price)}
    return dataclasses.replace(result, objective="cost", stats=stats)


def pareto_front(points) -> list[int]:
    """Indices of the non-dominated points (each a tuple of figures, all minimised), in input order."""
    pts = np.asarray(points, dtype=float)
    keep: list[int] = []
    for k, p in enumerate(pts):
        dominated = np.any(np.all(pts <= p, axis=1) & np.any(pts < p, axis=1))
        duplicate = any(np.array_equal(pts[j], p) for j in keep)
        if not dominated and not duplicate:
            keep.append(k)
    return keep


def objective_value(objective: str, energy_j, current_a, norm: tuple[float, float], weight: float = 1.0):
    """The objective of a cycle energy [J] and a peak supply current [A] (scalars or arrays), relative to the
    baseline's ``norm`` = (E0, I0): energy E/E0, peak-current I/I0, weighted E/E0 + weight I/I0."""
    e0, i0 = norm
    if objective == "energy":
        return energy_j / e0
    if objective == "peak-current":
        return current_a / i0
    return energy_j / e0 + weight * current_a / i0


def score(result: SimulationResult, objective: str, norm: tuple[float, float], weight: float = 1.0) -> float:
    """The objective of a closed-loop run (:func:`objective_value` of its cycle energy and peak supply current)."""
    return float(objective_value(objective, cycle_energy(result.summary()), peak_supply_current(result), norm,
                                 weight))


T = TypeVar("T")

#: the hint of a SolverError when no candidate of a decision kind survives its closed loop
NOTHING_SURVIVED = ("the study's own motion faults or overruns at this cycle time; check it with energyopt simulate, "
                    "or give the kind more time ({{max_cycle_time_s}}, longer dwells)")


def select_closed_loop(kind: str, candidates: Mapping[str, T], result: Callable[[T], SimulationResult | None],
                       score: Callable[[str, T], float], *, limit_s: float | None = None) -> tuple[str, T]:
    """The closed loop decides, the one place every decision kind picks its answer: of ``candidates`` (by name,
    in the order they are tried), those whose ``result`` is None (not planned), faulted, or ran beyond
    ``limit_s`` [s] are out; of the others the least ``score`` (the first of equals). SolverError naming the kind
    when none is left."""
    def valid(candidate: T) -> bool:
        run = result(candidate)
        return run is not None and not run.faults and (limit_s is None or run.duration_s <= limit_s)
    alive = [name for name, candidate in candidates.items() if valid(candidate)]
    if not alive:
        raise SolverError(kind, None, "closed loop", f"none of {len(candidates)} candidates ran without a fault "
                          "within the cycle", NOTHING_SURVIVED)
    best = min(alive, key=lambda name: score(name, candidates[name]))
    return best, candidates[best]


def stretched(move, factor: float):
    """A positioning move slowed uniformly by ``factor`` (< 1: slower): velocity, acceleration and jerk limits
    times factor, factor^2, factor^3, so the drive's profile keeps its shape and takes 1 / factor as long."""
    return dataclasses.replace(move, max_velocity={a: v * factor for a, v in move.max_velocity.items()},
                               max_acceleration={a: v * factor ** 2 for a, v in move.max_acceleration.items()},
                               max_jerk={a: v * factor ** 3 for a, v in move.max_jerk.items()})


def reject_periodic(study: Study, vary: str) -> None:
    """The timing and trajectory optimisers work on one run of a move list, the limit optimiser also on a
    periodic one, none (yet) on a cell of several sequences: a clear error instead of figures on the wrong
    horizon."""
    if vary == "limits" and len(study.sequences) > 1:
        raise InputError(str(study.path), "sequences", "{{vary=limits}} optimises one move list; this study is "
                         "a cell of several sequences; allowed: {{vary=sequence}}, or a study with one [[moves]] list")
    if vary != "limits" and study.simulation.cycle_time_s is not None:
        cell = f", {{{{vary={vary},sequence}}}}" if study.sequences and vary in ("timing", "trajectory") else ""
        raise InputError(str(study.path), "simulation.cycle_time_s",
                         f"{{{{vary={vary}}}}} optimises one run of a move list; this study runs periodically "
                         f"(cycle_time_s, sequences); allowed: {{{{vary=sequence}}}}{cell}, or the study without "
                         "cycle_time_s")


def chosen_cycle_time(own_cycle_s: float, max_cycle_time_s: float | None, vary: str) -> float:
    """The cycle time a move-shaping optimiser (timing, trajectory) works at [s]: the study's own, or
    ``max_cycle_time_s``, which may lengthen the cycle but not shorten it."""
    cycle = own_cycle_s if max_cycle_time_s is None else float(max_cycle_time_s)
    if not own_cycle_s - 1e-9 <= cycle <= MAX_CYCLE_TIME_S:
        raise ArgumentError("max_cycle_time_s", f"is {cycle:.4g} s; allowed: from the study's own cycle time "
                            f"{own_cycle_s:.3f} s to {MAX_CYCLE_TIME_S:g} s ({{{{vary={vary}}}}} does not shorten a "
                            "cycle)")
    return cycle


def baseline_and_cycle(study: Study, max_cycle_time_s: float | None, vary: str) -> tuple[SimulationResult, float, float]:
    """A move-shaping optimiser's start: the study's closed-loop baseline, its own cycle time (first command
    to the end of the last dwell) and the cycle time to work at (chosen_cycle_time) [s]."""
    baseline = simulate(study)
    own_cycle = baseline.duration_s - study.simulation.start_delay_s
    return baseline, own_cycle, chosen_cycle_time(own_cycle, max_cycle_time_s, vary)


def move_budgets(study: Study, present: dict[int, float], extra_s: float) -> dict[int, float]:
    """Each chosen move's time budget [s]: its ``present`` duration plus its share of the spare time, the
    spare dwell of the chosen moves (dwell_s - min_dwell_s) and ``extra_s`` of added cycle time, shared in
    proportion to the present durations, floored to the bus cycle. The dwells become min_dwell_s, so the
    cycle keeps its length."""
    spare = sum(study.moves[k].dwell_s - study.moves[k].min_dwell_s for k in present) + extra_s
    total = sum(present.values())
    bus = study.simulation.bus_cycle_s
    return {k: math.floor((t + spare * t / total) / bus + 1e-9) * bus for k, t in present.items()}


#: units of motion_blocks.csv / .json (docs/optimise.md)
MOTION_BLOCK_UNITS = {"position_rad": "rad", "velocity_rad_s": "rad/s", "acceleration_rad_s2": "rad/s^2",
                      "deceleration_rad_s2": "rad/s^2", "jerk_rad_s3": "rad/s^3", "position_motor_rev": "rev",
                      "velocity_rpm": "1/min", "acceleration_rpm_s": "1/min/s", "deceleration_rpm_s": "1/min/s",
                      "jerk_rpm_s2": "1/min/s^2", "gear_ratio": "-", "dwell_s": "s"}


@dataclass(frozen=True)
class Savings:
    """What the optimum saves against the baseline, both closed loop (> 0: the optimum is better)."""

    energy_j: float
    energy_percent: float
    peak_supply_current_a: float
    peak_supply_current_percent: float


@dataclass(frozen=True)
class Decision:
    """What an optimiser chose, part by part (a composition fills several parts; a part the kind does not decide
    holds the study's own value, or is empty)."""

    #: the decision kind (``limits``, ``hardware,trajectory,sequence``, ...)
    kind: str
    #: per move, the joint-side v/a/j limits [rad/s, rad/s^2, rad/s^3] and the dwell after it [s]
    limits: tuple[MoveLimits, ...]
    #: the moves the optimum streams in CSP mode where the study positions (minimum-energy trajectories) or times
    #: its path moves anew (timing)
    reshaped_moves: tuple[int, ...]
    #: each sequence's start in the cycle [s] (a cell's sequences; empty otherwise)
    sequence_offsets_s: Mapping[str, float]
    #: each sequence's moves in the chosen order, by name
    sequence_orders: Mapping[str, tuple[str, ...]]
    #: per DC link the chosen supply, brake resistor and capacitor modules (empty: the hardware was not decided)
    hardware: Mapping[str, Mapping[str, Any]]


@dataclass(frozen=True)
class Report:
    """How a decision kind's result is presented: its title, the report sections its statistics fill (each
    rendered by report/optimisation.py: ``method``, ``limits``, ``path_moves``, ``trajectory_moves``,
    ``candidates``, ``sequences``) and the option whose value counts the steps of a progress bar (None: one line
    per step). A kind sets it in its own module; the registry's Kind carries it."""

    title: str = "Optimisation"
    sections: tuple[str, ...] = ("method",)
    bar: str | None = None


#: writes an optimisation result's files (energyopt.report.optimisation registers it when imported, as
#: energyopt's package does: the optimisers themselves write no files and import no report)
RESULT_WRITERS: dict[str, Callable[..., list[Path]]] = {}


@dataclass(frozen=True, eq=False)
class OptimisationResult:
    """An optimiser's answer: the baseline and the optimum (both closed loop), what was decided, the optimum as a
    study, what it saves, and the solver's statistics.

    ``baseline`` / ``optimised`` are :class:`~energyopt.sim.result.SimulationResult`; ``optimised_study`` is the
    optimum as a :class:`~energyopt.study.Study` (it re-simulates to ``optimised``); ``savings`` a
    :class:`Savings`; ``decision`` a :class:`Decision`; :meth:`save` writes what ``energyopt optimise`` writes.
    """

    study: Study
    objective: str
    weight: float
    cycle_time_s: float
    baseline: SimulationResult
    optimised: SimulationResult
    baseline_limits: tuple[MoveLimits, ...]
    limits: tuple[MoveLimits, ...]
    #: the optimum as a study document (plain dicts; data files as absolute paths, setpoint files by the names
    #: of ``extra_files``)
    optimised_document: dict[str, Any]
    stats: dict[str, Any]
    pareto: list[dict[str, Any]] = field(default_factory=list)
    #: what was varied: a kind of the registry (registry.KINDS)
    vary: str = "limits"
    #: further files of the optimum, name -> text (the setpoint streams of a timing or trajectory optimum)
    extra_files: dict[str, str] = field(default_factory=dict)
    #: how the kind's result is presented (its title and report sections)
    report: Report = field(default_factory=Report)

    @property
    def savings(self) -> Savings:
        """Energy and peak supply current saved against the baseline (closed loop)."""
        e0, e1 = self.baseline.cycle_energy_j, self.optimised.cycle_energy_j
        i0, i1 = self.baseline.peak_supply_current_a, self.optimised.peak_supply_current_a
        return Savings(energy_j=e0 - e1, energy_percent=100.0 * (e0 - e1) / e0 if e0 else 0.0,
                       peak_supply_current_a=i0 - i1,
                       peak_supply_current_percent=100.0 * (i0 - i1) / i0 if i0 else 0.0)

    @property
    def optimised_study(self) -> Study:
        """The optimum as a validated study (its setpoint files, if any, kept in energyopt's cache folder;
        :meth:`save` writes them beside the study file)."""
        cached = self.__dict__.get("_optimised_study")
        if cached is None:
            cached = materialised_study(self.optimised_document, self.extra_files, self.study)
            object.__setattr__(self, "_optimised_study", cached)
        return cached

    @property
    def decision(self) -> Decision:
        """What was decided (typed, part by part)."""
        chosen = self.optimised_study
        reshaped = tuple(k for k, (old, new) in enumerate(zip(self.study.moves, chosen.moves))
                         if new.streamed and (not old.streamed or old.path is not None))
        if "timing" not in self.vary.split(",") and "trajectory" not in self.vary.split(","):
            reshaped = ()
        return Decision(kind=self.vary, limits=tuple(self.limits), reshaped_moves=reshaped,
                        sequence_offsets_s=FrozenDict({s.name: float(s.offset_s) for s in chosen.sequences}),
                        sequence_orders=FrozenDict({s.name: tuple(s.names) for s in chosen.sequences}),
                        hardware=freeze(copy.deepcopy(self.stats.get("hardware", {}))))

    def save(self, folder: str | Path, *, html: bool = True) -> list[Path]:
        """Write what ``energyopt optimise`` writes into ``folder`` (docs/optimise.md): optimisation.json,
        optimised_study.toml with its setpoint files, motion_blocks.csv/.json, report.md with figures and, with
        ``html``, report.html. Returns the files written."""
        return RESULT_WRITERS["optimisation"](self, Path(folder), html=html)

    def __repr__(self) -> str:
        s = self.savings
        return (f"OptimisationResult({self.study.name!r}, vary={self.vary!r}, objective={self.objective!r}: cycle "
                f"energy {self.baseline.cycle_energy_j:.2f} J -> {self.optimised.cycle_energy_j:.2f} J "
                f"({s.energy_percent:+.1f} % saved), peak supply current {self.baseline.peak_supply_current_a:.3f} A -> "
                f"{self.optimised.peak_supply_current_a:.3f} A)")

    def to_dict(self) -> dict[str, Any]:
        """The content of optimisation.json (docs/optimise.md)."""
        names = self.study.axis_names

        def limits_dict(limits):
            return [{"move": k, "dwell_s": l.dwell_s,
                     "axes": {a: {"max_velocity_rad_s": l.max_velocity[a], "max_acceleration_rad_s2": l.max_acceleration[a],
                                  "max_jerk_rad_s3": l.max_jerk[a]} for a in names if a in l.max_velocity}}
                    for k, l in enumerate(limits)]
        base, opt = self.baseline.summary(), self.optimised.summary()
        for s, r in ((base, self.baseline), (opt, self.optimised)):
            s["cycle_energy_j"] = cycle_energy(s)
            s["peak_supply_current_a"] = peak_supply_current(r)
        return {"study": self.study.name, "vary": self.vary, "objective": self.objective, "weight": self.weight,
                "cycle_time_s": self.cycle_time_s, "baseline": base, "optimised": opt,
                "baseline_limits": limits_dict(self.baseline_limits), "limits": limits_dict(self.limits),
                "savings": dataclasses.asdict(self.savings), "solver": self.stats, "pareto": self.pareto,
                "units": {"cycle_time_s": "s", "cycle_energy_j": "J", "peak_supply_current_a": "A",
                          "max_velocity_rad_s": "rad/s", "max_acceleration_rad_s2": "rad/s^2",
                          "max_jerk_rad_s3": "rad/s^3", "dwell_s": "s"}}

    def motion_blocks(self) -> list[dict[str, Any]]:
        """The optimum's positioning moves as the parameters of a PLCopen MC_MoveAbsolute call or a drive's
        positioning block, per move and axis: target position, velocity, acceleration, deceleration (the
        drive's profile is symmetric: = acceleration) and jerk, joint side [rad, rad/s, rad/s^2, rad/s^3] and
        motor side [rev, rpm, rpm/s, rpm/s^2] through the gear, with the dwell after the move [s]. Streamed
        (CSP) and path moves have no block: their setpoints are the files beside the study."""
        doc = self.optimised_document
        by_name = {a.name: a for a in self.study.axes}
        groups = [("", doc.get("moves", []))] + [(f"{name}.", table.get("moves", []))
                                                 for name, table in doc.get("sequences", {}).items()]
        rows = []
        for prefix, moves in groups:
            for k, move in enumerate(moves):
                if "targets_rad" not in move:
                    continue
                for axis, target in move["targets_rad"].items():
                    a = by_name[axis]
                    ratio = a.drivetrain.gearbox.gear_ratio
                    def limit(key, default):
                        value = move.get(key, {})
                        return float(value.get(axis, default)) if isinstance(value, dict) else float(value)
                    v = limit("max_velocity_rad_s", a.max_velocity)
                    acc = limit("max_acceleration_rad_s2", a.max_acceleration)
                    jerk = limit("max_jerk_rad_s3", a.max_jerk)
                    per_rpm = 60.0 / (2.0 * math.pi) * abs(ratio)
                    rows.append({"move": f"{prefix}{move.get('name', k)}", "axis": axis, "position_rad": float(target),
                                 "velocity_rad_s": v, "acceleration_rad_s2": acc, "deceleration_rad_s2": acc,
                                 "jerk_rad_s3": jerk, "position_motor_rev": float(target) * ratio / (2.0 * math.pi),
                                 "velocity_rpm": v * per_rpm, "acceleration_rpm_s": acc * per_rpm,
                                 "deceleration_rpm_s": acc * per_rpm, "jerk_rpm_s2": jerk * per_rpm,
                                 "gear_ratio": ratio, "dwell_s": float(move.get("dwell_s", 0.0))})
        return rows



def materialised_study(document: dict[str, Any], files: Mapping[str, str], study: Study) -> Study:
    """The study of an optimum's ``document``: its setpoint ``files`` written once into the cache folder (by their
    content), the document read from there (its other data files are absolute paths)."""
    digest = hashlib.sha256(repr((sorted(files.items()))).encode()).hexdigest()[:20]
    folder = Path(cache_dir()) / "optimised" / digest
    if files:
        folder.mkdir(parents=True, exist_ok=True)
        for name, text in files.items():
            if not (folder / name).is_file() or (folder / name).read_text() != text:
                part = folder / f".{name}.part"
                part.write_text(text)
                part.replace(folder / name)
    return study_from_document(copy.deepcopy(document), (folder if files else study.path.parent) / "<optimised>")


def study_document(study: Study, limits: tuple[MoveLimits, ...], cycle_time_s: float,
                   keep_moves: bool = False) -> dict[str, Any]:
    """The study file of a limit set: the original document with these limits, paths made absolute
    (``keep_moves``: the document's moves as they are, e.g. a timing optimum's path moves)."""
    doc = portable_document(study)
    for move, l in zip([] if keep_moves else doc["moves"], limits):
        move["max_velocity_rad_s"] = dict(l.max_velocity)
        move["max_acceleration_rad_s2"] = dict(l.max_acceleration)
        move["max_jerk_rad_s3"] = dict(l.max_jerk)
        move["dwell_s"] = l.dwell_s
    if study.simulation.cycle_time_s is not None:
        doc.setdefault("simulation", {})["cycle_time_s"] = cycle_time_s
    else:
        doc.setdefault("simulation", {})["min_duration_s"] = study.simulation.start_delay_s + cycle_time_s
    doc.setdefault("study", {})["name"] = f"{study.name}_optimised"
    return doc
