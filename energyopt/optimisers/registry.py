"""The registry of decision kinds and the one dispatcher, :func:`optimise`, that the CLI, the sweep and planning
scripts call (as qpsolvers keeps one registry of solvers behind one ``solve_qp``).

A kind is what an optimiser varies: ``limits`` (limits.py), ``timing`` (timing.py), ``trajectory``
(trajectory.py), ``sequence`` (sequence.py), ``hardware`` (hardware.py), ``drivetrain`` (drivetrain.py),
``standby`` (standby.py), and the compositions that exist: ``limits,sequence`` (sequence.py),
``trajectory,sequence`` (cell_motion.py), the hardware with each motion kind of a cell and with the drive trains,
the drive trains with each motion kind (compose.py), and the power-saving modes with every other kind or
composition (compose_standby.py). Each entry
names its function, the options it takes, and its parts; a composition is found whatever order its parts are
written in. An option a kind does not take is an error naming the option and what the kind takes, so no option
is silently dropped.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Callable

from ..errors import ArgumentError
from ..study import Study
from . import cell_motion, drivetrain, hardware, limits, sequence, standby, timing, trajectory
from .compose import DESIGNS, compose, composed_report
from .compose_standby import compose_standby, composed_standby_report
from .core import OBJECTIVES, OPTIONS, OptimisationResult, Report, check_options as check_values, priced


@dataclass(frozen=True)
class Kind:
    """One decision kind: what it varies, the function that optimises it and the options that function takes."""

    name: str
    function: Callable[..., OptimisationResult]
    options: tuple[str, ...]
    summary: str
    #: its report's title and sections, and what counts a progress bar (the kind's module sets it)
    report: Report = Report()

    @property
    def parts(self) -> frozenset[str]:
        """The kinds this entry composes (itself alone for an atomic kind)."""
        return frozenset(self.name.split(","))


def _composed(motion: str, design: str = "hardware") -> Callable[..., OptimisationResult]:
    """The design decision ``design`` (hardware, drivetrain) composed with the kind ``motion`` (compose.py),
    which gets its own options."""
    def run(study: Study, **options) -> OptimisationResult:
        return compose(study, KINDS[motion].function, motion, f"{design},{motion}", design=DESIGNS[design], **options)
    return run


KINDS: dict[str, Kind] = {k.name: k for k in (
    Kind("limits", limits.optimise, ("max_cycle_time_s", "weight", "pareto", "seed", "population", "generations",
                                     "progress"),
         "v/a/j limits and dwell split of positioning moves (default)", limits.REPORT),
    Kind("timing", timing.optimise_timing, ("max_cycle_time_s", "progress"),
         "the energy-optimal timing of path moves (a convex program)", timing.REPORT),
    Kind("trajectory", trajectory.optimise_trajectory, ("max_cycle_time_s", "moves", "weight", "progress"),
         "minimum-energy trajectories of positioning moves, streamed in CSP mode (casadi + ipopt)", trajectory.REPORT),
    Kind("sequence", sequence.optimise_sequence, ("weight", "seed", "progress"),
         "when each sequence of a cell starts in the cycle (and the order of free moves)", sequence.SEQUENCE_REPORT),
    Kind("limits,sequence", sequence.optimise_limits_and_sequence, ("weight", "seed", "progress"),
         "both: each sequence's speed with the offsets, by coordinate descent", sequence.SPEEDS_REPORT),
    Kind("hardware", hardware.optimise_hardware, ("weight", "pareto", "progress"),
         "each DC link's supply, brake resistor and capacitor modules from the study's [hardware] catalogue",
         hardware.REPORT),
    Kind("drivetrain", drivetrain.optimise_drivetrain, ("weight", "progress"),
         "each axis' motor, gear ratio and drive from the study's [drivetrain] catalogue, verified in closed loop "
         "within every limit of the sizing verdict", drivetrain.REPORT),
    Kind("trajectory,sequence", cell_motion.optimise_cell_trajectory, ("weight", "seed", "progress"),
         "a cell's moves as minimum-energy trajectories in their sequence's spare time, the offsets searched again",
         cell_motion.TRAJECTORY_REPORT),
    Kind("timing,sequence", cell_motion.optimise_cell_timing, ("weight", "seed", "progress"),
         "a cell's path moves timed energy-optimally in their sequence's spare time, the offsets searched again",
         cell_motion.TIMING_REPORT),
)}
#: the motion kinds a design decision composes with
MOTIONS = ("sequence", "trajectory,sequence", "timing,sequence", "limits,sequence", "limits", "trajectory", "timing")
KINDS.update({f"drivetrain,{motion}": Kind(
    f"drivetrain,{motion}", _composed(motion, "drivetrain"),
    tuple(dict.fromkeys(("weight",) + tuple(o for o in KINDS[motion].options if o != "pareto"))),
    f"the drive trains with {motion}, alternated until the closed loop gains nothing",
    composed_report(motion, "drivetrain")) for motion in MOTIONS})
KINDS.update({f"hardware,{motion}": Kind(
    f"hardware,{motion}", _composed(motion),
    tuple(dict.fromkeys(("weight", "pareto") + tuple(o for o in KINDS[motion].options if o != "pareto"))),
    f"the hardware with {motion}, alternated until the closed loop gains nothing", composed_report(motion))
    for motion in MOTIONS + ("drivetrain",)})


def _with_standby(other: str) -> Callable[..., OptimisationResult]:
    """The power-saving modes composed with the kind ``other`` (compose_standby.py), which gets its own options;
    a composition with the hardware hands over its motion part too."""
    parts = frozenset(other.split(","))
    def run(study: Study, **options) -> OptimisationResult:
        motion = None
        if "hardware" in parts and len(parts) > 1:
            entry = kind(",".join(sorted(parts - {"hardware"})))
            motion = (entry.name, entry.function)
        return compose_standby(study, KINDS[other].function, other, f"{other},standby", motion=motion, **options)
    return run


KINDS["standby"] = Kind("standby", standby.optimise_standby, ("weight", "progress"),
                        "the power-saving mode of each axis in each dwell (hold, brake, drive_off) and of each DC link "
                        "(on, hibernate)", standby.REPORT)
KINDS.update({f"{other},standby": Kind(
    f"{other},standby", _with_standby(other),
    tuple(dict.fromkeys(("weight",) + tuple(o for o in KINDS[other].options if o != "pareto"))),
    f"{other} with the power-saving modes of the dwells, each decided for the other's optimum",
    composed_standby_report(other)) for other in [k for k in KINDS if k != "standby"]})


def atomic_kinds() -> list[Kind]:
    """The kinds that are no composition, in the registry's order."""
    return [k for k in KINDS.values() if len(k.parts) == 1]


