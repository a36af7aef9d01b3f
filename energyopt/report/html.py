"""One self-contained HTML report for every command (``report.html``).

One template (:data:`TEMPLATE`) and one page model: a title, tables (units in the column names), interactive
time-series plots, energy-flow diagrams (Sankey) and the study's inputs with their sources. Each command builds
the page model from its own result (:func:`simulation_page`, :func:`optimisation_page`, :func:`validation_page`)
and :func:`write_report` renders it. The page needs no network: plotly's JavaScript bundle (the offline bundle
of the ``plotly`` package: zoom, pan and hover without writing any of that by hand) and the data are inline.
When every plot has drawn, the page sets ``data-plots-ready`` on its body with the number of traces that hold
data, which the browser test reads.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from .decisions import decision_label, decision_tables

#: most points per trace (longer series are decimated evenly; the report stays a few MB)
MAX_POINTS = 4000
#: trace colours per axis or link (matplotlib's default cycle, as in the PNG figures)
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")


def _series(t: np.ndarray, y: np.ndarray) -> tuple[list[float], list[float]]:
    step = max(1, int(math.ceil(len(t) / MAX_POINTS)))
    return [round(float(v), 6) for v in t[::step]], [float(f"{v:.6g}") for v in np.asarray(y)[::step]]


def trace(t, y, name: str, dash: str = "solid", color: str | None = None) -> dict:
    """A plotly line trace of ``y`` over ``t`` (thinned to what a page can draw)."""
    x, yy = _series(np.asarray(t), np.asarray(y))
    line = {"dash": dash}
    if color:
        line["color"] = color
    return {"x": x, "y": yy, "name": name, "mode": "lines", "line": line, "type": "scatter"}


def _plain(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    raise TypeError(type(value).__name__)


# ------------------------------------------------------------------------------------------ pages
def _energy_flow(summary: dict, bus_name: str, bus: dict, axes: dict[str, dict]) -> dict:
    """Sankey of one DC link's cycle: grid -> link -> drives -> losses and mechanics, braking back to the link.
    Flows are the summary's energies [J]; a drive's inflow is what it drew plus the mechanics' net work on it
    (when the load drove it), its outflows its losses, its net mechanical work and what it returned."""
    nodes: list[str] = []
    links = {"source": [], "target": [], "value": [], "label": []}

    def node(name: str) -> int:
        if name not in nodes:
            nodes.append(name)
        return nodes.index(name)

    def flow(a: str, b: str, value: float) -> None:
        if value > 1e-6:
            links["source"].append(node(a))
            links["target"].append(node(b))
            links["value"].append(round(value, 4))
            links["label"].append(f"{value:.2f} J")

    link = f"DC link {bus_name}"
    flow("grid", link, bus["grid_import_energy_j"] - bus["supply_loss_j"])
    flow("grid", "supply loss", bus["supply_loss_j"])
    flow(link, "grid (returned)", bus["grid_export_energy_j"])
    flow(link, "brake chopper", bus["chopper_energy_j"])
    flow(link, "link standby", bus["standby_energy_j"])
    cap = bus["capacitor_energy_change_j"]
    flow(link, "left in the capacitor", cap)
    flow("taken from the capacitor", link, -cap)
    for name in bus["axes"]:
        a = axes[name]
        drive = f"drive {name}"
        mechanics = a["mechanical_energy_j"] + a["magnetic_energy_change_j"]
        flow(link, drive, a["consumed_energy_j"])
        flow(f"load on {name} (gravity, inertia)", drive, -mechanics)
        flow(drive, f"{link} (braking returned)", a["recovered_energy_j"])
        for key, label in (("inverter_loss_j", "inverter"), ("copper_loss_j", "copper"), ("iron_loss_j", "iron"),
                           ("friction_loss_j", "friction"), ("gear_loss_j", "gear")):
            flow(drive, f"{label} loss", a[key])
        flow(drive, f"mechanics {name} (net work)", mechanics)
    flow(f"{link} (braking returned)", link, sum(axes[n]["recovered_energy_j"] for n in bus["axes"]))
    return {"title": f"Energy flow of DC link {bus_name} over the run [J]", "nodes": nodes, **links}


def _buses(summary: dict) -> dict[str, dict]:
    return summary["buses"]


def _axis_table(summary: dict) -> dict:
    keys = ("energy_j", "consumed_energy_j", "recovered_energy_j", "mechanical_energy_j", "copper_loss_j",
            "iron_loss_j", "friction_loss_j", "gear_loss_j", "inverter_loss_j", "peak_current_a", "rms_current_a")
    heads = ("axis", "net DC energy [J]", "drawn [J]", "returned [J]", "mechanical [J]", "copper [J]", "iron [J]",
             "friction [J]", "gear [J]", "inverter [J]", "peak current [A]", "rms current [A]")
    rows = [[name] + [f"{a[k]:.3f}" for k in keys] for name, a in summary["axes"].items()]
    return {"title": "Drives", "columns": list(heads), "rows": rows}


def _bus_table(summary: dict) -> dict:
    rows = []
    for name, b in _buses(summary).items():
        rows.append([name, b["supply"], f"{b['grid_import_energy_j']:.2f}", f"{b['grid_export_energy_j']:.2f}",
                     f"{b['chopper_energy_j']:.2f}", f"{b['capacitor_energy_change_j']:.2f}",
                     f"{b['reused_recuperation_j']:.2f}", f"{b['peak_supply_current_a']:.3f}",
                     f"{b['min_voltage_v']:.1f}", f"{b['max_voltage_v']:.1f}"])
    return {"title": "DC links", "columns": ["link", "supply", "grid import [J]", "grid export [J]", "chopper [J]",
                                             "capacitor change [J]", "braking reused [J]", "peak supply current [A]",
                                             "min voltage [V]", "max voltage [V]"], "rows": rows}


def _inputs(study) -> dict:
    sources = []
    for axis in study.axes:
        for key, source in sorted(axis.drivetrain.sources.items()):
            sources.append([axis.name, key, source])
    return {"document": json.dumps(study.document, indent=2, default=str), "path": str(study.path),
            "sources": sources}


def _time_plots(runs: list[tuple[str, Any, str]]) -> list[dict]:
    """Positions, currents, the drives' DC power and the links' voltage and supply power of one or more runs
    (label, result, dash), overlaid."""
    first = runs[0][1]
    plots = []
    spec = (("Joint positions", "position [deg]", lambda r, k: np.rad2deg(r.position[:, k])),
            ("Torque-producing currents", "current [A rms]", lambda r, k: r.current_a[:, k]),
            ("Drives' DC power", "power [W] (> 0 drawn)", lambda r, k: r.power_w[:, k]))
    for title, unit, get in spec:
        traces = []
        for label, r, dash in runs:
            for k, name in enumerate(first.axis_names):
                traces.append(trace(r.time_s, get(r, k), f"{name} {label}".strip(), dash, PALETTE[k % len(PALETTE)]))
        plots.append({"title": title, "y": unit, "traces": traces})
    for title, unit, get in (("DC-link voltage", "voltage [V]", lambda b: b.voltage_v),
                             ("Supply power (grid side)", "power [W] (> 0 drawn)", lambda b: b.supply_power_w),
                             ("Supply current", "current [A]", lambda b: b.supply_current_a)):
        traces = []
        for label, r, dash in runs:
            for b, bus in enumerate(r.bus_series):
                traces.append(trace(r.time_s, get(bus), f"{bus.name} {label}".strip(), dash, PALETTE[b % len(PALETTE)]))
        plots.append({"title": title, "y": unit, "traces": traces})
    return plots


def _sizing_table(verdicts) -> dict:
    """The sizing verdict (energyopt.sim.sizing): per axis each limit's utilisation [%], over 100 % marked."""
    from .text import sizing_cell, sizing_columns
    columns = sizing_columns(u.name for v in verdicts for u in v.limits)
    rows = []
    for v in verdicts:
        cells = [sizing_cell(v, name) for name, _ in columns]
        rows.append([v.axis] + ["-" if u is None else f"{100 * u:.1f}" + (" OVER" if u > 1 else "") for u in cells])
    return {"title": "Sizing verdict: utilisation of each limit [%] (docs/sizing.md)",
            "columns": ["axis"] + [label for _, label in columns], "rows": rows}


