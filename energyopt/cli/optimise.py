"""``energyopt optimise STUDY``: the dispatcher (optimisers.registry) with the command's options, the result's
files and a summary."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import InputError
from ..paths import safe_file_name
from .common import write_atomically


#: the optimise options given on the command line -> the dispatcher's keyword options
_OPTIMISE_ARGS = {"max_cycle_time": "max_cycle_time_s", "weight": "weight", "seed": "seed", "population": "population",
                  "generations": "generations", "moves": "moves"}


def _kinds_epilog() -> str:
    """--help's list of the atomic kinds, one line each, and the rule by which they compose (the registry's)."""
    from ..optimisers.registry import atomic_kinds, composition_rule
    kinds = atomic_kinds()
    width = max(len(k.name) for k in kinds) + 2
    lines = ["kinds (--vary KIND):"] + [f"  {k.name:<{width}}{k.summary}" for k in kinds]
    return "\n".join(lines + ["", f"compositions: {composition_rule()}.",
                               "Each kind's options: python -c 'import energyopt; help(energyopt.optimise)'."])


def add_parser(sub) -> None:
    """The ``optimise`` command's options."""
    opt = sub.add_parser("optimise", help="decide limits, timings, trajectories, sequencing or DC-link hardware that "
                         "minimise energy / peak supply current / cost", epilog=_kinds_epilog(),
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    opt.add_argument("study", help="study TOML file")
    opt.add_argument("--vary", default="limits", metavar="KIND",
                     help="what to decide: a kind below, or a composition of kinds (default: limits)")
    opt.add_argument("--moves", default=None, metavar="K,K,...",
                     help="--vary trajectory: the moves to shape, by index from 0 (default: every positioning move)")
    opt.add_argument("--objective", choices=("energy", "peak-current", "weighted", "cost"), default="energy",
                     help="cycle grid energy, peak supply current, energy/E0 + W * current/I0, or cost: hardware "
                          "price + energy cost over the machine's life ([economics]) (default: energy)")
    opt.add_argument("--max-cycle-time", type=float, default=None, metavar="S",
                     help="cycle time to meet [s] (default: the study's own)")
    opt.add_argument("--weight", type=float, default=None, metavar="W",
                     help="weight W of the weighted objective (default 1)")
    opt.add_argument("--pareto", action="store_true", help="also compute the closed-loop front: energy / peak current / "
                     "cycle time (--vary limits), energy / peak current / hardware price (with hardware)")
    opt.add_argument("--out", default=None, help="output folder (default: out/<study name>_optimised)")
    opt.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a study field by its dotted path (repeatable)")
    opt.add_argument("--seed", type=int, default=None, help="seed of the search (default 0)")
    opt.add_argument("--generations", type=int, default=None,
                     help="differential evolution generations (--vary limits; default 40)")
    opt.add_argument("--population", type=int, default=None,
                     help="population per decision variable (--vary limits; default 8)")
    opt.add_argument("--report", action=argparse.BooleanOptionalAction, default=True,
                     help="write DIR/report.html, one self-contained interactive report (default: on)")
    opt.add_argument("--quiet", action="store_true", help="no progress on stderr")


def _move_indices(text: str | None) -> list[int] | None:
    """``--moves 0,2`` -> [0, 2]."""
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    if not parts or not all(p.isdigit() and len(p) <= 6 for p in parts):
        raise InputError("--moves", "", f"is {text[:40]!r}; allowed: move indices from 0, separated by commas, e.g. 0,1")
    return [int(p) for p in parts]


def _optimise_options(args) -> dict:
    """The options the user gave (an option a kind does not take is the dispatcher's error, naming it)."""
    options = {key: getattr(args, arg) for arg, key in _OPTIMISE_ARGS.items() if getattr(args, arg) is not None}
    if "moves" in options:
        options["moves"] = _move_indices(options["moves"])
    if args.pareto:
        options["pareto"] = True
    return options


def run(args) -> int:
    """``energyopt optimise``: the dispatcher with the command's options, the result's files and a summary."""
    import inspect

    from ..study import load_study
    from ..optimisers.registry import check_options, kind, optimise

    entry = kind(args.vary)
    options = _optimise_options(args)
    check_options(entry, options)
    study = load_study(args.study, args.overrides)
    out = Path(args.out) if args.out else Path("out") / f"{safe_file_name(study.name)}_optimised"
    print(f"optimising {study.name} for {args.objective} ({entry.name}) ...", file=sys.stderr)
    from ..progress import optimiser_progress
    bar = None                                     # a bar over the generations of the limit search, else lines
    if entry.report.bar and not args.pareto:        # the kind says what counts its bar (core.Report)
        bar = options.get(entry.report.bar, inspect.signature(entry.function).parameters[entry.report.bar].default)
    progress = optimiser_progress(bar, args.quiet)
    result = optimise(study, vary=entry.name, objective=args.objective, progress=progress, **options)
    progress.close()
    from ..report.optimisation import write_result
    files = write_atomically(out, lambda folder: write_result(result, folder, html=args.report))
    from ..report.text import optimisation_lines
    for line in optimisation_lines(result.to_dict()):
        print(line)
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0
