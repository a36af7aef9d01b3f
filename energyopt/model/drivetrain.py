"""Drive trains as a decision: the catalogue of motors, gearboxes and drives an axis may be built from, with
prices, and the study's ``[drivetrain]`` table that opts in (docs/sizing.md).

A catalogue file (``robots/catalogues/<name>.toml`` or a path) has three tables of named entries:

- ``[motors.<name>]``: ``motor`` (a motor data file: its ``[motor]`` and ``[brake]`` physics live there, with their
  sources) and ``price_eur``;
- ``[gearboxes.<name>]``: the gear's data, each ``{value, source}``: ``gear_ratio``, ``efficiency_forward``,
  ``efficiency_backward``, ``input_inertia_kg_m2``, ``rated_output_torque_nm``, ``peak_output_torque_nm``, and
  ``price_eur``. The joint's own friction (seals, bearings) stays the robot's gearboxes file's;
- ``[drives.<name>]``: ``drive`` (a drive data file: inverter, firmware and 24 V side) and ``price_eur``.

A study opts in with ``[drivetrain]``: ``catalogue`` and ``axes`` (the axes the optimiser may change; default all).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..paths import is_shipped_name
from .hardware import MAX_PRICE_EUR, catalogue_entries, catalogue_price
from .parameters import Brake, ControlSupply, Controller, Gearbox, Inverter, Motor
from .parameters import load_brake, load_control, load_drive, load_motor
from .schema import SourcedTable, Table, read_toml

#: the most entries one table of a drive-train catalogue may hold (motors x gearboxes x drives is searched)
MAX_ENTRIES = 100
#: the gearbox fields a catalogue entry gives (the joint's friction is the robot's)
GEAR_FIELDS = ("gear_ratio", "efficiency_forward", "efficiency_backward", "input_inertia_kg_m2",
               "rated_output_torque_nm", "peak_output_torque_nm")


def written_reference(reference: str, file: Path) -> str:
    """How a study names a catalogue entry's data file: its shipped name, else its absolute path."""
    return reference if is_shipped_name(reference) else str(Path(file).resolve())


@dataclass(frozen=True)
class FileOption:
    """A catalogue entry that names a data file: its name, the file, its price, and the catalogue's reference to
    the file (a shipped name, written as it is, or a path)."""

    name: str
    file: Path
    price_eur: float
    reference: str

    @property
    def written(self) -> str:
        """How a study names the file: the shipped name, else its absolute path."""
        return written_reference(self.reference, self.file)


@dataclass(frozen=True)
class MotorOption(FileOption):
    """A motor from its data file, with its brake if the file has one."""

    motor: Motor
    brake: Brake | None


@dataclass(frozen=True)
class GearOption:
    """A gearbox: its ratio, efficiencies, input inertia and rated output torques, and its price."""

    name: str
    gear_ratio: float
    efficiency_forward: float
    efficiency_backward: float
    input_inertia_kg_m2: float
    rated_output_torque_nm: float
    peak_output_torque_nm: float
    price_eur: float

    def fitted(self, joint_gearbox: Gearbox) -> Gearbox:
        """The axis' gearbox with this gear fitted: its data, the joint's own friction kept."""
        return Gearbox(self.gear_ratio, self.efficiency_forward, self.efficiency_backward,
                       joint_gearbox.coulomb_friction_nm, joint_gearbox.viscous_friction_nm_s_per_rad,
                       self.input_inertia_kg_m2, self.rated_output_torque_nm, self.peak_output_torque_nm,
                       origin=f"catalogue gearbox {self.name}")

    def overrides(self) -> dict[str, float]:
        """The gear as a study's ``gearbox_overrides`` (what the written study carries)."""
        return {name: float(getattr(self, name)) for name in GEAR_FIELDS}


@dataclass(frozen=True)
class DriveOption(FileOption):
    """A drive from its data file: inverter, firmware, 24 V side."""

    inverter: Inverter
    controller: Controller
    control: ControlSupply


@dataclass(frozen=True)
class DrivetrainCatalogue:
    """What an axis may be built from, by name (module docstring)."""

    path: Path
    motors: dict[str, MotorOption]
    gearboxes: dict[str, GearOption]
    drives: dict[str, DriveOption]

    @property
    def size(self) -> int:
        """Motors x gearboxes x drives: the choices one axis has."""
        return len(self.motors) * len(self.gearboxes) * len(self.drives)

    def motor_of(self, file: Path) -> str | None:
        """The catalogue's name of a motor data file (by its resolved path), or None."""
        return next((m.name for m in self.motors.values() if m.file.resolve() == Path(file).resolve()), None)

    def drive_of(self, file: Path) -> str | None:
        """The catalogue's name of a drive data file (by its resolved path), or None."""
        return next((d.name for d in self.drives.values() if d.file.resolve() == Path(file).resolve()), None)

    def gearbox_of(self, gearbox: Gearbox) -> str | None:
        """The catalogue's gearbox whose data ``gearbox`` has (every field of GEAR_FIELDS equal), or None."""
        return next((g.name for g in self.gearboxes.values()
                     if all(getattr(g, f) == getattr(gearbox, f) for f in GEAR_FIELDS)), None)


