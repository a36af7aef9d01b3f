"""DC-link hardware as a decision: the catalogue of what may be fitted to a link, with prices, and the
economics that turn a cycle's energy into money over the machine's life.

A catalogue file (``robots/catalogues/<name>.toml`` or a path) has three tables of named entries:

- ``[capacitor_modules.<name>]``: ``capacitance_f`` and ``price_eur``, each ``{value, source}``;
- ``[brake_resistors.<name>]``: ``chopper`` (a brake-chopper data file: its thresholds, resistance and
  continuous power live there, with their sources) and ``price_eur``;
- ``[supplies.<name>]``: ``supply`` (a supply data file: type, capacitance, standby power, ...) and ``price_eur``.

A study opts in with ``[hardware]``: which catalogue, which links the optimiser may change, how many modules a
link may take and which modules are fitted as written (their capacitance is the link's ``extra_capacitance_f``).
``[economics]`` holds the prices and hours that the cost objective needs, each with a stated default.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..errors import InputError
from .bus import Bus, Chopper, Supply, load_chopper, load_supply
from .schema import SourcedTable, Table, read_toml

#: the most a catalogue entry may cost [EUR] and the most entries a catalogue table may hold
MAX_PRICE_EUR = 1e7
MAX_ENTRIES = 100
#: the most capacitor modules one link may take (the search enumerates every combination)
MAX_MODULES_PER_LINK = 8
NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_-]{0,63}")


@dataclass(frozen=True)
class CapacitorModule:
    name: str
    capacitance_f: float
    price_eur: float


@dataclass(frozen=True)
class BrakeResistor:
    """A brake chopper with its resistor, from its data file, and its price."""

    name: str
    file: Path
    chopper: Chopper
    price_eur: float


@dataclass(frozen=True)
class SupplyOption:
    """A supply unit, from its data file, and its price."""

    name: str
    file: Path
    supply: Supply
    price_eur: float


@dataclass(frozen=True)
class Catalogue:
    """What may be fitted to a DC link, by name (module docstring)."""

    path: Path
    capacitor_modules: dict[str, CapacitorModule]
    brake_resistors: dict[str, BrakeResistor]
    supplies: dict[str, SupplyOption]

    def supply_named(self, file: Path) -> SupplyOption | None:
        """The catalogue's entry for a supply data file (by its resolved path), or None."""
        return next((s for s in self.supplies.values() if s.file.resolve() == Path(file).resolve()), None)

    def resistor_named(self, file: Path) -> BrakeResistor | None:
        """The catalogue's brake resistor whose file is ``file`` (None when the catalogue has no such one)."""
        return next((r for r in self.brake_resistors.values() if r.file.resolve() == Path(file).resolve()), None)


def catalogue_entries(top: Table, name: str) -> list[tuple[str, Table]]:
    """The named entries of a catalogue's table ``name`` (none without it), each name checked, at most
    MAX_ENTRIES."""
    if not top.has(name):
        return []
    table = top.table(name)
    keys = table.keys()
    if len(keys) > MAX_ENTRIES:
        raise table.error("", f"has {len(keys)} entries; allowed: at most {MAX_ENTRIES}")
    for key in keys:
        if not NAME.fullmatch(key):
            raise table.error(key[:64], "is not a valid entry name; allowed: a letter or _, then letters, digits, "
                              "_ or -, at most 64 characters")
    out = [(key, table.table(key)) for key in keys]
    table.finish()
    return out


def catalogue_price(entry: Table) -> float:
    """A catalogue entry's ``price_eur`` ({value, source}, 0 to MAX_PRICE_EUR)."""
    sourced = SourcedTable({"price_eur": entry.raw("price_eur")}, entry.file, entry.path)
    return sourced.number("price_eur", ge=0.0, le=MAX_PRICE_EUR)


def load_catalogue(path: Path, resolve: Callable[[Table, str, str, Path], Path]) -> Catalogue:
    """Read and check a catalogue file; ``resolve(table, field, kind, base)`` finds the data file a field names.
    InputError naming the file and the field for a bad value."""
    path = Path(path)
    top = Table(read_toml(path), path)
    modules = {}
    for name, entry in catalogue_entries(top, "capacitor_modules"):
        sourced = SourcedTable({k: entry.raw(k) for k in ("capacitance_f",)}, entry.file, entry.path)
        modules[name] = CapacitorModule(name, sourced.number("capacitance_f", gt=0.0, le=10.0), catalogue_price(entry))
        entry.finish()
    resistors = {}
    for name, entry in catalogue_entries(top, "brake_resistors"):
        file = resolve(entry, "chopper", "chopper", path.parent)
        resistors[name] = BrakeResistor(name, file, load_chopper(file, None)[0], catalogue_price(entry))
        entry.finish()
    supplies = {}
    for name, entry in catalogue_entries(top, "supplies"):
        file = resolve(entry, "supply", "supply", path.parent)
        supplies[name] = SupplyOption(name, file, load_supply(file, None)[0], catalogue_price(entry))
        entry.finish()
    top.finish()
    if not supplies:
        raise InputError(str(path), "supplies", "missing: a catalogue offers at least one [supplies.<name>] (the "
                         "link's supply is part of every decision)")
    return Catalogue(path, modules, resistors, supplies)


