"""``energyopt sweep SWEEP``: a design sweep's cases into one Parquet table, its summary, figures and report."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..paths import safe_file_name


def add_parser(sub) -> None:
    """The ``sweep`` command's options."""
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


def run(args) -> int:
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
    from ..report.text import sweep_lines
    for line in sweep_lines(summary):
        print(line)
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0
