"""Command line: a thin layer over the library API.

Exit status: 0 success, 1 a run that completed but failed its purpose (e.g. a validation case
failed), 2 invalid input (message on stderr, no traceback, nothing written).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import sys
import tempfile
from pathlib import Path

from ..errors import EnergyoptError, InputError, spell
from ..paths import safe_file_name

#: the library's parameters as this command line spells them, the one table of it: an error the library raises
#: names a parameter of its call (``max_cycle_time_s``), and the command shows it with the flag (``--max-cycle-time``)
FLAGS = {
    "overrides": "--set", "changes": "--set", "vary": "--vary", "objective": "--objective",
    "max_cycle_time_s": "--max-cycle-time", "weight": "--weight", "seed": "--seed", "population": "--population",
    "generations": "--generations", "pareto": "--pareto", "moves": "--moves", "out": "--out", "resume": "--resume",
    "workers": "--workers", "scheduler": "--scheduler", "what": "--what", "logs": "--log", "hold_out": "--hold-out",
    "columns": "--columns", "design_excitation": "--design-excitation", "mode": "--mode", "replay": "--replay",
    "measured": "--measured", "opcua": "--opcua",
}


def _message(exc: BaseException) -> str:
    """An energyopt error in the command line's words (FLAGS), as one line."""
    spelled = getattr(exc, "spelled", None)
    return _one_line(spelled(FLAGS) if callable(spelled) else spell(str(exc), FLAGS))


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="energyopt", description="Energy of servo-driven motions: simulate and optimise.")
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="closed-loop simulation of a study")
    sim.add_argument("study", help="study TOML file")
    sim.add_argument("--out", default=None, help="output folder (default: out/<study name>)")
    sim.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a study field by its dotted path, e.g. --set simulation.step_s=0.0005 (repeatable)")
    sim.add_argument("--no-plots", action="store_true", help="write summary.json and timeseries.csv only")
    sim.add_argument("--report", action=argparse.BooleanOptionalAction, default=True,
                     help="write DIR/report.html, one self-contained interactive report (default: on)")

    opt = sub.add_parser("optimise", help="choose per-move v/a/j limits (or path timings, or trajectories) that "
                         "minimise energy / peak supply current")
    opt.add_argument("study", help="study TOML file")
    from ..optimisers.registry import KINDS
    opt.add_argument("--vary", default="limits", metavar="KIND",
                     help=f"what to optimise, one of {', '.join(KINDS)}: "
                          + "; ".join(f"{k.name}: {k.summary}" for k in KINDS.values()))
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

    swp = sub.add_parser("sweep", help="run a design sweep over study fields (docs/sweep.md)")
    swp.add_argument("sweep", help="sweep TOML file")
    swp.add_argument("--out", default=None, help="output folder (default: out/<sweep file name>)")
    swp.add_argument("--workers", type=int, default=os.cpu_count() or 1, metavar="N",
                     help="local worker processes (default: the machine's cores)")
    swp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="run on a Dask distributed scheduler, e.g. tcp://host:8786 (extra energyopt[dask])")
    swp.add_argument("--resume", action="store_true", help="continue a sweep in --out: finished cases are kept")
    swp.add_argument("--quiet", action="store_true", help="no progress on stderr")
    swp.add_argument("--report", action=argparse.BooleanOptionalAction, default=True,
                     help="write DIR/report.html (default: on)")

    onl = sub.add_parser("online", help="run the twin beside a machine's command stream (docs/online.md)")
    onl.add_argument("study", help="study TOML file")
    source = onl.add_mutually_exclusive_group(required=True)
    source.add_argument("--listen", metavar="udp://HOST:PORT", help="receive frames on this UDP address")
    source.add_argument("--replay", metavar="FILE", help="a replay file (Parquet or CSV) instead of a live stream")
    onl.add_argument("--out", default=None, help="output folder (default: out/<study>_online)")
    onl.add_argument("--mode", choices=("tracking", "free"), default="tracking",
                     help="tracking: pull the twin toward the measured positions; free: commands only")
    onl.add_argument("--learn-frames", type=int, default=None,
                     help="normal frames the residual baseline learns on (default: two of the study's cycles)")
    onl.add_argument("--threshold", type=float, default=6.0, help="anomaly flag above this score")
    onl.add_argument("--opcua-certificate", default=None, metavar="FILE",
                     help="secure OPC UA: the server's certificate (DER or PEM); with --opcua-key and --opcua-users")
    onl.add_argument("--opcua-key", default=None, metavar="FILE", help="secure OPC UA: the server's private key (PEM)")
    onl.add_argument("--opcua-users", default=None, metavar="FILE",
                     help="secure OPC UA: who may connect (TOML [users], name = password hash; docs/online.md)")
    onl.add_argument("--idle", type=float, default=None, metavar="S",
                     help="for batch use: stop after this long without a frame [s] (default: run until stopped)")
    onl.add_argument("--quiet", action="store_true", help="no live status on stderr")
    onl.add_argument("--publish", default=None, metavar="udp://HOST:PORT", help="send a result frame per frame there")
    onl.add_argument("--opcua", default=None, metavar="opc.tcp://HOST:PORT/PATH",
                     help="serve the results as an OPC UA server (asyncua) at this endpoint")

    emu = sub.add_parser("emulate", help="play the machine: send a study's frames to a twin (docs/online.md)")
    emu.add_argument("study", help="study TOML file")
    emu.add_argument("--send", required=True, metavar="udp://HOST:PORT", help="where to send the frames")
    emu.add_argument("--cycles", type=int, default=1, help="repetitions of the study's run (default 1)")
    emu.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a study field by its dotted path, e.g. --set axes.A2.max_velocity_rad_s=1.0 "
                          "(repeatable): the machine runs that study")
    emu.add_argument("--inject", action="append", default=[], metavar="SPEC",
                     help="a deviation from a time (repeatable): AXIS:friction=K@T, AXIS:resistance=K@T (AXIS * for "
                          "every axis), AXIS:encoder=stuck@T, payload=KG@T or JOINT:mass=KG@T (KG added to the link "
                          "the joint moves), e.g. A2:friction=1.3@6.0")
    emu.add_argument("--positioning", action="store_true",
                     help="send the study's moves as positioning commands (mode 1) instead of CSP setpoints")
    emu.add_argument("--noise", type=float, default=0.0, metavar="A", help="current measurement noise [A rms]")
    emu.add_argument("--realtime", action="store_true", help="one frame per bus cycle of wall time")
    emu.add_argument("--seed", type=int, default=0, help="seed of the noise")
    emu.add_argument("--replay-file", default=None, metavar="FILE", help="also write the frames as a replay file")

    idn = sub.add_parser("identify", help="calibrate a study to a machine from its logs (docs/identify.md)")
    idn.add_argument("study", help="study TOML file")
    idn.add_argument("--log", nargs="+", default=[], metavar="FILE",
                     help="logs to fit (CSV or Parquet, the online replay format; docs/identify.md)")
    idn.add_argument("--design-excitation", action="store_true",
                     help="instead: write a study of moves that makes --what identifiable, to run and record")
    idn.add_argument("--seed", type=int, default=0, help="seed of the excitation search (default 0)")
    idn.add_argument("--hold-out", nargs="+", default=[], metavar="FILE", help="logs to judge the fit on")
    idn.add_argument("--what", default="friction,payload", metavar="LIST",
                     help="what to identify: friction, payload, inertia, losses (the motors' resistance and the "
                          "links' standby, from the links' voltage and supply current) (default: friction,payload)")
    idn.add_argument("--columns", default=None, metavar="MAP.toml", help="another logger's column names and units")
    idn.add_argument("--out", default=None, help="output folder (default: out/<study name>_identified)")
    idn.add_argument("--report", action=argparse.BooleanOptionalAction, default=True,
                     help="write DIR/report.html (default: on)")

    val = sub.add_parser("validate", help="run the validation cases against independent references")
    val.add_argument("--out", default=None, help="folder for validation.json and validation.md")
    val.add_argument("--json", default=None, metavar="FILE", help="write the cases as a JSON list to FILE")
    val.add_argument("--report", action=argparse.BooleanOptionalAction, default=True,
                     help="write DIR/report.html, one self-contained interactive report (default: on)")
    val.add_argument("--quiet", action="store_true", help="no progress on stderr")
    val.add_argument("--measured", default=None, metavar="PATH",
                     help="voraus-AD parquet file (default: ../shared/validation/voraus-ad/test.parquet)")
    return parser


