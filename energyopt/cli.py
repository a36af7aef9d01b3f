"""Command line: a thin layer over the library API.

Exit status: 0 success, 1 a run that completed but failed its purpose (e.g. a validation case
failed), 2 invalid input (message on stderr, no traceback, nothing written).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

from .errors import EnergyoptError, InputError


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="energyopt", description="Energy of servo-driven motions: simulate and optimise.")
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="closed-loop simulation of a study")
    sim.add_argument("study", help="study TOML file")
    sim.add_argument("--out", default=None, help="output folder (default: out/<study name>)")
    sim.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a study field by its dotted path, e.g. --set simulation.step_s=0.0005 (repeatable)")
    sim.add_argument("--no-plots", action="store_true", help="write summary.json and timeseries.csv only")
    return parser


def _print_table(summary: dict) -> None:
    head = f"{'axis':<8}{'energy [J]':>12}{'consumed [J]':>14}{'recovered [J]':>15}{'user model [J]':>16}" \
           f"{'peak I [A]':>12}{'rms I [A]':>11}{'max FE [rad]':>14}"
    print(head)
    for name, a in summary["axes"].items():
        print(f"{name:<8}{a['energy_j']:>12.3f}{a['consumed_energy_j']:>14.3f}{a['recovered_energy_j']:>15.3f}"
              f"{a['user_model_energy_j']:>16.3f}{a['peak_current_a']:>12.3f}{a['rms_current_a']:>11.3f}"
              f"{a['max_following_error']:>14.2e}")
    print(f"total energy {summary['total_energy_j']:.3f} J over {summary['duration_s']:.3f} s")
    for fault in summary["faults"]:
        print(f"FAULT {fault['axis']} at {fault['time_s']:.3f} s: {fault['cause']}")


def _write_atomically(out: Path, write) -> list[Path]:
    """Write into a temporary folder beside ``out`` and move the files in only when all succeeded."""
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent, prefix=f".{out.name}-") as tmp:
        files = write(Path(tmp))
        out.mkdir(parents=True, exist_ok=True)
        moved = []
        for f in files:
            target = out / f.name
            shutil.move(str(f), target)
            moved.append(target)
    return moved


def cmd_simulate(args) -> int:
    from .simulate import simulate
    from .study import load_study

    study = load_study(args.study, args.overrides)
    out = Path(args.out) if args.out else Path("out") / study.name
    print(f"simulating {study.name}: {len(study.axes)} axes, {len(study.moves)} moves ...", file=sys.stderr)
    result = simulate(study)
    files = _write_atomically(out, lambda d: result.write(d, plots=not args.no_plots))
    _print_table(result.summary())
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed usage; its status 2 is ours too
        return int(exc.code or 0)
    try:
        if args.command == "simulate":
            return cmd_simulate(args)
    except InputError as exc:
        print(f"energyopt: error: {exc}", file=sys.stderr)
        return 2
    except EnergyoptError as exc:
        print(f"energyopt: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("energyopt: interrupted", file=sys.stderr)
        return 130
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
