"""What the commands print: their results as lines of text (the files are written elsewhere in report/)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator


def simulation_lines(summary: dict[str, Any]) -> Iterator[str]:
    """A simulation's table: per axis its energies, currents and following error; per DC link its books."""
    yield (f"{'axis':<8}{'energy [J]':>12}{'consumed [J]':>14}{'recovered [J]':>15}{'user model [J]':>16}"
           f"{'peak I [A]':>12}{'rms I [A]':>11}{'max FE [rad]':>14}")
    for name, a in summary["axes"].items():
        yield (f"{name:<8}{a['energy_j']:>12.3f}{a['consumed_energy_j']:>14.3f}{a['recovered_energy_j']:>15.3f}"
               f"{a['user_model_energy_j']:>16.3f}{a['peak_current_a']:>12.3f}{a['rms_current_a']:>11.3f}"
               f"{a['max_following_error']:>14.2e}")
    yield f"total energy {summary['total_energy_j']:.3f} J over {summary['duration_s']:.3f} s"
    for name, b in summary["buses"].items():
        yield (f"DC link {name} ({b['supply']}): grid import {b['grid_import_energy_j']:.2f} J, export "
               f"{b['grid_export_energy_j']:.2f} J, chopper {b['chopper_energy_j']:.2f} J, capacitor change "
               f"{b['capacitor_energy_change_j']:+.2f} J, peak supply current {b['peak_supply_current_a']:.3f} A, "
               f"voltage {b['min_voltage_v']:.1f}..{b['max_voltage_v']:.1f} V")
    control = summary.get("control_supply")
    if control and (control["brake_coil_energy_j"] or control["electronics_energy_j"]):
        yield (f"24 V side from the mains: brake coils {control['brake_coil_energy_j']:.2f} J (in the cycle energy), "
               f"drive electronics {control['electronics_energy_j']:.2f} J (beside it)")
    if "periodic" in summary:
        yield (f"periodic steady cycle after {summary['periodic']['cycles_to_settle']} cycles: grid energy "
               f"{summary['total_grid_energy_j']:.2f} J a cycle")
    for fault in summary["faults"]:
        yield f"FAULT {fault['axis']} at {fault['time_s']:.3f} s: {fault['cause']}"


def online_lines(summary: dict[str, Any], out: Path) -> Iterator[str]:
    """The twin's run: its frames, the bad ones by kind, the first anomaly per axis, and where it wrote."""
    counts, flagged = summary["frames"], summary["anomalies_first_s"]
    bad = {k: v for k, v in counts.items() if k != "frames" and v}
    yield (f"{counts['frames']} frames, bad: {bad or 'none'}; anomalies: "
           + (", ".join(f"{a} from {t:.3f} s" for a, t in flagged.items()) or "none"))
    yield f"wrote {Path(out) / 'online.json'} and {len(summary['log_files'])} log file(s) in {Path(out) / 'log'}"


def identification_lines(d: dict[str, Any]) -> Iterator[str]:
    """A calibration's figures (identification.json): the regressor's conditioning, the loss chain, and per log the
    residuals before and after."""
    if "condition_number" in d:
        yield f"condition number of the base regressor {d['condition_number']:.3g}, {len(d['base_parameters'])} base " \
              "parameters"
    if d.get("losses") is not None:
        chain = d["losses"]
        yield ("copper factor " + ", ".join(f"{a} {v:.4g} +- {chain['copper_factor_standard_error'][a]:.2g}"
                                            for a, v in chain["copper_factor"].items())
               + "; standby " + ", ".join(f"{b} {v:.4g} W" for b, v in chain["standby_w"].items()))
        for log, links in d["link_energies"].items():
            yield f"DC energy {Path(log).name}: " + ", ".join(
                f"{b} before {v['before_error_percent']:+.2f} %, after {v['after_error_percent']:+.2f} %"
                for b, v in links.items())
    for tag in ("before", "after"):
        for log, axes in d["residuals"][tag].items():
            cells = ", ".join(f"{a} {v['rms_error_a']:.4f} A rms, energy {v['energy_error_percent']:+.2f} %"
                              for a, v in axes.items())
            yield f"{tag:6s} {Path(log).name}: {cells}"
    if d.get("current_offset_a"):
        yield "current offset " + ", ".join(
            f"{a} {v['value']:+.4f} A" + (f" +- {v['standard_error']:.2g}" if v["standard_error"] is not None else "")
            for a, v in d["current_offset_a"].items()) + " (the sensor's: not written into the study)"
    unresolved = [s for s in d.get("identifiability", []) if not s["separable"]]
    for s in unresolved:
        if "standard_error_a" in s:
            error = f"+- {s['standard_error_a']:.2g} A" if s["standard_error_a"] is not None else "not determined"
            yield f"poorly determined by the logs: {s['parameters'][0]} ({error}), against {s['parameters'][1]}"
        else:
            yield f"not told apart by the logs: {' vs '.join(s['parameters'])}" + (
                f"; kept {s['kept']}" if s.get("kept") else "")
    if unresolved:
        yield f"  to determine them: {unresolved[0]['advice']}"
    guard = d.get("guard")
    if guard is not None:
        yield ("guard: no held-out data, not judged" if not guard["judged"] else
               "guard: the calibrated study predicts the held-out logs WORSE than the study" if guard["worse"] else
               "guard: the calibrated study predicts the held-out logs no worse than the study")