def _move_indices(text: str | None) -> list[int] | None:
    """``--moves 0,2`` -> [0, 2]."""
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    if not parts or not all(p.isdigit() and len(p) <= 6 for p in parts):
        raise InputError("--moves", "", f"is {text[:40]!r}; allowed: move indices from 0, separated by commas, e.g. 0,1")
    return [int(p) for p in parts]


def _print_table(summary: dict) -> None:
    from ..report.text import simulation_lines
    for line in simulation_lines(summary):
        print(line)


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
    """``energyopt simulate``: run the study in closed loop, write its files, print the energy table."""
    from ..sim.simulate import simulate
    from ..study import load_study

    study = load_study(args.study, args.overrides)
    out = Path(args.out) if args.out else Path("out") / safe_file_name(study.name)
    print(f"simulating {study.name}: {len(study.axes)} axes, {len(study.moves)} moves ...", file=sys.stderr)
    result = simulate(study)

    def write(folder):
        files = result.write(folder)
        if not args.no_plots:
            from ..report.plots import plot_result
            files.extend(plot_result(result, folder))
        if args.report:
            from ..report.html import simulation_page, write_report
            files.append(write_report(simulation_page(study, result), folder))
        return files
    files = _write_atomically(out, write)
    _print_table(result.summary())
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


