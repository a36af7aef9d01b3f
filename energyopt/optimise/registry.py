"""The registry of decision kinds and the one dispatcher, :func:`optimise`, that the CLI, the sweep and planning
scripts call (as qpsolvers keeps one registry of solvers behind one ``solve_qp``).

A kind is what an optimiser varies: ``limits`` (limits.py), ``timing`` (timing.py), ``trajectory``
(trajectory.py), ``sequence`` (sequence.py), ``hardware`` (hardware.py), and the compositions that exist:
``limits,sequence`` (sequence.py), ``trajectory,sequence`` (cell_motion.py) and the hardware with each motion
kind of a cell (compose.py). Each entry
names its function, the options it takes, and its parts; a composition is found whatever order its parts are
written in. An option a kind does not take is an error naming the option and what the kind takes, so no option
is silently dropped.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from ..errors import InputError
from ..study import Study
from . import cell_motion, hardware, limits, sequence, timing, trajectory
from .compose import compose
from .core import OBJECTIVES, OPTIONS, OptimisationResult, check_options as check_values, priced


@dataclass(frozen=True)
class Kind:
    """One decision kind: what it varies, the function that optimises it and the options that function takes."""

    name: str
    function: Callable[..., OptimisationResult]
    options: tuple[str, ...]
    summary: str

    @property
    def parts(self) -> frozenset[str]:
        return frozenset(self.name.split(","))


def _composed(motion: str) -> Callable[..., OptimisationResult]:
    """The hardware decision composed with the motion kind ``motion`` (compose.py), which gets its own options."""
    def run(study: Study, **options) -> OptimisationResult:
        return compose(study, KINDS[motion].function, motion, f"hardware,{motion}", **options)
    return run


KINDS: dict[str, Kind] = {k.name: k for k in (
    Kind("limits", limits.optimise, ("max_cycle_time_s", "weight", "pareto", "seed", "population", "generations",
                                     "progress"),
         "v/a/j limits and dwell split of positioning moves (default)"),
    Kind("timing", timing.optimise_timing, ("max_cycle_time_s", "progress"),
         "the energy-optimal timing of path moves (a convex program)"),
    Kind("trajectory", trajectory.optimise_trajectory, ("max_cycle_time_s", "moves", "weight", "progress"),
         "minimum-energy trajectories of positioning moves, streamed in CSP mode (casadi + ipopt)"),
    Kind("sequence", sequence.optimise_sequence, ("weight", "seed", "progress"),
         "when each sequence of a cell starts in the cycle (and the order of free moves)"),
    Kind("limits,sequence", sequence.optimise_limits_and_sequence, ("weight", "seed", "progress"),
         "both: each sequence's speed with the offsets, by coordinate descent"),
    Kind("hardware", hardware.optimise_hardware, ("weight", "pareto", "progress"),
         "each DC link's supply, brake resistor and capacitor modules from the study's [hardware] catalogue"),
    Kind("trajectory,sequence", cell_motion.optimise_cell_trajectory, ("weight", "seed", "progress"),
         "a cell's moves as minimum-energy trajectories in their sequence's spare time, the offsets searched again"),
    Kind("timing,sequence", cell_motion.optimise_cell_timing, ("weight", "seed", "progress"),
         "a cell's path moves timed energy-optimally in their sequence's spare time, the offsets searched again"),
)}
KINDS.update({f"hardware,{motion}": Kind(
    f"hardware,{motion}", _composed(motion),
    tuple(dict.fromkeys(("weight", "pareto") + tuple(o for o in KINDS[motion].options if o != "pareto"))),
    f"the hardware with {motion}, alternated until the closed loop gains nothing")
    for motion in ("sequence", "trajectory,sequence", "timing,sequence", "limits,sequence", "limits", "trajectory",
                   "timing")})


def kind(vary: str) -> Kind:
    """The registered kind of ``vary`` ("limits", "sequence,limits", ...); InputError listing the kinds."""
    parts = frozenset(p.strip() for p in str(vary).split(","))
    for entry in KINDS.values():
        if entry.parts == parts:
            return entry
    raise InputError("--vary", "", f"is {vary!r}; allowed: {', '.join(KINDS)}")


def check_options(entry: Kind, options: dict[str, Any]) -> None:
    """Each option one that ``entry`` takes and within its range; InputError naming the option as the command
    line spells it."""
    for name in options:
        if name not in entry.options:
            option = OPTIONS.get(name)
            takes = ", ".join(OPTIONS[o].flag for o in entry.options if o != "progress") or "none"
            raise InputError(option.flag if option else name, "", f"--vary {entry.name} does not take this option; "
                             f"allowed with --vary {entry.name}: {takes}")
    check_values(**options)


def optimise(study: Study, vary: str = "limits", objective: str = "energy", **options) -> OptimisationResult:
    """Optimise ``study`` by the decision kind ``vary`` for ``objective`` (energy, peak-current, weighted, cost) with
    that kind's options (:data:`KINDS`): the one entry point of the CLI (``energyopt optimise --vary``), the sweep
    (``[sweep.optimise]``) and planning scripts (``energyopt.optimise(study, vary=..., ...)``). Returns the
    kind's closed-loop :class:`~energyopt.optimise.core.OptimisationResult`."""
    entry = kind(vary)
    if objective not in OBJECTIVES:
        raise InputError("--objective", "", f"is {objective!r}; allowed: {', '.join(OBJECTIVES)}")
    check_options(entry, options)
    if objective == "cost" and "hardware" not in entry.parts:
        # motion alone does not change the hardware's price: the least cost is the least energy
        return priced(entry.function(study, objective="energy", **options))
    return entry.function(study, objective=objective, **options)