def simulation_page(study, result, verdicts=None) -> dict:
    """The report page of one simulation: headline figures, tables (the sizing verdict among them, given or
    computed), plots and the energy flows."""
    if verdicts is None:
        from ..sim.sizing import sizing
        verdicts = sizing(study, result)
    s = result.summary()
    headline = [["study", study.name], ["duration [s]", f"{s['duration_s']:.3f}"],
                ["drives' net energy [J]", f"{s['total_energy_j']:.2f}"],
                ["grid energy, import - export [J]", f"{s['total_grid_energy_j']:.2f}"],
                ["faults", ", ".join(f"{f['axis']} {f['cause']} at {f['time_s']:.3f} s" for f in s["faults"]) or "none"]]
    if "periodic" in s:
        headline.append(["periodic steady cycle", f"after {s['periodic']['cycles_to_settle']} cycles"])
    return {"kind": "simulate", "title": f"Simulation: {study.name}", "subtitle": study.description,
            "tables": [{"title": "Summary", "columns": ["", "value"], "rows": headline}, _axis_table(s), _bus_table(s),
                       _sizing_table(verdicts)],
            "plots": _time_plots([("", result, "solid")]),
            "sankeys": [_energy_flow(s, name, b, s["axes"]) for name, b in _buses(s).items()],
            "inputs": _inputs(study)}


