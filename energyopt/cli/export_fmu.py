"""``energyopt export-fmu STUDY --out NAME.fmu``: the study's drive twin as an FMI co-simulation unit."""

from __future__ import annotations

from pathlib import Path



def add_parser(sub) -> None:
    """The ``export-fmu`` command's options."""
    exp = sub.add_parser("export-fmu", help="the study's drive twin as an FMI co-simulation FMU for "
                                             "virtual-commissioning tools (docs/fmu.md)")
    exp.add_argument("study", help="study TOML file")
    exp.add_argument("--out", default=None, metavar="NAME.fmu", help="the FMU to write (default: <study name>.fmu)")
    exp.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a study field by its dotted path before the export (repeatable)")
    exp.add_argument("--portable", action="store_true",
                     help="a binary for any processor of this platform (no AVX2; about 1.5 times slower)")
    exp.add_argument("--fmi", default="2", choices=["2", "3"], help="FMI version: 2 (FMI 2.0, the default) or 3 (FMI 3.0)")


def run(args) -> int:
    """``energyopt export-fmu``: compile and pack the FMU; print its interface's size and where it is."""
    from ..fmu import export_fmu
    from ..paths import safe_file_name
    from ..study import load_study
    study = load_study(args.study, args.overrides)
    out = Path(args.out) if args.out else Path(f"{safe_file_name(study.name)}.fmu")
    exported = export_fmu(study, out, args.fmi, portable=args.portable)
    counts = {c: sum(1 for v in exported.variables if v.causality == c) for c in ("input", "output", "parameter")}
    print(f"wrote {exported.path}: FMI {exported.fmi_version} co-simulation, {counts['input']} inputs, "
          f"{counts['output']} outputs, {counts['parameter']} parameters; communication step "
          f"{study.simulation.bus_cycle_s:g} s (docs/fmu.md)")
    return 0
