"""The drive-train decision's tables (optimisers/drivetrain.py's statistics): each axis' train as written and
chosen with its price, both sizing verdicts side by side, and each change alone; one list of {title, columns,
rows} that report.md and report.html render."""

from __future__ import annotations

from .text import sizing_columns


def _train(t: dict) -> list[str]:
    return [str(t.get("motor") or "(not in the catalogue)"), str(t.get("gearbox") or "(not in the catalogue)"),
            str(t.get("drive") or "(not in the catalogue)")]


def _verdict_rows(stats: dict) -> tuple[list[str], list[list[str]]]:
    """The verdicts as written and chosen, an axis' two rows together, utilisations in %."""
    sizing = stats["sizing"]
    columns = sizing_columns(name for part in ("baseline", "optimised") for v in sizing[part].values()
                             for name in v["limits"])
    rows = []
    for axis in sizing["optimised"]:
        for part, label in (("baseline", "as written"), ("optimised", "chosen")):
            limits = sizing[part][axis]["limits"]
            rows.append([axis, label] + [f"{100 * limits[n]['utilisation']:.1f}" + (
                " OVER" if limits[n]["utilisation"] > 1 else "") if n in limits else "-" for n, _ in columns])
    return ["axis", "train"] + [label for _, label in columns], rows


def drivetrain_tables(result) -> list[dict]:
    """The tables of a drive-train decision (none for another kind)."""
    st = result.stats
    if "drivetrain" not in st or "sizing" not in st:
        return []
    cur = result.study.economics.currency
    tables = [{"title": "Drive trains as written and chosen", "columns": [
        "axis", "motor as written", "gearbox as written", "drive as written", "motor chosen", "gearbox chosen",
        "drive chosen", "ratio", f"price chosen [{cur}]"],
        "rows": [[axis] + _train(st["baseline_drivetrain"][axis]) + _train(t) + [f"{t['gear_ratio']:g}",
                                                                                f"{t['price']:,.0f}"]
                 for axis, t in st["drivetrain"].items()]}]
    columns, rows = _verdict_rows(st)
    tables.append({"title": "Sizing verdict as written and chosen: utilisation of each limit [%] (docs/sizing.md)",
                   "columns": columns, "rows": rows})
    unpriced = st.get("cost", {}).get("baseline_unpriced") or []
    tables.append({"title": "Each axis' change alone against the study as written (closed loop)" + (
        f"; as written, not in the catalogue and so not priced: {', '.join(unpriced)}" if unpriced else ""),
        "columns": ["axis", "change", "motor", "gearbox", "drive", "cycle grid energy [J]", "saved [J]",
                    "within every limit"],
        "rows": [[c["axis"], c["change"]] + _train(c["train"]) + [
            "-" if c["cycle_energy_j"] is None else f"{c['cycle_energy_j']:.2f}",
            "-" if c["energy_saved_j"] is None else f"{c['energy_saved_j']:+.2f}",
            "yes" if c["within_limits"] else "no: " + ", ".join(c["over"])] for c in st.get("changes", [])]})
    rule = st.get("sizing_tool_rule")
    if rule and rule.get("drivetrain"):
        tables.append({"title": f"Beside it, a sizing tool's choice ({rule['rule']}), in closed loop",
                       "columns": ["axis", "motor", "gearbox", "drive", "cycle grid energy [J]", f"price [{cur}]",
                                   "within every limit"],
                       "rows": [[axis] + _train(t) + [
                           "-" if rule["cycle_energy_j"] is None else f"{rule['cycle_energy_j']:.2f}",
                           f"{t['price']:,.0f}", "yes" if rule["within_limits"] else "no: " + ", ".join(rule["over"])]
                           for axis, t in rule["drivetrain"].items()]})
    return tables