#: the optimise options given on the command line -> the dispatcher's keyword options
_OPTIMISE_ARGS = {"max_cycle_time": "max_cycle_time_s", "weight": "weight", "seed": "seed", "population": "population",
                  "generations": "generations", "moves": "moves"}


def _optimise_options(args) -> dict:
    """The options the user gave (an option a kind does not take is the dispatcher's error, naming it)."""
    options = {key: getattr(args, arg) for arg, key in _OPTIMISE_ARGS.items() if getattr(args, arg) is not None}
    if "moves" in options:
        options["moves"] = _move_indices(options["moves"])
    if args.pareto:
        options["pareto"] = True
    return options


def cmd_optimise(args) -> int:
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
    files = _write_atomically(out, lambda folder: write_result(result, folder, html=args.report))
    d = result.to_dict()
    s = d["savings"]
    print(f"cycle time {d['cycle_time_s']:.3f} s (closed loop)")
    energy, current = s["energy_percent"], s["peak_supply_current_percent"]
    print(f"cycle grid energy     {d['baseline']['cycle_energy_j']:10.2f} J -> {d['optimised']['cycle_energy_j']:10.2f} J "
          f"({abs(energy):.1f} % {'less' if energy >= 0 else 'more'})")
    print(f"peak supply current   {d['baseline']['peak_supply_current_a']:10.3f} A -> "
          f"{d['optimised']['peak_supply_current_a']:10.3f} A ({abs(current):.1f} % {'lower' if current >= 0 else 'higher'})")
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


def cmd_validate(args) -> int:
    """``energyopt validate``: the validation cases, their table and files; exit 1 when a case fails."""
    import json

    from ..validation import check_measured, format_table, run_validation

    if args.measured is not None:
        if not Path(args.measured).is_file():
            raise InputError("--measured", "", f"{args.measured} does not exist; allowed: the path of a voraus-AD "
                             "parquet file")
        check_measured(Path(args.measured))
    from ..progress import Progress
    progress = Progress(4, "group", args.quiet)
    cases = run_validation(Path(args.measured) if args.measured else None,
                           progress=lambda label: progress.step(f"validating: {label}"))
    progress.close()
    table = format_table(cases)
    print(table)
    payload = json.dumps([c.to_dict() for c in cases], indent=2) + "\n"
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(payload)
    if args.out or args.report:
        def write(folder):
            (folder / "validation.json").write_text(payload)
            (folder / "validation.md").write_text("```\n" + table + "\n```\n")
            files = [folder / "validation.json", folder / "validation.md"]
            if args.report:
                from ..report.html import validation_page, write_report
                files.append(write_report(validation_page(cases), folder))
            return files
        files = _write_atomically(Path(args.out) if args.out else Path("out") / "validation", write)
        print(f"wrote {', '.join(str(f) for f in files)}")
    failed = [c.name for c in cases if c.passed is False]
    skipped = [c.name for c in cases if c.skipped]
    passed = [c.name for c in cases if c.passed]
    reported = len(cases) - len(passed) - len(failed) - len(skipped)
    print(f"validation: {len(passed)} cases passed, {len(failed)} failed, {len(skipped)} skipped, "
          f"{reported} reported without a verdict")
    return 1 if failed else 0


