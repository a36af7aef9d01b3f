"""``energyopt validate``: the validation cases against independent references, their table and files."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import InputError
from .common import write_atomically


def add_parser(sub) -> None:
    """The ``validate`` command's options."""
    val = sub.add_parser("validate", help="run the validation cases against independent references")
    val.add_argument("--out", default=None, help="folder for validation.json and validation.md")
    val.add_argument("--json", default=None, metavar="FILE", help="write the cases as a JSON list to FILE")
    val.add_argument("--report", action=argparse.BooleanOptionalAction, default=True,
                     help="write DIR/report.html, one self-contained interactive report (default: on)")
    val.add_argument("--quiet", action="store_true", help="no progress on stderr")
    val.add_argument("--measured", default=None, metavar="PATH",
                     help="voraus-AD parquet file (default: ../shared/validation/voraus-ad/test.parquet)")


def run(args) -> int:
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
        files = write_atomically(Path(args.out) if args.out else Path("out") / "validation", write)
        print(f"wrote {', '.join(str(f) for f in files)}")
    failed = [c.name for c in cases if c.passed is False]
    skipped = [c.name for c in cases if c.skipped]
    passed = [c.name for c in cases if c.passed]
    reported = len(cases) - len(passed) - len(failed) - len(skipped)
    print(f"validation: {len(passed)} cases passed, {len(failed)} failed, {len(skipped)} skipped, "
          f"{reported} reported without a verdict")
    return 1 if failed else 0
