"""Shared DC links: capacitor, supply unit (ideal, diode rectifier, regenerative), brake chopper.

A study has one or more buses; each names the axes (drives) on it. What one drive brakes, the
others on the same bus can use; the supply sees only the rest. The bus model itself runs inside
the compiled closed-loop step (closed_loop.py); this module holds the validated parameters,
the per-bus parameter matrix and the steady initial voltage.

Supply models (DC side, i_s > 0 charges the link):

- ``ideal``: holds ``voltage_v`` exactly, both directions, lossless.
- ``diode``: i_s = max(0, (1.35 U_LL - U_F - U_dc) / R_s); grid power 1.35 U_LL i_s; it can only draw.
- ``regenerative``: regulates ``voltage_v`` with a proportional voltage loop
  (i_s = C 2 pi f_bw (U_ref - U_dc)), limited to min(I_max, P_max / U_dc) both ways; grid power
  U_dc i_s / eta when drawing, U_dc i_s eta when feeding back.

Chopper: on above ``on_voltage_v``, off below ``off_voltage_v`` (hysteresis, sampled every
current-controller cycle); it burns U_dc^2 / R while on.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from .schema import SourcedTable, Table, read_toml

SUPPLY_TYPES = {"ideal": 0.0, "diode": 1.0, "regenerative": 2.0}
RECTIFIER_FACTOR = 3.0 * math.sqrt(2.0) / math.pi   # 1.35: mean of the 6-pulse rectified line voltage

BUS_PARAMS = ("supply_type", "nominal_voltage", "rectifier_emf", "source_resistance", "diode_drop",
              "efficiency", "current_limit", "power_limit", "voltage_gain", "capacitance", "standby_power",
              "chopper_on", "chopper_off", "chopper_resistance", "undervoltage", "overvoltage",
              # reciprocals, so that the compiled step multiplies where it would divide by a constant
              "inverse_source_resistance", "inverse_efficiency", "inverse_capacitance", "inverse_chopper_resistance")
BUS_STATE = ("voltage", "chopper_state", "min_voltage", "max_voltage",
             "e_import", "e_export", "e_chopper", "e_supply_loss", "e_standby", "e_capacitor", "e_reused",
             "e_supply_current2")
BS = {name: k for k, name in enumerate(BUS_STATE)}
BP = {name: k for k, name in enumerate(BUS_PARAMS)}

_SUPPLY_FIELDS = {
    "ideal": ("voltage_v",),
    "diode": ("mains_voltage_v", "source_resistance_ohm", "diode_forward_voltage_v", "max_current_a"),
    "regenerative": ("voltage_v", "efficiency", "max_power_w", "max_current_a", "voltage_loop_bandwidth_hz"),
}
_COMMON_FIELDS = ("dc_link_capacitance_f", "standby_power_w", "undervoltage_v", "overvoltage_v")


@dataclass(frozen=True)
class Supply:
    """Supply unit of a DC link; fields not used by its ``type`` are 0."""

    type: str
    nominal_voltage_v: float
    dc_link_capacitance_f: float
    standby_power_w: float
    undervoltage_v: float
    overvoltage_v: float
    mains_voltage_v: float = 0.0
    source_resistance_ohm: float = 0.0
    diode_forward_voltage_v: float = 0.0
    max_current_a: float = math.inf
    efficiency: float = 1.0
    max_power_w: float = math.inf
    voltage_loop_bandwidth_hz: float = 0.0


@dataclass(frozen=True)
class Chopper:
    """Brake chopper with hysteresis and its braking resistor."""

    on_voltage_v: float
    off_voltage_v: float
    resistance_ohm: float
    continuous_power_w: float
    peak_power_w: float


@dataclass(frozen=True)
class Bus:
    """One DC link: its axes, supply, optional chopper and total capacitance [F]."""

    name: str
    axes: tuple[str, ...]
    supply: Supply
    chopper: Chopper | None
    capacitance_f: float
    sources: dict[str, str]
    #: the data files of its supply and chopper and the capacitance added to it (hardware.py prices them)
    supply_file: Path | None = None
    chopper_file: Path | None = None
    extra_capacitance_f: float = 0.0

    @property
    def own_capacitance_f(self) -> float:
        """The capacitance of the link without its supply's and its added modules' [F]: the drives' own."""
        return self.capacitance_f - self.supply.dc_link_capacitance_f - self.extra_capacitance_f