def cmd_sweep(args) -> int:
    """``energyopt sweep``: the sweep's cases into results.parquet, its summary, figures and report."""
    import json

    from ..progress import Progress
    from ..stopping import Stopped, stop_reason
    from ..sweeps import case_ids, check_run_options, figures, finished_case_ids, read_sweep, run_sweep, summarise

    check_run_options(args.workers, args.scheduler)
    sweep = read_sweep(Path(args.sweep))
    out = Path(args.out) if args.out else Path("out") / safe_file_name(Path(args.sweep).stem)
    print(f"sweeping {len(sweep['cases'])} cases of {sweep['study'].name} ({sweep['design']}, {sweep['action']}) "
          f"{'on ' + args.scheduler if args.scheduler else f'with {args.workers} workers'} ...", file=sys.stderr)
    progress = Progress(len(sweep["cases"]), "case", args.quiet)
    try:
        results = run_sweep(sweep, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                            progress=lambda n: progress.step("cases", f"{n} more done",
                                                             to=progress.bar.n + n if progress.bar else None))
    except (KeyboardInterrupt, Stopped) as exc:
        progress.close()
        name, status = stop_reason(exc)
        kept = len(finished_case_ids(out) & set(case_ids(sweep)))
        print(f"energyopt: stopped by {name}: {kept} of {len(sweep['cases'])} cases are kept in {out / 'parts'}; "
              "the same command with --resume runs the rest", file=sys.stderr)
        return status
    progress.close()
    summary = summarise(sweep, results)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    files = [results, out / "summary.json"] + figures(sweep, results, out)
    if args.report:
        from ..report.html import sweep_page, write_report
        files.append(write_report(sweep_page(sweep, results, summary), out))
    print(f"{summary['cases']} cases: {summary['by_status']['ok']} ok, {summary['by_status']['fault']} with a fault, "
          f"{summary['by_status']['invalid']} invalid")
    for key in ("least_cycle_energy", "least_peak_supply_current"):
        if key in summary:
            best = summary[key]
            print(f"{key.replace('_', ' ')}: case {best['case']}, {best['cycle_energy_j']:.2f} J, "
                  f"{best['peak_supply_current_a']:.3f} A")
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


def _udp_address(text: str, option: str) -> tuple[str, int]:
    import re
    match = re.fullmatch(r"udp://([A-Za-z0-9.\-]+):(\d{1,5})", text or "")
    if not match or not 1 <= int(match.group(2)) <= 65535:
        raise InputError(option, "", f"is {str(text)[:60]!r}; allowed: udp://HOST:PORT, e.g. udp://127.0.0.1:15001")
    return match.group(1), int(match.group(2))


def _check_online_options(args):
    """The online command's options, each against its range (exit 2 naming the option); the OPC UA server's
    secure mode (None: the plain mode, or no server)."""
    import math
    if args.learn_frames is not None and not 1 <= args.learn_frames <= 10_000_000:
        raise InputError("--learn-frames", "", f"is {args.learn_frames}; allowed: 1 to 10^7")
    if not (math.isfinite(args.threshold) and 0 < args.threshold <= 1e6):
        raise InputError("--threshold", "", f"is {args.threshold}; allowed: a score above 0 and at most 10^6")
    if args.idle is not None and not (math.isfinite(args.idle) and 0 < args.idle <= 1e6):
        raise InputError("--idle", "", f"is {args.idle}; allowed: a time above 0 and at most 10^6 s (or leave it "
                         "out: the twin then runs until it is stopped)")
    if args.opcua is not None:
        _opcua_address(args.opcua)
        import importlib.util
        if importlib.util.find_spec("asyncua") is None:
            raise InputError("--opcua", "", "needs asyncua: pip install 'energyopt[online]'")
        return _opcua_security(args)
    if args.opcua_certificate or args.opcua_key or args.opcua_users:
        raise InputError("--opcua-certificate" if args.opcua_certificate else "--opcua-key" if args.opcua_key
                         else "--opcua-users", "", "goes with --opcua opc.tcp://HOST:PORT")
    return None


