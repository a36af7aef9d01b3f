"""Command line: a thin layer over the library API.

Exit status: 0 success, 1 a run that completed but failed its purpose (e.g. a validation case
failed), 2 invalid input (message on stderr, no traceback, nothing written).
"""

from __future__ import annotations

import argparse
import sys

from ..errors import EnergyoptError, InputError, spell
from . import emulate, export_fmu, identify, online, optimise, simulate, sweep, validate

#: the library's parameters as this command line spells them, the one table of it: an error the library raises
#: names a parameter of its call (``max_cycle_time_s``), and the command shows it with the flag (``--max-cycle-time``)
FLAGS = {
    "overrides": "--set", "changes": "--set", "vary": "--vary", "objective": "--objective",
    "max_cycle_time_s": "--max-cycle-time", "weight": "--weight", "seed": "--seed", "population": "--population",
    "generations": "--generations", "pareto": "--pareto", "moves": "--moves", "out": "--out", "resume": "--resume",
    "workers": "--workers", "scheduler": "--scheduler", "what": "--what", "logs": "--log", "hold_out": "--hold-out",
    "columns": "--columns", "design_excitation": "--design-excitation", "mode": "--mode", "replay": "--replay",
    "measured": "--measured", "opcua": "--opcua", "force": "--force", "fmi_version": "--fmi",
    "portable": "--portable",
}


#: the commands, in the order --help lists them: each module its options (add_parser) and its run
COMMANDS = {"simulate": simulate, "optimise": optimise, "sweep": sweep, "online": online, "emulate": emulate,
            "identify": identify, "validate": validate, "export-fmu": export_fmu}


def _message(exc: BaseException) -> str:
    """An energyopt error in the command line's words (FLAGS), as one line."""
    spelled = getattr(exc, "spelled", None)
    return _one_line(spelled(FLAGS) if callable(spelled) else spell(str(exc), FLAGS))


def _parser() -> argparse.ArgumentParser:
    """The command line: each command's options from its own module (COMMANDS)."""
    parser = argparse.ArgumentParser(prog="energyopt", description="Energy of servo-driven motions: simulate and optimise.")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in COMMANDS.values():
        module.add_parser(sub)
    return parser


def _one_line(message: str, limit: int = 2000) -> str:
    """A message as one line (a user's value may hold a newline), cut to ``limit`` characters."""
    flat = " ".join(message.split("\n"))
    return flat if len(flat) <= limit else flat[:limit] + " ..."


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one line each, in the same form as errors (what energyopt ignores or assumes)."""
    print(f"energyopt: warning: {_one_line(str(message))}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """The command line's entry point: parse ``argv``, run the command; 0 ok, 1 failed its purpose, 2 bad input."""
    import warnings
    previous = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        return _main(argv)
    finally:
        warnings.showwarning = previous


def _main(argv: list[str] | None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed usage; its status 2 is ours too
        return int(exc.code or 0)
    from ..stopping import Stopped, stop_on_signals, stop_reason
    try:
        with stop_on_signals():
            return _command(args)
    except InputError as exc:
        print(f"energyopt: error: {_message(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:  # an output folder that cannot be written (a file in the way, no permission)
        print(f"energyopt: error: cannot write the output: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except MemoryError:
        print("energyopt: error: out of memory; the run is larger than this machine can hold (shorten it or "
              "raise simulation.step_s)", file=sys.stderr)
        return 2
    except EnergyoptError as exc:
        print(f"energyopt: error: {_message(exc)}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, Stopped) as exc:
        name, status = stop_reason(exc)
        print(f"energyopt: stopped by {name}", file=sys.stderr)
        return status


def _command(args) -> int:
    """Run the parsed command."""
    return COMMANDS[args.command].run(args)