def optimisation_page(result, motion_blocks: list[dict] | None = None) -> dict:
    """The report page of an optimisation: baseline and optimum, decisions, plots, solver statistics."""
    d = result.to_dict()
    sv = d["savings"]
    summary = {"title": "Baseline and optimum (closed loop)", "columns": ["", "baseline", "optimised", "saving"],
               "rows": [["cycle grid energy [J]", f"{d['baseline']['cycle_energy_j']:.2f}",
                         f"{d['optimised']['cycle_energy_j']:.2f}", f"{sv['energy_j']:.2f} J ({sv['energy_percent']:.1f} %)"],
                        ["peak supply current [A]", f"{d['baseline']['peak_supply_current_a']:.3f}",
                         f"{d['optimised']['peak_supply_current_a']:.3f}", f"{sv['peak_supply_current_percent']:.1f} %"],
                        ["drives' net energy [J]", f"{d['baseline']['total_energy_j']:.2f}",
                         f"{d['optimised']['total_energy_j']:.2f}", ""]]}
    tables = [{"title": "Optimisation", "columns": ["", "value"],
               "rows": [["study", result.study.name], ["varied", result.vary], ["objective", result.objective],
                        ["cycle time [s]", f"{result.cycle_time_s:.3f}"],
                        ["method", str(d["solver"].get("method", ""))],
                        ["chosen", str(d["solver"].get("chosen", "best closed-loop candidate"))],
                        ["wall time [s]", f"{d['solver'].get('wall_time_s', float('nan')):.1f}"]]}, summary]
    if motion_blocks:
        cols = list(motion_blocks[0])
        tables.append({"title": "Motion blocks (MC_MoveAbsolute parameters, motion_blocks.csv)", "columns": cols,
                       "rows": [[_cell(b[c]) for c in cols] for b in motion_blocks]})
    tables += decision_tables(result)
    s = result.optimised.summary()
    tables += [_axis_table(s), _bus_table(s)]
    plots = _time_plots([("baseline", result.baseline, "dash"), ("optimised", result.optimised, "solid")])
    if result.pareto and "hardware_price" in result.pareto[0]:
        plots.insert(0, _pareto_plot(result))
    return {"kind": "optimise", "title": f"Optimisation ({result.vary}): {result.study.name}",
            "subtitle": "baseline dashed, optimum solid; every number a closed-loop simulation",
            "tables": tables,
            "plots": plots,
            "sankeys": [_energy_flow(s, name, b, s["axes"]) | {"title": f"Energy flow of DC link {name}, optimum [J]"}
                        for name, b in _buses(s).items()],
            "inputs": _inputs(result.study)}