def composition_rule() -> str:
    """How the registry composes kinds, in words, from its entries: which kinds ``sequence`` joins, which the
    design decisions (``hardware``, ``drivetrain``) join, and that ``standby`` joins every kind and composition."""
    designs = set(DESIGNS) | {"standby"}
    with_sequence = [next(iter(k.parts - {"sequence"})) for k in KINDS.values()
                     if "sequence" in k.parts and not k.parts & designs and len(k.parts) == 2]
    entries = {e.parts for e in KINDS.values()}

    def joins_all(part: str, besides: set[str]) -> bool:
        return all(frozenset({part}) | k.parts in entries for k in KINDS.values() if not k.parts & besides)
    rule = f"kinds join with commas, in any order: sequence with {', '.join(with_sequence[:-1])} or {with_sequence[-1]}"
    if joins_all("hardware", designs):
        rule += "; hardware with any of these (e.g. hardware,trajectory,sequence)"
        if frozenset({"hardware", "drivetrain"}) in entries:
            rule += " and with drivetrain"
    if joins_all("drivetrain", designs):
        rule += "; drivetrain with any of these (e.g. drivetrain,trajectory)"
    if joins_all("standby", {"standby"}):
        rule += "; standby with any kind or composition (e.g. hardware,trajectory,sequence,standby)"
    return rule


def kind(vary: str) -> Kind:
    """The registered kind of ``vary`` ("limits", "sequence,limits", ...); InputError listing the kinds."""
    parts = frozenset(p.strip() for p in str(vary).split(","))
    for entry in KINDS.values():
        if entry.parts == parts:
            return entry
    raise ArgumentError("vary", f"is {vary!r}; allowed: {', '.join(KINDS)} (a composition's parts in any order)")