_SUPPLY_RANGES = {
    "voltage_v": {"gt": 24.0, "le": 1200.0}, "mains_voltage_v": {"gt": 24.0, "le": 900.0},
    "source_resistance_ohm": {"gt": 0.0, "le": 100.0}, "diode_forward_voltage_v": {"ge": 0.0, "le": 10.0},
    "max_current_a": {"gt": 0.0}, "efficiency": {"gt": 0.5, "le": 1.0}, "max_power_w": {"gt": 0.0},
    "voltage_loop_bandwidth_hz": {"gt": 0.0, "le": 2000.0}, "dc_link_capacitance_f": {"gt": 0.0, "le": 10.0},
    "standby_power_w": {"ge": 0.0}, "undervoltage_v": {"ge": 0.0}, "overvoltage_v": {"gt": 0.0}}
_CHOPPER_RANGES = {"on_voltage_v": {"gt": 0.0, "le": 1200.0}, "off_voltage_v": {"gt": 0.0, "le": 1200.0},
                   "resistance_ohm": {"gt": 0.0}, "continuous_power_w": {"gt": 0.0}, "peak_power_w": {"gt": 0.0}}


def _parameters(table: SourcedTable, ranges: dict[str, dict], overrides: Table | None, what: str):
    """Read ``{value, source}`` numbers, then apply the study's plain-number overrides (same names)."""
    values = {name: table.number(name, **r) for name, r in ranges.items()}
    table.finish()
    sources = {f"{table.path}.{k}": v for k, v in table.sources.items()}
    if overrides is not None:
        for name in overrides.keys():
            if name not in ranges:
                raise overrides.error(name, f"not a parameter of {what}; allowed: {', '.join(ranges)}")
            values[name] = overrides.number(name, **ranges[name])
            sources[f"{table.path}.{name}"] = f"override in {overrides.file}"
        overrides.finish()
    return values, sources


def _section(path: Path, name: str) -> SourcedTable:
    """The one ``[name]`` table of a data file (any other top-level key is an error)."""
    top = Table(read_toml(path), path)
    table = SourcedTable(top.raw(name), path, name)
    top.finish()
    return table


def load_supply(path: Path, overrides: Table | None) -> tuple[Supply, dict]:
    """A supply file (``robots/supplies/``) with its overrides: the Supply and each value's source."""
    table = _section(path, "supply")
    kind = table.string("type", choices=tuple(SUPPLY_TYPES))
    ranges = {name: _SUPPLY_RANGES[name] for name in _SUPPLY_FIELDS[kind] + _COMMON_FIELDS}
    values, sources = _parameters(table, ranges, overrides, f"a {kind} supply")
    nominal = values.pop("voltage_v", RECTIFIER_FACTOR * values.get("mains_voltage_v", 0.0))
    supply = Supply(type=kind, nominal_voltage_v=nominal, **values)
    if not supply.undervoltage_v < nominal < supply.overvoltage_v:
        origin = overrides.file if overrides is not None else str(path)
        raise InputError(origin, "supply.undervoltage_v / supply.overvoltage_v",
                         f"the nominal DC voltage {nominal:.1f} V must lie between undervoltage "
                         f"({supply.undervoltage_v:g} V) and overvoltage ({supply.overvoltage_v:g} V)")
    return supply, sources


def load_chopper(path: Path, overrides: Table | None) -> tuple[Chopper, dict]:
    """A brake chopper file with its overrides: the Chopper and each value's source."""
    table = _section(path, "chopper")
    values, sources = _parameters(table, _CHOPPER_RANGES, overrides, "a brake chopper")
    return Chopper(**values), sources