def _opcua_security(args):
    """The OPC UA server's secure mode from the options (None: the plain mode), its files checked."""
    given = [bool(args.opcua_certificate), bool(args.opcua_key)]
    if not any(given) and not args.opcua_users:
        return None
    if not all(given):
        missing = "--opcua-key" if given[0] else "--opcua-certificate"
        raise InputError(missing, "", "missing; the secure mode needs the server's certificate and its private key")
    if not args.opcua_users:
        raise InputError("--opcua-users", "", "missing; a secure server takes no anonymous session: a users file "
                         "(docs/online.md) names who may connect")
    from ..online.opcua import OpcUaSecurity, read_users
    for option, path in (("--opcua-certificate", args.opcua_certificate), ("--opcua-key", args.opcua_key),
                         ("--opcua-users", args.opcua_users)):
        if not Path(path).is_file():
            raise InputError(option, str(path), "no such file")
    return OpcUaSecurity(Path(args.opcua_certificate), Path(args.opcua_key), read_users(Path(args.opcua_users)))


def _opcua_address(text: str) -> tuple[str, int, str]:
    """HOST, PORT and PATH of opc.tcp://HOST:PORT[/PATH], the host and the port explicit (no silent bind to every
    interface or to a random port)."""
    import re
    match = re.fullmatch(r"opc\.tcp://([A-Za-z0-9.\-]+|\[[0-9A-Fa-f:.]+\]):(\d{1,5})(/[A-Za-z0-9._~/\-]*)?", text or "")
    if not match or not 1 <= int(match.group(2)) <= 65535:
        raise InputError("--opcua", "", f"is {str(text)[:60]!r}; allowed: opc.tcp://HOST:PORT[/PATH] with the address "
                         "to bind (e.g. 127.0.0.1, or 0.0.0.0 for every interface, said explicitly) and a port 1-65535")
    return match.group(1), int(match.group(2)), match.group(3) or ""


def cmd_online(args) -> int:
    """``energyopt online``: the twin beside a machine's command stream (UDP or a replay file), its log and figures."""
    from ..online import Twin, read_replay
    from ..online.service import serve
    from ..study import load_study

    security = _check_online_options(args)
    study = load_study(args.study)
    address = _udp_address(args.listen, "--listen") if args.listen else None
    frames = read_replay(args.replay, study) if args.replay else None
    out = Path(args.out) if args.out else Path("out") / f"{safe_file_name(study.name)}_online"
    twin = Twin(study, mode=args.mode, learn_frames=args.learn_frames, threshold=args.threshold)
    publishers = []
    if args.publish:
        from ..online import UdpPublisher
        publishers.append(UdpPublisher(*_udp_address(args.publish, "--publish"), twin))
    if args.opcua:
        from ..online.opcua import OpcUaPublisher
        publishers.append(OpcUaPublisher(args.opcua, twin, security))
    if frames is None:
        print(f"listening on udp://{address[0]}:{address[1]} "
              f"({'until stopped' if args.idle is None else f'until {args.idle:g} s without a frame'}) ...",
              file=sys.stderr)
    quiet = args.quiet
    summary = serve(twin, out, frames=frames, address=address, idle_s=args.idle, publishers=publishers,
                    tell=None if quiet else lambda text: print(text, file=sys.stderr),
                    progress=None if quiet or not sys.stderr.isatty() else
                    lambda n, t: print(f"\r{n} frames, t = {t:.2f} s", end="", file=sys.stderr))
    from ..report.text import online_lines
    for line in online_lines(summary, out):
        print(line)
    return 0