def optimisation_lines(d: dict[str, Any]) -> Iterator[str]:
    """An optimisation's headline (optimisation.json): the cycle time, and the cycle energy and peak supply current
    of the baseline and the optimum."""
    s = d["savings"]
    yield f"cycle time {d['cycle_time_s']:.3f} s (closed loop)"
    energy, current = s["energy_percent"], s["peak_supply_current_percent"]
    yield (f"cycle grid energy     {d['baseline']['cycle_energy_j']:10.2f} J -> {d['optimised']['cycle_energy_j']:10.2f} J "
           f"({abs(energy):.1f} % {'less' if energy >= 0 else 'more'})")
    yield (f"peak supply current   {d['baseline']['peak_supply_current_a']:10.3f} A -> "
           f"{d['optimised']['peak_supply_current_a']:10.3f} A ({abs(current):.1f} % "
           f"{'lower' if current >= 0 else 'higher'})")
    trains = d.get("solver", {}).get("drivetrain", {})
    for axis, t in trains.items():
        if isinstance(t.get("gear_ratio"), (int, float)):
            yield (f"drive train {axis}: motor {t['motor']}, gearbox {t['gearbox']} (ratio {t['gear_ratio']:g}), "
                   f"drive {t['drive']}, price {t['price']:,.0f}")
        else:                                    # a composition names the trains only
            yield f"drive train {axis}: motor {t['motor']}, gearbox {t['gearbox']}, drive {t['drive']}"


def sweep_lines(summary: dict[str, Any]) -> Iterator[str]:
    """A sweep's counts by status and its best cases."""
    by = summary["by_status"]
    yield f"{summary['cases']} cases: {by['ok']} ok, {by['fault']} with a fault, {by['invalid']} invalid"
    for key in ("least_cycle_energy", "least_peak_supply_current"):
        if key in summary:
            best = summary[key]
            yield (f"{key.replace('_', ' ')}: case {best['case']}, {best['cycle_energy_j']:.2f} J, "
                   f"{best['peak_supply_current_a']:.3f} A")


#: the sizing verdict's columns as the table prints them (energyopt.sim.sizing)
SIZING_COLUMNS = (("peak_torque", "peak T"), ("torque_at_speed", "T at speed"), ("voltage", "voltage"),
                  ("rms_torque", "rms T/S1"), ("winding_rise", "winding"), ("speed", "speed"),
                  ("drive_rms_current", "drive rms"), ("drive_peak_current", "drive peak"),
                  ("inertia_ratio", "J ratio/10"))
#: the gear's columns, shown where a gearbox states its rated output torques
GEAR_COLUMNS = (("gear_rms_torque", "gear rms"), ("gear_peak_torque", "gear peak"))


def sizing_columns(names) -> tuple[tuple[str, str], ...]:
    """The verdict's columns (name, label) for verdicts with the limits ``names``: every axis' limits, and the
    gear's where any axis has them."""
    present = set(names)
    return SIZING_COLUMNS + tuple(c for c in GEAR_COLUMNS if c[0] in present)


def sizing_cell(verdict, name: str) -> float | None:
    """One limit's utilisation of an axis' verdict (None: the axis has no such limit)."""
    return next((u.utilisation for u in verdict.limits if u.name == name), None)


def sizing_lines(verdicts) -> Iterator[str]:
    """The sizing verdict as a table of utilisations [%] per axis, and the axes over 100 % named."""
    width = max([4] + [len(v.axis) for v in verdicts])
    columns = sizing_columns(u.name for v in verdicts for u in v.limits)
    yield "sizing (utilisation of each limit, %): " + "  ".join(label for _, label in columns)
    for v in verdicts:
        cells = [(sizing_cell(v, name), label) for name, label in columns]
        yield f"  {v.axis:<{width}s} " + "  ".join(f"{100 * u:>{len(label)}.1f}" if u is not None else
                                                  f"{'-':>{len(label)}s}" for u, label in cells)
    over = [f"{v.axis} ({', '.join(f'{name} {100 * u.utilisation:.0f} %' for name in v.over for u in v.limits if u.name == name)})"
            for v in verdicts if v.over]
    yield ("over 100 %: " + "; ".join(over)) if over else "every axis within every limit"
