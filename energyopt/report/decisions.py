"""The decision tables of an optimisation result (the hardware, the cost over the machine's life, the payback of
each change, a composition's steps one change at a time, the Pareto set in energy / current / price): one list
of {title, columns, rows} that report.md and report.html both render."""

from __future__ import annotations

from .drivetrain import drivetrain_tables
from .standby import standby_tables


def _money(value: float) -> str:
    return f"{value:,.0f}"


def _hardware_rows(hardware: dict) -> list[list[str]]:
    return [[link, str(h["supply"]), str(h["brake_resistor"]), ", ".join(h["capacitor_modules"]) or "none",
             f"{h['extra_capacitance_f'] * 1e3:.3g}", _money(h["price"])] for link, h in hardware.items()]


def decision_tables(result) -> list[dict]:
    """The tables of the hardware decision, the cost over the machine's life, the payback of each change, the
    one-change-at-a-time steps of a composition and the Pareto set: one list that report.md and report.html
    both render."""
    st = result.stats
    tables = []
    cur = st.get("cost", {}).get("baseline", {}).get("currency", result.study.economics.currency)
    if "hardware" in st:
        head = ["link", "supply", "brake resistor", "capacitor modules", "added capacitance [mF]", f"price [{cur}]"]
        tables.append({"title": "DC-link hardware as written", "columns": head,
                       "rows": _hardware_rows(st["baseline_hardware"])})
        tables.append({"title": "DC-link hardware chosen", "columns": head, "rows": _hardware_rows(st["hardware"])})
    tables += drivetrain_tables(result)
    if "cost" in st:
        e = result.study.economics
        b, o = st["cost"]["baseline"], st["cost"]["optimised"]
        tables.append({"title": f"Cost over the machine's life ({e.years:g} years of {e.operating_hours_per_year:g} h, "
                                f"{e.energy_price_per_kwh:g} {cur}/kWh, {b['cycles_over_life']:.3g} cycles)",
                       "columns": ["", "as written", "optimised", "difference"],
                       "rows": [[f"devices [{cur}]", _money(b["hardware"]), _money(o["hardware"]),
                                 _money(o["hardware"] - b["hardware"])],
                                [f"energy [{cur}]", _money(b["energy"]), _money(o["energy"]), _money(o["energy"] - b["energy"])],
                                ["energy [kWh]", f"{b['energy_over_life_kwh']:.0f}", f"{o['energy_over_life_kwh']:.0f}",
                                 f"{o['energy_over_life_kwh'] - b['energy_over_life_kwh']:.0f}"],
                                [f"total [{cur}]", _money(b["total"]), _money(o["total"]), _money(o["total"] - b["total"])]]})
    if st.get("payback"):
        tables.append({"title": "Each link's change alone against the study's hardware (closed loop)",
                       "columns": ["link", "change", f"price difference [{cur}]", "energy saved a cycle [J]",
                                   f"saved a year [{cur}]", "payback [years]"],
                       "rows": [[p["link"], f"{p['change']['supply']}, {p['change']['brake_resistor']}, "
                                 f"{', '.join(p['change']['capacitor_modules']) or 'no module'}",
                                 _money(p["price_difference"]), f"{p['energy_saved_per_cycle_j']:.2f}",
                                 f"{p['money_saved_per_year']:.1f}",
                                 _payback(p)]
                                for p in st["payback"]]})
    if st.get("steps"):
        tables.append({"title": "One change at a time (closed loop, same cycle time)",
                       "columns": ["step", "cycle grid energy [J]", "energy vs as written [%]",
                                   "peak supply current [A]", "current vs as written [%]", "chopper [J]",
                                   f"devices' price [{cur}]", f"cost over life [{cur}]"],
                       "rows": [[p["step"], f"{p['cycle_energy_j']:.2f}", f"{p['energy_percent']:+.1f}",
                                 f"{p['peak_supply_current_a']:.3f}", f"{p['current_percent']:+.1f}",
                                 f"{p['chopper_energy_j']:.2f}", _money(p["hardware_price"]), _money(p["cost"])]
                                for p in st["steps"]]})
    tables += standby_tables(result)
    if result.pareto and "hardware_price" in result.pareto[0]:
        tables.append({"title": "Pareto set (closed loop): cycle energy, peak supply current, hardware price",
                       "columns": ["cycle grid energy [J]", "peak supply current [A]", f"hardware price [{cur}]",
                                   "decision"],
                       "rows": [[f"{p['cycle_energy_j']:.2f}", f"{p['peak_supply_current_a']:.3f}",
                                 _money(p["hardware_price"]), p.get("label") or decision_label(p)]
                                for p in result.pareto]})
    return tables


def _payback(p: dict) -> str:
    if p["price_difference"] <= 0.0:
        return "at once (the change is cheaper)"
    return "never" if p["payback_years"] == float("inf") else f"{p['payback_years']:.1f}"


def decision_label(point: dict) -> str:
    """A Pareto point's hardware choice as one line (link: supply, resistor, modules)."""
    return "; ".join(f"{link}: {h['supply']}, {h['brake_resistor']}, {', '.join(h['capacitor_modules']) or 'no module'}"
                     for link, h in point.get("hardware", {}).items())