def cmd_emulate(args) -> int:
    """``energyopt emulate``: play the machine: send a study's frames (with deviations and noise) to a twin."""
    from ..online import emulated_frames, replay_rows, send_udp, write_replay
    from ..study import load_study

    study = load_study(args.study, args.overrides)
    host, port = _udp_address(args.send, "--send")
    if not 1 <= args.cycles <= 100_000:
        raise InputError("--cycles", "", f"is {args.cycles}; allowed: 1 to 100000")
    if not (args.noise >= 0 and args.noise < 1e3):
        raise InputError("--noise", "", f"is {args.noise}; allowed: 0 to 1000 A")
    inject = [spec for text in args.inject for spec in _injection(text, study)]
    frames = emulated_frames(study, inject=inject, noise_a=args.noise, seed=args.seed, cycles=args.cycles,
                             command="positioning" if args.positioning else "csp")
    if args.replay_file:
        write_replay(Path(args.replay_file), replay_rows(frames, study))
    send_udp(frames, host, port, study.simulation.bus_cycle_s if args.realtime else None)
    print(f"sent {len(frames)} frames to udp://{host}:{port}")
    return 0


def _injection(text: str, study) -> list[dict]:
    """One --inject SPEC as the emulator's deviations (``*`` as the axis: one for each axis)."""
    joints = list(study.mechanics.model.names)[1:]
    allowed = (f"allowed: AXIS:friction=K@T, AXIS:resistance=K@T (AXIS an axis of the study: "
               f"{', '.join(study.axis_names)}, or * for every axis), AXIS:encoder=stuck@T, payload=KG@T or "
               f"JOINT:mass=KG@T (KG added to the link JOINT moves: {', '.join(joints)}); K from 0 to 100, KG from "
               "-1000 to 1000, T from 0 to 1e6 s")
    number = r"([0-9]+(?:\.[0-9]*)?(?:[eE][+-]?[0-9]+)?)"
    axis = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_-]*|\*):(friction|resistance)=" + number + "@" + number, text)
    stuck = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_-]*):encoder=stuck@" + number, text)
    payload = re.fullmatch(r"payload=" + number + "@" + number, text)
    link = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_./-]*):mass=([+-]?" + number[1:] + "@" + number, text)
    out = []
    if axis and (axis.group(1) in study.axis_names or axis.group(1) == "*") and float(axis.group(3)) <= 100:
        names = study.axis_names if axis.group(1) == "*" else [axis.group(1)]
        out = [{"axis": name, axis.group(2): float(axis.group(3)), "from_s": float(axis.group(4))} for name in names]
    elif stuck and stuck.group(1) in study.axis_names:
        out = [{"axis": stuck.group(1), "encoder": "stuck", "from_s": float(stuck.group(2))}]
    elif payload and float(payload.group(1)) <= 1e4:
        out = [{"payload_kg": float(payload.group(1)), "from_s": float(payload.group(2))}]
    elif link and link.group(1) in joints and abs(float(link.group(2))) <= 1e3:
        model = study.mechanics.model
        mass = model.inertias[model.getJointId(link.group(1))].mass
        if not mass + float(link.group(2)) > 0:
            raise InputError("--inject", "", f"is {text[:60]!r}: the link {link.group(1)} moves has {mass:.4g} kg; "
                             f"allowed: a change that leaves it a positive mass (more than {-mass:.4g} kg)")
        out = [{"joint": link.group(1), "link_mass_kg": float(link.group(2)), "from_s": float(link.group(3))}]
    if not out or not out[0]["from_s"] <= 1e6:
        raise InputError("--inject", "", f"is {text[:60]!r}; {allowed}")
    return out


def cmd_identify(args) -> int:
    """``energyopt identify``: calibrate the study to a machine's logs and write the calibrated study."""
    import json

    import tomli_w

    from ..identify import calibrated_document, identify, parse_what
    from ..identify.logs import read_column_map, read_log
    from ..study import load_study

    what = parse_what(args.what)
    if not args.design_excitation and not args.log:
        raise InputError("--log", "", "missing; allowed: one or more logs to fit, or --design-excitation")
    if not 0 <= args.seed < 2 ** 32:
        raise InputError("--seed", "", f"is {args.seed}; allowed: an integer from 0 to {2 ** 32 - 1}")
    study = load_study(args.study)
    if args.design_excitation:
        from ..identify import MECHANICAL
        if not any(w in MECHANICAL for w in what):
            raise InputError("--what", "", f"is {args.what!r} with --design-excitation; allowed: one or more of "
                             f"{', '.join(MECHANICAL)} (the excitation is designed for what the current shows)")
        return _design_excitation(args, study, tuple(w for w in what if w in MECHANICAL))
    columns = read_column_map(args.columns)
    links = "losses" in what                       # the loss chain is identified from the links' DC side
    logs = [read_log(p, study, columns, need_links=links) for p in args.log]
    hold_out = [read_log(p, study, columns, need_links=links) for p in args.hold_out]
    out = Path(args.out) if args.out else Path("out") / f"{safe_file_name(study.name)}_identified"
    print(f"identifying {', '.join(what)} of {study.name} from {len(logs)} log(s) ...", file=sys.stderr)
    ident = identify(study, logs, hold_out, what)
    document = calibrated_document(ident)

    def write(folder):
        files = [folder / "identification.json", folder / "calibrated_study.toml"]
        files[0].write_text(json.dumps(ident.to_dict(), indent=2) + "\n")
        files[1].write_text("# Written by energyopt identify: the study calibrated to the logs (docs/identify.md).\n"
                            + tomli_w.dumps(document))
        load_study(files[1])                       # it loads (else nothing is written)
        if args.report:
            from ..report.html import identification_page, write_report
            files.append(write_report(identification_page(ident), folder))
        return files
    files = _write_atomically(out, write)
    d = ident.to_dict()
    if ident.fit is not None:
        print(f"condition number of the base regressor {d['condition_number']:.3g}, {len(d['base_parameters'])} base "
              "parameters")
    if ident.losses is not None:
        chain = d["losses"]
        print("copper factor " + ", ".join(f"{a} {v:.4g} +- {chain['copper_factor_standard_error'][a]:.2g}"
                                            for a, v in chain["copper_factor"].items())
              + "; standby " + ", ".join(f"{b} {v:.4g} W" for b, v in chain["standby_w"].items()))
        for log, links_ in d["link_energies"].items():
            print(f"DC energy {Path(log).name}: " + ", ".join(
                f"{b} before {v['before_error_percent']:+.2f} %, after {v['after_error_percent']:+.2f} %"
                for b, v in links_.items()))
    for tag in ("before", "after"):
        for log, axes in d["residuals"][tag].items():
            cells = ", ".join(f"{a} {v['rms_error_a']:.4f} A rms, energy {v['energy_error_percent']:+.2f} %"
                              for a, v in axes.items())
            print(f"{tag:6s} {Path(log).name}: {cells}")
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


def _design_excitation(args, study, what) -> int:
    import json

    import tomli_w

    from ..identify.excitation import design_excitation
    from ..study import load_study

    out = Path(args.out) if args.out else Path("out") / f"{safe_file_name(study.name)}_excitation"
    print(f"designing an excitation of {study.name} for {', '.join(what)} (seed {args.seed}) ...", file=sys.stderr)
    e = design_excitation(study, what, args.seed)

    def write(folder):
        files = [folder / "excitation_study.toml", folder / "excitation.json"]
        files[0].write_text("# Written by energyopt identify --design-excitation: run it on the machine, record it and "
                            "identify from the log (docs/identify.md).\n" + tomli_w.dumps(e.document))
        files[1].write_text(json.dumps({"study": study.name, "what": list(what), "seed": args.seed,
                                        "condition_number": e.condition_number,
                                        "study_condition_number": e.study_condition_number,
                                        "base_parameters": e.base_columns,
                                        "targets_rad": e.targets.tolist(), "speed_shares": e.speeds.tolist()},
                                       indent=2) + "\n")
        load_study(files[0])                       # it loads (else nothing is written)
        return files
    files = _write_atomically(out, write)
    print(f"condition number {e.condition_number:.3g} (the study's own moves: {e.study_condition_number:.3g}) over "
          f"{e.base_columns} base parameters")
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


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


_COMMANDS = {"simulate": cmd_simulate, "optimise": cmd_optimise, "validate": cmd_validate, "sweep": cmd_sweep,
             "online": cmd_online, "emulate": cmd_emulate, "identify": cmd_identify}


def _command(args) -> int:
    """Run the parsed command."""
    return _COMMANDS[args.command](args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