@dataclass(frozen=True)
class Economics:
    """What a joule and a year cost (``[economics]``, docs/study-format.md); defaults stated in the docs."""

    energy_price_per_kwh: float = 0.20
    operating_hours_per_year: float = 4000.0
    years: float = 10.0
    #: cycles an hour; None: 3600 s / the study's cycle time
    cycles_per_hour: float | None = None
    currency: str = "EUR"

    def cycles_over_life(self, cycle_time_s: float) -> float:
        """Cycles over the machine's life at ``cycle_time_s`` [s] (or the stated cycles per hour)."""
        per_hour = self.cycles_per_hour if self.cycles_per_hour is not None else 3600.0 / cycle_time_s
        return per_hour * self.operating_hours_per_year * self.years

    def energy_cost(self, cycle_energy_j: float, cycle_time_s: float) -> float:
        """The energy of ``cycle_energy_j`` a cycle over the machine's life, in money [currency]."""
        return cycle_energy_j / 3.6e6 * self.energy_price_per_kwh * self.cycles_over_life(cycle_time_s)


def read_economics(top: Table) -> Economics:
    """The study's ``[economics]`` table (defaults when it has none, docs/study-format.md)."""
    if not top.has("economics"):
        return Economics()
    et = top.table("economics")
    default = Economics()
    economics = Economics(
        energy_price_per_kwh=et.number("energy_price_per_kwh", default.energy_price_per_kwh, ge=0.0, le=100.0),
        operating_hours_per_year=et.number("operating_hours_per_year", default.operating_hours_per_year, ge=0.0,
                                           le=8784.0),
        years=et.number("years", default.years, ge=0.0, le=100.0),
        cycles_per_hour=et.number("cycles_per_hour", gt=0.0, le=3.6e7) if et.has("cycles_per_hour") else None,
        currency=et.string("currency", default.currency))
    if not re.fullmatch(r"[A-Za-z€$£¥]{1,8}", economics.currency):
        raise et.error("currency", f"is {economics.currency!r}; allowed: 1 to 8 letters or a currency sign")
    et.finish()
    return economics


@dataclass(frozen=True)
class LinkHardware:
    """What one link has fitted: its supply and brake resistor (catalogue names, None: not in the catalogue or
    no chopper) and its capacitor modules (names, one per module fitted)."""

    supply: str | None
    resistor: str | None
    modules: tuple[str, ...] = ()


@dataclass(frozen=True)
class HardwareSetup:
    """The study's ``[hardware]`` table: the catalogue, the links the optimiser may change, the most modules a
    link may take, and what each link has fitted as written."""

    catalogue: Catalogue
    links: tuple[str, ...]
    max_modules: int
    fitted: dict[str, LinkHardware] = field(default_factory=dict)

    def price(self, link: LinkHardware) -> float:
        """The catalogue price of a link's hardware [currency]; a part the catalogue does not list costs nothing
        here (it is not a decision)."""
        c = self.catalogue
        total = sum(c.capacitor_modules[m].price_eur for m in link.modules)
        if link.supply is not None:
            total += c.supplies[link.supply].price_eur
        if link.resistor is not None:
            total += c.brake_resistors[link.resistor].price_eur
        return total


def read_hardware(top: Table, buses: tuple[Bus, ...], resolve: Callable[[Table, str, str, Path], Path],
                  base: Path) -> HardwareSetup | None:
    """``[hardware]`` (None without it); each link's supply and chopper files are found in the catalogue."""
    if not top.has("hardware"):
        return None
    ht = top.table("hardware")
    catalogue = load_catalogue(resolve(ht, "catalogue", "catalogue", base), resolve)
    names = [b.name for b in buses]
    links = ht.raw("links", names)
    if not isinstance(links, list) or not links or not all(isinstance(x, str) for x in links):
        raise ht.error("links", "must be a non-empty list of DC-link names")
    for link in links:
        if link not in names:
            raise ht.error("links", f"names {link!r}; allowed: the study's links ({', '.join(names)})")
    max_modules = ht.integer("max_modules", 1, ge=0, le=MAX_MODULES_PER_LINK)
    modules_t = ht.table("modules", {})
    fitted = {}
    for bus in buses:
        name, supply_file, chopper_file, extra = bus.name, bus.supply_file, bus.chopper_file, bus.extra_capacitance_f
        listed = modules_t.raw(name, [])
        if not isinstance(listed, list) or not all(isinstance(m, str) for m in listed):
            raise modules_t.error(name, "must be a list of capacitor module names")
        for m in listed:
            if m not in catalogue.capacitor_modules:
                raise modules_t.error(name, f"names {m!r}; allowed: the catalogue's capacitor modules "
                                      f"({', '.join(catalogue.capacitor_modules) or 'none'})")
        if len(listed) > max(max_modules, 0) and name in links:
            raise modules_t.error(name, f"fits {len(listed)} modules; allowed: at most hardware.max_modules = "
                                  f"{max_modules}")
        capacitance = sum(catalogue.capacitor_modules[m].capacitance_f for m in listed)
        if not math.isclose(capacitance, extra, rel_tol=1e-9, abs_tol=1e-12):
            raise modules_t.error(name, f"the modules add {capacitance:.6g} F, the link's extra_capacitance_f is "
                                  f"{extra:.6g} F; allowed: modules whose capacitance is the link's "
                                  "extra_capacitance_f")
        supply = catalogue.supply_named(supply_file)
        resistor = catalogue.resistor_named(chopper_file) if chopper_file is not None else None
        fitted[name] = LinkHardware(supply.name if supply else None, resistor.name if resistor else None,
                                    tuple(listed))
    modules_t.finish()                              # a name that is no link: unknown field, the links allowed
    ht.finish()
    return HardwareSetup(catalogue, tuple(links), max_modules, fitted)