def _entries(top: Table, name: str) -> list[tuple[str, Table]]:
    entries = catalogue_entries(top, name)
    if not entries:
        raise top.error(name, f"missing: a drive-train catalogue lists at least one [{name}.<name>]")
    return entries


def _sourced(entry: Table, names: tuple[str, ...]) -> SourcedTable:
    return SourcedTable({k: entry.raw(k) for k in names if entry.has(k)}, entry.file, entry.path)


def _gear(name: str, entry: Table) -> GearOption:
    s = _sourced(entry, GEAR_FIELDS + ("price_eur",))
    values = {"gear_ratio": s.number("gear_ratio", ge=-1e5, le=1e5),
              "efficiency_forward": s.number("efficiency_forward", ge=0.05, le=1.0),
              "efficiency_backward": s.number("efficiency_backward", ge=0.05, le=1.0),
              "input_inertia_kg_m2": s.number("input_inertia_kg_m2", 0.0, ge=0.0, le=1e3),
              "rated_output_torque_nm": s.number("rated_output_torque_nm", gt=0.0, le=1e7),
              "peak_output_torque_nm": s.number("peak_output_torque_nm", gt=0.0, le=1e7)}
    if abs(values["gear_ratio"]) < 1e-3:
        raise s.error("gear_ratio", f"is {values['gear_ratio']:g}; allowed: |ratio| >= 0.001 (motor speed / joint speed)")
    if values["peak_output_torque_nm"] < values["rated_output_torque_nm"]:
        raise s.error("peak_output_torque_nm", f"is {values['peak_output_torque_nm']:g} N m, below the rated "
                      f"{values['rated_output_torque_nm']:g} N m; allowed: at least the rated output torque")
    price = s.number("price_eur", ge=0.0, le=MAX_PRICE_EUR)
    s.finish()
    return GearOption(name, **values, price_eur=price)


def load_drivetrain_catalogue(path: Path, resolve: Callable[[Table, str, str, Path], Path]) -> DrivetrainCatalogue:
    """Read and check a drive-train catalogue; ``resolve(table, field, kind, base)`` finds the data file a field
    names. InputError naming the file and the field for a bad value."""
    path = Path(path)
    top = Table(read_toml(path), path)
    motors, gears, drives = {}, {}, {}
    for name, entry in _entries(top, "motors"):
        file = resolve(entry, "motor", "motor", path.parent)
        motors[name] = MotorOption(name=name, file=file, price_eur=catalogue_price(entry), reference=entry.string("motor"),
                                   motor=load_motor(file)[0], brake=load_brake(file)[0])
        entry.finish()
    for name, entry in _entries(top, "gearboxes"):
        gears[name] = _gear(name, entry)
        entry.finish()
    for name, entry in _entries(top, "drives"):
        file = resolve(entry, "drive", "drive", path.parent)
        inverter, controller, _ = load_drive(file)
        drives[name] = DriveOption(name=name, file=file, price_eur=catalogue_price(entry), reference=entry.string("drive"),
                                   inverter=inverter, controller=controller, control=load_control(file)[0])
        entry.finish()
    top.finish()
    return DrivetrainCatalogue(path, motors, gears, drives)


@dataclass(frozen=True)
class DrivetrainSetup:
    """The study's ``[drivetrain]`` table: the catalogue and the axes the optimiser may change."""

    catalogue: DrivetrainCatalogue
    axes: tuple[str, ...]


def read_drivetrain(top: Table, axis_names: list[str], resolve: Callable[[Table, str, str, Path], Path],
                    base: Path) -> DrivetrainSetup | None:
    """``[drivetrain]`` (None without it)."""
    if not top.has("drivetrain"):
        return None
    dt = top.table("drivetrain")
    catalogue = load_drivetrain_catalogue(resolve(dt, "catalogue", "catalogue", base), resolve)
    axes = dt.raw("axes", list(axis_names))
    if not isinstance(axes, list) or not axes or not all(isinstance(x, str) for x in axes):
        raise dt.error("axes", "must be a non-empty list of axis names")
    for name in axes:
        if name not in axis_names:
            raise dt.error("axes", f"names {name!r}; allowed: the study's axes ({', '.join(axis_names)})")
    if len(set(axes)) != len(axes):
        raise dt.error("axes", "names an axis twice; allowed: each axis once")
    dt.finish()
    return DrivetrainSetup(catalogue, tuple(axes))

