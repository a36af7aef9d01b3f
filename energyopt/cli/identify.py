"""``energyopt identify STUDY``: calibrate the study to a machine's logs, or design an excitation to record."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import InputError
from ..paths import safe_file_name
from .common import write_atomically


def add_parser(sub) -> None:
    """The ``identify`` command's options."""
    idn = sub.add_parser("identify", help="calibrate a study to a machine from its logs (docs/identify.md)")
    idn.add_argument("study", help="study TOML file")
    idn.add_argument("--log", nargs="+", default=[], metavar="FILE",
                     help="logs to fit (CSV or Parquet, the online replay format; docs/identify.md)")
    idn.add_argument("--design-excitation", action="store_true",
                     help="instead: write a study of moves that makes --what identifiable, to run and record")
    idn.add_argument("--seed", type=int, default=0, help="seed of the excitation search (default 0)")
    idn.add_argument("--hold-out", nargs="+", default=[], metavar="FILE",
                     help="logs to judge the fit on (default: the last quarter of each --log, kept out of the fit)")
    idn.add_argument("--force", action="store_true",
                     help="write the calibration even where it predicts the held-out logs worse than the study")
    idn.add_argument("--what", default="friction,payload", metavar="LIST",
                     help="what to identify: friction, payload, inertia, losses (the motors' resistance and the "
                          "links' standby, from the links' voltage and supply current) (default: friction,payload)")
    idn.add_argument("--columns", default=None, metavar="MAP.toml", help="another logger's column names and units")
    idn.add_argument("--out", default=None, help="output folder (default: out/<study name>_identified)")
    idn.add_argument("--report", action=argparse.BooleanOptionalAction, default=True,
                     help="write DIR/report.html (default: on)")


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
    files = write_atomically(out, write)
    print(f"condition number {e.condition_number:.3g} (the study's own moves: {e.study_condition_number:.3g}) over "
          f"{e.base_columns} base parameters")
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


def run(args) -> int:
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
    document = calibrated_document(ident, force=args.force)     # refused where it predicts worse (the guard)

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
    files = write_atomically(out, write)
    from ..report.text import identification_lines
    for line in identification_lines(ident.to_dict()):
        print(line)
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0