def read_buses(top: Table, axis_names: list[str], axis_capacitance: dict[str, float], base: Path,
               substep_s: float, resolve) -> tuple[Bus, ...]:
    """Parse ``[bus]`` (one bus, default all axes) or ``[buses.<name>]``; none: one ideal 540 V bus.

    ``resolve(table, field, kind, base)`` finds the data file a field names (and says which field
    when it does not exist)."""
    if top.has("bus") and top.has("buses"):
        raise top.error("buses", "use either [bus] (one DC link) or [buses.<name>] (several), not both")
    if top.has("buses"):
        buses_t = top.table("buses")
        for name in buses_t.keys():
            if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_-]{0,63}", name):
                raise buses_t.error(name[:64], "is not a valid bus name; allowed: a letter or _, then letters, "
                                    "digits, _ or -, at most 64 characters")
        tables = [(name, buses_t.table(name)) for name in buses_t.keys()]
        if not tables:
            raise buses_t.error("", "at least one bus is required")
        buses_t.finish()
        single = False
    else:
        tables = [("bus", top.table("bus", {"supply": "ideal_540v"}))]
        single = True
    buses = []
    owner: dict[str, str] = {}
    for name, bt in tables:
        if single and not bt.has("axes"):
            axes = list(axis_names)
        else:
            axes = bt.raw("axes")
            if not isinstance(axes, list) or not axes or not all(isinstance(a, str) for a in axes):
                raise bt.error("axes", "must be a non-empty list of axis names")
        for a in axes:
            if a not in axis_names:
                raise bt.error("axes", f"unknown axis {a!r}; axes are: {', '.join(axis_names)}")
            if a in owner:
                raise bt.error("axes", f"axis {a!r} is already on bus {owner[a]!r}; a drive is on exactly one bus")
            owner[a] = name
        supply_file = resolve(bt, "supply", "supply", base)
        supply, s1 = load_supply(supply_file, bt.table("supply_overrides") if bt.has("supply_overrides") else None)
        chopper, s2, chopper_file = None, {}, None
        if bt.has("chopper"):
            chopper_file = resolve(bt, "chopper", "chopper", base)
            chopper, s2 = load_chopper(chopper_file,
                                       bt.table("chopper_overrides") if bt.has("chopper_overrides") else None)
        extra = bt.number("extra_capacitance_f", 0.0, ge=0.0, le=10.0)
        bt.finish()
        capacitance = supply.dc_link_capacitance_f + extra + sum(axis_capacitance[a] for a in axes)
        check_link(supply, chopper, capacitance, substep_s, bt.file, bt.field("chopper"),
                   bt.field("supply_overrides.source_resistance_ohm"))
        buses.append(Bus(name, tuple(axes), supply, chopper, capacitance, {**s1, **s2}, supply_file, chopper_file,
                         extra))
    missing = [a for a in axis_names if a not in owner]
    if missing:
        raise top.error("buses", f"axis {missing[0]!r} is on no bus; every drive must be on exactly one bus")
    return tuple(buses)


def check_link(supply: Supply, chopper: Chopper | None, capacitance: float, substep_s: float, file: str,
               chopper_field: str, resistance_field: str) -> None:
    """A link's supply, chopper and capacitance fit together (InputError naming ``file`` and the field)."""
    if chopper is not None:
        if not chopper.off_voltage_v < chopper.on_voltage_v:
            raise InputError(file, chopper_field, f"off_voltage_v ({chopper.off_voltage_v:g} V) must be below "
                             f"on_voltage_v ({chopper.on_voltage_v:g} V)")
        if not chopper.off_voltage_v > supply.nominal_voltage_v:
            raise InputError(file, chopper_field, f"off_voltage_v ({chopper.off_voltage_v:g} V) must be above the "
                             f"nominal DC voltage {supply.nominal_voltage_v:.1f} V, else it burns supply energy")
        if not chopper.on_voltage_v < supply.overvoltage_v:
            raise InputError(file, chopper_field, f"on_voltage_v ({chopper.on_voltage_v:g} V) must be below the "
                             f"overvoltage trip ({supply.overvoltage_v:g} V)")
    if supply.type == "diode" and supply.source_resistance_ohm * capacitance < substep_s:
        raise InputError(file, resistance_field,
                         f"R_s * C = {supply.source_resistance_ohm * capacitance * 1e6:.1f} us is shorter than the "
                         f"controller cycle ({substep_s * 1e6:.1f} us); allowed: source_resistance_ohm >= "
                         f"{substep_s / capacitance:.3g} ohm, or more substeps")