def _pareto_plot(result) -> dict:
    """The closed-loop Pareto set in (cycle energy, peak supply current, hardware price): energy against current,
    coloured by price, each point's decision on hover."""
    front = result.pareto
    cur = result.study.economics.currency
    return {"title": f"Pareto set: cycle energy, peak supply current and hardware price (colour, {cur}); hover: "
                     "the decision", "y": "peak supply current [A]", "xlabel": "cycle grid energy [J]",
            "traces": [{"x": [p["cycle_energy_j"] for p in front], "y": [p["peak_supply_current_a"] for p in front],
                        "text": [f"{p['hardware_price']:,.0f} {cur}: {p.get('label') or decision_label(p)}"
                                 for p in front],
                        "mode": "markers", "type": "scatter", "name": "Pareto set",
                        "marker": {"color": [p["hardware_price"] for p in front], "colorscale": "Viridis",
                                   "showscale": True, "size": 10, "colorbar": {"title": cur}}}]}


def _prediction_table(d: dict) -> dict:
    """Per log and axis the measured energy, the study's and the calibrated study's prediction."""
    rows = []
    for log in d["residuals"]["after"]:
        held = "held out" if log in d["hold_out"] else "fitted"
        for axis, after in d["residuals"]["after"][log].items():
            before = d["residuals"]["before"][log][axis]
            rows.append([Path(log).name, held, axis, f"{after['measured_energy_j']:.2f}",
                         f"{before['predicted_energy_j']:.2f} ({before['energy_error_percent']:+.2f} %)",
                         f"{after['predicted_energy_j']:.2f} ({after['energy_error_percent']:+.2f} %)",
                         f"{before['rms_error_a']:.4f}", f"{after['rms_error_a']:.4f}"])
    return {"title": "Prediction before and after calibration",
            "columns": ["log", "", "axis", "measured energy [J]", "before [J]", "after [J]",
                        "rms current error before [A]", "after [A]"], "rows": rows}


def _judgement_tables(d: dict) -> list[dict]:
    """The guard's comparison on the held-out logs, what the logs could not tell, the measurement's nuisances
    and the filter's choices (identify/guard.py, signals.py)."""
    tables = []
    guard = d.get("guard")
    if guard and guard["rows"]:
        tables.append({"title": "Guard: the calibrated study against the study on the held-out logs"
                                + (" (WORSE: nothing written unless --force)" if guard["worse"] else ""),
                       "columns": ["log", "axis / link", "", "before", "after", "growth allowed", "worse"],
                       "rows": [[Path(r["log"]).name, r["name"], r["quantity"], f"{r['before']:+.4g}",
                                 f"{r['after']:+.4g}", f"{r['margin']:.2g}", "WORSE" if r["worse"] else ""]
                                for r in guard["rows"]]})
    if d.get("identifiability"):
        tables.append({"title": "What the logs could tell",
                       "columns": ["parameters", "told apart", "kept / note"],
                       "rows": [[" vs ".join(s["parameters"]), "yes" if s["separable"] else "NO",
                                 "; ".join(x for x in (s.get("kept"), _error_note(s), s.get("advice")) if x)]
                                for s in d["identifiability"]]})
    if d.get("current_offset_a"):
        tables.append({"title": "Nuisances of the measurement (reported, not written into the study)",
                       "columns": ["axis", "current offset [A]", "sampling inertia [kg m^2]",
                                   "samples left out (uncertain sign)"],
                       "rows": [[a, f"{v['value']:+.4g}" + (f" ± {v['standard_error']:.2g}"
                                                           if v["standard_error"] is not None else ""),
                                 f"{d['sampling_inertia_kg_m2'][a]:.4g}", str(d["samples_uncertain_sign"][a])]
                                for a, v in d["current_offset_a"].items()]})
    tables.append({"title": "Signals: velocity and acceleration from the filtered positions",
                   "columns": ["log", "cut-off [Hz]", "velocity from", "velocity noise [rad/s]"],
                   "rows": [[Path(log).name, f"{g['cutoff_hz']:.3g}", g["velocity_source"],
                             ", ".join(f"{a} {v:.2g}" for a, v in g["velocity_noise_rad_s"].items())]
                            for log, g in d["signals"].items()]})
    return tables


def _error_note(statement: dict) -> str:
    if statement.get("standard_error_a") is not None:
        return f"standard error {statement['standard_error_a']:.2g} A"
    if statement.get("correlation") is not None:
        return f"correlation {statement['correlation']:+.3f}"
    return ""


