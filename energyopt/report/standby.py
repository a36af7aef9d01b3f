"""The power-saving modes of a run as tables (docs/standby.md): per axis the time and energy in each phase (moving,
holding, each rest mode, each transition), and the PLC's schedule, one row per dwell. report.md and report.html
render them (decisions.decision_tables); optimise writes the schedule as standby_schedule.csv/.json."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..sim.result import SimulationResult
from ..sim.standby import Rest, covered, folded

#: the columns of standby_schedule.csv, with their units
SCHEDULE_UNITS = {"axis": "", "dwell": "", "mode": "", "asked": "", "dwell_start_s": "s", "dwell_end_s": "s",
                  "command_s": "s", "command_end_s": "s", "power_stage_off_s": "s", "power_stage_on_s": "s",
                  "brake_release_s": "s", "rest_s": "s", "note": ""}


def _phases(rests: list[Rest], duration: float) -> dict[str, list[tuple[float, float]]]:
    """An axis' time split into phases (intervals [s], before folding into the cycle)."""
    phases: dict[str, list[tuple[float, float]]] = {"hold": [], "brake engage": [], "rest: brake": [],
                                                    "rest: drive_off": [], "enable and brake release": []}
    for r in rests:
        if r.effective == "hold":
            phases["hold"].append((r.start_s, r.end_s))
            continue
        phases["hold"].append((r.start_s, r.brake_on_s))
        phases["brake engage"].append((r.brake_on_s, r.disable_s))
        phases[f"rest: {r.effective}"].append((r.disable_s, r.enable_s))
        phases["enable and brake release"].append((r.enable_s, r.end_s))
    return phases


def mode_rows(result: SimulationResult, study) -> list[list[str]]:
    """Per axis and phase: its time [s] and its energy [J from the mains: the drive's DC side, its brake coil and
    electronics through the 24 V supply]."""
    books = result.control
    if books is None:
        return []
    duration = result.duration_s
    rows = []
    for k, name in enumerate(result.axis_names):
        dt = study.axes[k].drivetrain
        rests = [r for r in books.rests if r.axis == name]
        coil_off = folded([(r.brake_on_s, r.brake_off_s) for r in rests if r.effective != "hold"], duration)
        electronics_off = folded([(r.disable_s, r.wake_s) for r in rests if r.effective == "drive_off"], duration)
        phases = _phases(rests, duration)
        by_phase = {p: folded(iv, duration) for p, iv in phases.items()}
        inside = [iv for ivs in by_phase.values() for iv in ivs]
        moving_time = duration - float(covered(inside, np.array([0.0, duration]))[0])
        for phase, intervals in [("moving", None)] + list(by_phase.items()):
            if phase == "moving":
                time_s, energy = moving_time, _energy_outside(result, k, inside, dt, coil_off, electronics_off)
            elif not intervals:
                continue
            else:
                time_s = float(covered(intervals, np.array([0.0, duration]))[0])
                energy = _energy(result, k, intervals, dt, coil_off, electronics_off)
            rows.append([name, phase, f"{time_s:.3f}", f"{energy:.2f}"])
    return rows


def _energy(result: SimulationResult, k: int, intervals, dt, coil_off, electronics_off) -> float:
    """Energy of axis ``k`` in ``intervals`` [J from the mains]."""
    e = result.energy_j[:, k]
    dc = sum(float(np.interp(b, result.time_s, e) - np.interp(a, result.time_s, e)) for a, b in intervals)
    span = float(sum(b - a for a, b in intervals))
    edges = np.array([0.0, result.duration_s])
    off_coil = sum(float(covered([(max(a, c), min(b, d))], edges)[0]) for a, b in intervals for c, d in coil_off
                   if min(b, d) > max(a, c))
    off_el = sum(float(covered([(max(a, c), min(b, d))], edges)[0]) for a, b in intervals for c, d in electronics_off
                 if min(b, d) > max(a, c))
    coil = (dt.brake.coil_power_w if dt.brake is not None else 0.0) * (span - off_coil)
    electronics = dt.control.electronics_power_w * span - (dt.control.electronics_power_w - dt.control.off_power_w) * off_el
    return dc + (coil + electronics) / dt.control.supply_efficiency


def _energy_outside(result: SimulationResult, k: int, inside, dt, coil_off, electronics_off) -> float:
    whole = _energy(result, k, [(0.0, result.duration_s)], dt, coil_off, electronics_off)
    return whole - _energy(result, k, inside, dt, coil_off, electronics_off)


def standby_tables(result) -> list[dict[str, Any]]:
    """The tables of a result whose kind decided the power-saving modes (empty otherwise)."""
    st = result.stats
    if "schedule" not in st:
        return []
    tables = []
    rule = st.get("rule_of_thumb")
    if rule:
        base = st.get("figures", {}).get("baseline", {})
        tables.append({"title": "Beside the practitioner's rule (the brake in every dwell longer than its engage + "
                                "release time; closed loop)",
                       "columns": ["", "cycle grid energy [J]", "brake coils [J]", "drive electronics [J]"],
                       "rows": [[label, f"{f['cycle_energy_j']:.2f}", f"{f['brake_coil_energy_j']:.2f}",
                                 f"{f['electronics_energy_j']:.2f}"]
                                for label, f in (("as written", base), ("rule of thumb", rule),
                                                 ("optimised", _figures(result.optimised))) if f]})
    tables.append({"title": "Time and energy per axis and phase (optimum; energy from the mains: DC side, brake coil "
                            "and electronics through the 24 V supply)",
                   "columns": ["axis", "phase", "time [s]", "energy [J]"],
                   "rows": mode_rows(result.optimised, result.optimised_study)})
    tables.append({"title": "Schedule for the PLC (standby_schedule.csv: s from the cycle's start)",
                   "columns": ["axis", "dwell", "mode", "command at [s]", "command end at [s]", "rest [s]", "note"],
                   "rows": [[r["axis"], str(r["dwell"]), r["mode"], _time(r["command_s"]), _time(r["command_end_s"]),
                             f"{r['rest_s']:.3f}", r["note"]] for r in st["schedule"]]})
    return tables


def _time(value) -> str:
    return "" if value is None else f"{value:.3f}"


def _figures(result: SimulationResult) -> dict[str, float]:
    s = result.summary()
    return {"cycle_energy_j": result.cycle_energy_j, "brake_coil_energy_j": s["control_supply"]["brake_coil_energy_j"],
            "electronics_energy_j": s["control_supply"]["electronics_energy_j"]}


def schedule_csv(rows: list[dict[str, Any]]) -> str:
    """The schedule as CSV, one row per dwell and axis (empty cells where the axis holds)."""
    columns = list(SCHEDULE_UNITS)
    def cell(v):
        return "" if v is None else repr(v) if isinstance(v, float) else str(v).replace(",", ";")
    return ",".join(columns) + "\n" + "".join(",".join(cell(r[c]) for c in columns) + "\n" for r in rows)