def supply_flow(xp, kind: str, voltage, load, b):
    """DC-side supply current i_s (> 0 into the link) and grid power (> 0 from the mains) of one supply.

    ``load`` is what the link delivers (drives + chopper + standby) [W]; only the ideal supply uses it.
    Written for ``xp`` = losses.NUMPY or losses.CASADI, so the compiled step and the post-processing
    share it; ``kind`` is known when the step is built, so each link compiles only its own branch.
    """
    if kind == "ideal":
        current = load / voltage
        return current, voltage * current
    if kind == "diode":
        current = xp.fmax(0.0, (b["rectifier_emf"] - b["diode_drop"] - voltage) * b["inverse_source_resistance"])
        return current, b["rectifier_emf"] * current
    limit = xp.fmin(b["current_limit"], b["power_limit"] / voltage)
    current = xp.fmin(xp.fmax(b["voltage_gain"] * (b["nominal_voltage"] - voltage), -limit), limit)
    link = voltage * current
    return current, xp.where(current >= 0, link * b["inverse_efficiency"], link * b["efficiency"])


def bus_parameter_matrix(buses) -> np.ndarray:
    """BUS_PARAMS-by-B matrix for the compiled step."""
    cols = []
    for bus in buses:
        s, c = bus.supply, bus.chopper
        row = {
            "supply_type": SUPPLY_TYPES[s.type], "nominal_voltage": s.nominal_voltage_v,
            "rectifier_emf": RECTIFIER_FACTOR * s.mains_voltage_v, "source_resistance": s.source_resistance_ohm or 1.0,
            "diode_drop": s.diode_forward_voltage_v, "efficiency": s.efficiency,
            "current_limit": min(s.max_current_a, 1e9), "power_limit": min(s.max_power_w, 1e12),
            "voltage_gain": bus.capacitance_f * 2.0 * math.pi * s.voltage_loop_bandwidth_hz,
            "capacitance": bus.capacitance_f, "standby_power": s.standby_power_w,
            "chopper_on": c.on_voltage_v if c else 1e9, "chopper_off": c.off_voltage_v if c else 1e9,
            "chopper_resistance": c.resistance_ohm if c else 1.0,
            "undervoltage": s.undervoltage_v, "overvoltage": s.overvoltage_v,
        }
        row.update(inverse_source_resistance=1.0 / row["source_resistance"], inverse_efficiency=1.0 / row["efficiency"],
                   inverse_capacitance=1.0 / row["capacitance"], inverse_chopper_resistance=1.0 / row["chopper_resistance"])
        cols.append([float(row[name]) for name in BUS_PARAMS])
    return np.array(cols, dtype=float).T


def steady_voltage(bus: Bus, load_power_w: float) -> float:
    """DC-link voltage in steady state with ``load_power_w`` drawn (drives + standby)."""
    s = bus.supply
    if s.type == "ideal":
        return s.nominal_voltage_v
    if s.type == "diode":
        emf = RECTIFIER_FACTOR * s.mains_voltage_v - s.diode_forward_voltage_v
        disc = emf * emf - 4.0 * s.source_resistance_ohm * max(load_power_w, 0.0)
        return 0.5 * (emf + math.sqrt(max(disc, 0.0)))
    gain = bus.capacitance_f * 2.0 * math.pi * s.voltage_loop_bandwidth_hz
    disc = s.nominal_voltage_v ** 2 - 4.0 * load_power_w / gain
    return 0.5 * (s.nominal_voltage_v + math.sqrt(max(disc, 0.0)))


def regeneration_credit_and_voltage(buses, axis_name: str) -> tuple[float, float]:
    """Share of braking energy the DC link of ``axis_name`` returns, for the energy-optimal timing: an ideal
    supply all of it, a regenerative one its efficiency, a diode supply none (what the capacitor can store
    is not counted: the timing does not rely on it); and the link's nominal voltage [V] (540 V without one)."""
    for bus in buses:
        if axis_name in bus.axes:
            return ({"ideal": 1.0, "regenerative": bus.supply.efficiency}.get(bus.supply.type, 0.0),
                    bus.supply.nominal_voltage_v)
    return 0.0, 540.0