def identification_page(ident) -> dict:
    """``energyopt identify``: the identified values, and per log and axis measured current against the
    study's prediction before and after calibration, with the energies."""
    d = ident.to_dict()
    summary = [["study", ident.study.name], ["identified", ", ".join(ident.what)]]
    if ident.fit is not None:
        summary += [["rows fitted", str(d["rows"])], ["condition number (base regressor)",
                                                      f"{d['condition_number']:.3g}"]]
    tables = [{"title": "Identification", "columns": ["", "value"], "rows": summary}]
    if ident.losses is not None:
        chain = d["losses"]
        tables.append({"title": "Loss chain (from the links' DC side)",
                       "columns": ["axis", "copper factor", "resistance R12 [ohm]", "(study)"],
                       "rows": [[a, f"{v:.4g} ± {chain['copper_factor_standard_error'][a]:.2g}",
                                 f"{chain['resistance_line_to_line_ohm'][a]:.4g}",
                                 f"{chain['study_resistance_line_to_line_ohm'][a]:.4g}"]
                                for a, v in chain["copper_factor"].items()]})
        tables.append({"title": "Links: standby and DC energy",
                       "columns": ["log", "", "link", "standby [W] (study)", "measured [J]", "before [J]",
                                   "after [J]"],
                       "rows": [[Path(log).name, "held out" if log in d["hold_out"] else "fitted", b,
                                 f"{chain['standby_w'][b]:.4g} ({chain['study_standby_w'][b]:.4g})",
                                 f"{v['measured_j']:.2f}", f"{v['before_j']:.2f} ({v['before_error_percent']:+.2f} %)",
                                 f"{v['after_j']:.2f} ({v['after_error_percent']:+.2f} %)"]
                                for log, links in d["link_energies"].items() for b, v in links.items()]})
    if d.get("friction"):
        tables.append({"title": "Friction (joint side, motor and gear together)",
                       "columns": ["axis", "Coulomb [N m]", "(study)", "viscous [N m s/rad]", "(study)"],
                       "rows": [[a, f"{v['coulomb_nm']:.4g}", f"{v['study_coulomb_nm']:.4g}",
                                 f"{v['viscous_nm_s_per_rad']:.4g}", f"{v['study_viscous_nm_s_per_rad']:.4g}"]
                                for a, v in d["friction"].items()]})
    if d.get("payload"):
        p = d["payload"]
        tables.append({"title": "Payload", "columns": ["", "identified", "study"],
                       "rows": [["mass [kg]", f"{p['mass_kg']:.4g}", f"{p['study_mass_kg']:.4g}"],
                                ["centre of mass [m]", ", ".join(f"{x:.4g}" for x in p["center_of_mass_m"]),
                                 ", ".join(f"{x:.4g}" for x in p["study_center_of_mass_m"])]]})
    tables.append(_prediction_table(d))
    tables += _judgement_tables(d)
    plots = []
    for log, series in ident.series.items():
        for k, axis in enumerate(ident.study.axis_names):
            t = series["time_s"][:len(series["measured"])]
            plots.append({"title": f"{Path(log).name}: {axis} current, measured and predicted", "y": "current [A rms]",
                          "xlabel": "time [s]",
                          "traces": [trace(t, series["measured"][:, k], "measured"),
                                     trace(t, series["before"][:, k], "before calibration", "dot"),
                                     trace(t, series["after"][:, k], "after calibration", "dash")]})
    return {"kind": "identify", "title": f"Identification: {ident.study.name}",
            "subtitle": "measured current against the study's prediction before and after calibration",
            "tables": tables, "plots": plots, "sankeys": [], "inputs": _inputs(ident.study)}


