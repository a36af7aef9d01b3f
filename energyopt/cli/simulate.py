"""``energyopt simulate STUDY``: the closed-loop simulation of a study, its files and its energy table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..paths import safe_file_name
from .common import write_atomically


def add_parser(sub) -> None:
    """The ``simulate`` command's options."""
    sim = sub.add_parser("simulate", help="closed-loop simulation of a study")
    sim.add_argument("study", help="study TOML file")
    sim.add_argument("--out", default=None, help="output folder (default: out/<study name>)")
    sim.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a study field by its dotted path, e.g. --set simulation.step_s=0.0005 (repeatable)")
    sim.add_argument("--no-plots", action="store_true", help="write summary.json and timeseries.csv only")
    sim.add_argument("--report", action=argparse.BooleanOptionalAction, default=True,
                     help="write DIR/report.html, one self-contained interactive report (default: on)")


def _print_table(summary: dict) -> None:
    from ..report.text import simulation_lines
    for line in simulation_lines(summary):
        print(line)


def run(args) -> int:
    """``energyopt simulate``: run the study in closed loop, write its files, print the energy table."""
    from ..sim.simulate import simulate
    from ..study import load_study

    study = load_study(args.study, args.overrides)
    out = Path(args.out) if args.out else Path("out") / safe_file_name(study.name)
    print(f"simulating {study.name}: {len(study.axes)} axes, {len(study.moves)} moves ...", file=sys.stderr)
    result = simulate(study)
    from ..sim.sizing import sizing
    verdicts = sizing(study, result)

    def write(folder):
        import json
        files = result.write(folder)
        files.append(folder / "sizing.json")
        files[-1].write_text(json.dumps({v.axis: v.to_dict() for v in verdicts}, indent=2) + "\n")
        if not args.no_plots:
            from ..report.plots import plot_result
            files.extend(plot_result(result, folder))
        if args.report:
            from ..report.html import simulation_page, write_report
            files.append(write_report(simulation_page(study, result, verdicts), folder))
        return files
    files = write_atomically(out, write)
    _print_table(result.summary())
    from ..report.text import sizing_lines
    for line in sizing_lines(verdicts):
        print(line)
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0