def check_options(entry: Kind, options: dict[str, Any]) -> None:
    """Each option one that ``entry`` takes and within its range; ArgumentError naming the option."""
    for name in options:
        if name not in entry.options:
            takes = ", ".join(f"{{{{{o}}}}}" for o in entry.options if o != "progress") or "none"
            raise ArgumentError(name, f"{{{{vary={entry.name}}}}} does not take this option; allowed with "
                                f"{{{{vary={entry.name}}}}}: {takes}")
    check_values(**options)


def optimise(study: Study, *, vary: str = "limits", objective: str = "energy", max_cycle_time_s: float | None = None,
             weight: float | None = None, seed: int | None = None, population: int | None = None,
             generations: int | None = None, pareto: bool | None = None, moves: Sequence[int] | None = None,
             progress: Callable[..., Any] | None = None, **unknown: Any) -> OptimisationResult:
    """Optimise ``study`` (the full text is set below from the registry's kinds)."""
    entry = kind(vary)
    if objective not in OBJECTIVES:
        raise ArgumentError("objective", f"is {objective!r}; allowed: {', '.join(OBJECTIVES)}")
    if not isinstance(study, Study):
        raise TypeError(f"optimise takes a Study (energyopt.load_study(...)), got {type(study).__name__}")
    for name in unknown:
        close = difflib.get_close_matches(name, list(OPTIONS), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise TypeError(f"optimise() got an unknown option {name!r}{hint} Options: vary, objective, "
                        f"{', '.join(o for o in OPTIONS)}")
    given = {"max_cycle_time_s": max_cycle_time_s, "weight": weight, "seed": seed, "population": population,
             "generations": generations, "pareto": pareto, "moves": None if moves is None else list(moves),
             "progress": progress}
    options = {name: value for name, value in given.items() if value is not None}
    check_options(entry, options)
    if objective == "cost" and not entry.parts & set(DESIGNS):
        # motion alone does not change the hardware's price: the least cost is the least energy
        return priced(entry.function(study, objective="energy", **options))
    return entry.function(study, objective=objective, **options)


def _documented(kinds: dict[str, Kind]) -> str:
    """The dispatcher's docstring, its kinds and their options from the registry (one list of them)."""
    lines = "\n".join(f"        ``{name}``\n            {entry.summary}; options: "
                       f"{', '.join(o for o in entry.options if o != 'progress') or 'none'}"
                       for name, entry in kinds.items())
    return f"""Optimise ``study``: the one entry point of planning scripts, the CLI (``energyopt optimise``) and the
    sweep (``[sweep.optimise]``). Every figure of the result is a closed-loop simulation; the optimum re-simulates
    exactly (``energyopt.simulate(result.optimised_study)``).

    Parameters
    ----------
    study :
        The study to optimise (:func:`energyopt.load_study`).
    vary :
        What to decide, a kind or a composition of kinds (parts joined by commas, in any order):

{lines}
    objective :
        ``energy`` (the cycle energy [J]), ``peak-current`` (the peak summed DC-side supply current [A]),
        ``weighted`` (E / E0 + weight * I / I0 with the baseline's E0, I0) or ``cost`` (hardware price + energy
        over the machine's life, the study's ``[economics]``).
    max_cycle_time_s :
        The cycle time to work at [s] (default: the study's own; the motion kinds may lengthen it, not shorten it).
    weight :
        The peak current's weight in ``weighted`` (>= 0, default 1).
    seed :
        Seed of the search (same seed, same answer; default 0).
    population, generations :
        Size of the limit search (``limits``: default 8 and 40).
    pareto :
        Also compute the Pareto front of energy and peak current (``limits``, ``hardware``).
    moves :
        The move indices to reshape (``trajectory``; default: every positioning move).
    progress :
        Called as the search goes on (:func:`energyopt.progress.optimiser_progress` draws a bar).

    A kind rejects an option it does not take (ArgumentError naming it); an unknown keyword is a TypeError.

    Returns
    -------
    OptimisationResult
        ``.baseline`` / ``.optimised`` (closed-loop results), ``.savings``, ``.decision``, ``.optimised_study``
        (a Study), ``.save(folder)`` (the files ``energyopt optimise`` writes).
    """


optimise.__doc__ = _documented(KINDS)