def _cell(value) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def validation_page(cases) -> dict:
    """The report page of the validation cases."""
    rows, names, errors, tolerances = [], [], [], []
    for c in cases:
        verdict = "skipped" if c.skipped else {True: "passed", False: "FAILED", None: "reported"}[c.passed]
        err = c.relative_error
        rows.append([c.name, _cell(c.reference) if c.reference is not None else "", _cell(c.simulated)
                     if c.simulated is not None else "", f"{100 * err:.3g}" if err is not None else "",
                     f"{100 * c.tolerance:.2f}" if c.tolerance else "", c.comparison, verdict, c.unit, c.source])
        if err is not None:
            names.append(c.name)
            errors.append(100 * err)
            tolerances.append(100 * c.tolerance if c.tolerance else None)
    counts = {v: sum(1 for r in rows if r[6] == v) for v in ("passed", "FAILED", "reported", "skipped")}
    plot = {"title": "Relative error of each case against its reference (bars) and its tolerance (markers)",
            "y": "relative error [%]", "log": True, "xlabel": "case",
            "traces": [{"x": names, "y": errors, "type": "bar", "name": "relative error [%]"},
                       {"x": names, "y": tolerances, "mode": "markers", "type": "scatter", "name": "tolerance [%]",
                        "marker": {"symbol": "line-ew-open", "size": 18}}]}
    return {"kind": "validate", "title": "Validation", "subtitle": ", ".join(f"{n} {k}" for k, n in counts.items()),
            "tables": [{"title": "Cases", "columns": ["case", "reference", "simulated", "error [%]", "tolerance [%]",
                                                       "comparison", "verdict", "unit", "source"], "rows": rows}],
            "plots": [plot], "sankeys": [], "inputs": None}


def sweep_page(sweep: dict, results, summary: dict) -> dict:
    """The report page of a sweep: its cases, the best ones, the Pareto set and the parameter plots."""
    import pyarrow.parquet as pq
    rows = pq.read_table(results).to_pylist()
    params = [f"parameter.{p}" for p in sweep["parameters"]]
    head = ["case"] + params + ["status", "cycle energy [J]", "peak supply current [A]", "message"]
    table_rows = [[r["case"]] + [_cell(r.get(p)) for p in params]
                  + [r["status"], _cell(r.get("cycle_energy_j")) if r.get("cycle_energy_j") is not None else "",
                     _cell(r.get("peak_supply_current_a")) if r.get("peak_supply_current_a") is not None else "",
                     (r.get("message") or r.get("fault_cause") or "")[:200]] for r in rows]
    ok = [r for r in rows if r["status"] == "ok"]
    front = summary.get("pareto", [])
    scatter = {"title": "Cycle energy against peak supply current (hover: the case)", "y": "peak supply current [A]",
               "xlabel": "cycle energy [J]",
               "traces": [{"x": [r["cycle_energy_j"] for r in ok], "y": [r["peak_supply_current_a"] for r in ok],
                           "text": [f"case {r['case']}: " + ", ".join(f"{p[10:]}={r.get(p)}" for p in params) for r in ok],
                           "mode": "markers", "type": "scatter", "name": "cases"},
                          {"x": [r["cycle_energy_j"] for r in front], "y": [r["peak_supply_current_a"] for r in front],
                           "mode": "lines+markers", "type": "scatter", "name": "Pareto set"}]}
    plots = [scatter]
    for p in params:
        plots.append({"title": f"Cycle energy against {p[10:]}", "y": "cycle energy [J]", "xlabel": p[10:],
                      "traces": [{"x": [r.get(p) for r in ok], "y": [r["cycle_energy_j"] for r in ok],
                                  "mode": "markers", "type": "scatter", "name": "cycle energy [J]"}]})
    best = [[key.replace("_", " "), str(v["case"]), f"{v['cycle_energy_j']:.3f}", f"{v['peak_supply_current_a']:.4f}"]
            for key, v in summary.items() if key.startswith("least_")]
    return {"kind": "sweep", "title": f"Sweep: {Path(sweep['path']).name}",
            "subtitle": f"{summary['cases']} cases of {Path(sweep['study']).name}, {sweep['design']} design; "
                        + ", ".join(f"{n} {k}" for k, n in summary["by_status"].items()),
            "tables": [{"title": "Best cases", "columns": ["objective", "case", "cycle energy [J]",
                                                          "peak supply current [A]"], "rows": best},
                       {"title": "Cases", "columns": head, "rows": table_rows}],
            "plots": plots, "sankeys": [], "inputs": None}


# ------------------------------------------------------------------------------------------ rendering
def render(page: dict) -> str:
    """A report page as one self-contained HTML document."""
    import plotly.offline

    data = json.dumps(page, default=_plain).replace("</", "<\\/")
    tables = "".join(_table_html(t) for t in page["tables"])
    inputs = ""
    if page.get("inputs"):
        rows = "".join(f"<tr><td>{html.escape(a)}</td><td>{html.escape(k)}</td><td>{html.escape(s)}</td></tr>"
                       for a, k, s in page["inputs"]["sources"])
        inputs = (f"<h2>Inputs</h2><p>Study file: <code>{html.escape(page['inputs']['path'])}</code></p>"
                  f"<details><summary>the study as read (all files merged)</summary><pre>"
                  f"{html.escape(page['inputs']['document'])}</pre></details>"
                  f"<details><summary>sources of the drive data</summary><table><tr><th>axis</th><th>parameter</th>"
                  f"<th>source</th></tr>{rows}</table></details>")
    return TEMPLATE.format(title=html.escape(page["title"]), subtitle=html.escape(page.get("subtitle") or ""),
                           version=__version__, kind=page["kind"], tables=tables, inputs=inputs,
                           plotly=plotly.offline.get_plotlyjs(), data=data)


def _table_html(table: dict) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in table["columns"])
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in row) + "</tr>" for row in table["rows"])
    return f"<h2>{html.escape(table['title'])}</h2><table><tr>{head}</tr>{body}</table>"


def write_report(page: dict, out_dir: Path) -> Path:
    """Write a report page as ``out_dir/report.html``; returns its path."""
    path = Path(out_dir) / "report.html"
    path.write_text(render(page), encoding="utf-8")
    return path


TEMPLATE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1200px; color: #222; }}
h1 {{ margin-bottom: 0.1em; }} .sub {{ color: #666; margin-top: 0; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1.2em; font-size: 0.9em; }}
th, td {{ border: 1px solid #ccc; padding: 3px 7px; text-align: right; }}
th {{ background: #f3f3f3; }} td:first-child, th:first-child {{ text-align: left; }}
.plot {{ width: 100%; height: 380px; }} .sankey {{ width: 100%; height: 520px; }}
pre {{ background: #f7f7f7; padding: 0.6em; overflow: auto; max-height: 30em; }}
footer {{ color: #888; font-size: 0.8em; margin-top: 2em; }}
</style>
<script>{plotly}</script>
</head>
<body data-kind="{kind}">
<h1>{title}</h1><p class="sub">{subtitle}</p>
{tables}
<h2>Plots</h2><div id="plots"></div>
<div id="flows"></div>
{inputs}
<footer>energyopt {version}; self-contained: scripts and data inline, no network access needed.</footer>
<script>
const REPORT = {data};
(async function () {{
  let traces = 0;
  const plots = document.getElementById("plots");
  for (const [i, p] of REPORT.plots.entries()) {{
    const div = document.createElement("div");
    div.className = "plot"; div.id = "plot" + i; plots.appendChild(div);
    const layout = {{title: {{text: p.title}}, margin: {{t: 40, r: 10}}, xaxis: {{title: {{text: p.xlabel || "time [s]"}}}},
                    yaxis: {{title: {{text: p.y}}, type: p.log ? "log" : "linear"}}, legend: {{orientation: "h"}}}};
    await Plotly.newPlot(div, p.traces, layout, {{responsive: true}});
    traces += p.traces.filter(t => t.y && t.y.length > 0).length;
  }}
  const flows = document.getElementById("flows");
  if (REPORT.sankeys.length) {{ flows.insertAdjacentHTML("beforebegin", "<h2>Where the energy went</h2>"); }}
  for (const [i, s] of REPORT.sankeys.entries()) {{
    const div = document.createElement("div");
    div.className = "sankey"; div.id = "sankey" + i; flows.appendChild(div);
    await Plotly.newPlot(div, [{{type: "sankey", arrangement: "snap",
      node: {{label: s.nodes, pad: 14, thickness: 16}},
      link: {{source: s.source, target: s.target, value: s.value, label: s.label}}}}],
      {{title: {{text: s.title}}, margin: {{t: 40}}}}, {{responsive: true}});
    traces += s.value.length > 0 ? 1 : 0;
  }}
  document.body.setAttribute("data-plots-ready", String(traces));
}})();
</script>
</body></html>
"""
