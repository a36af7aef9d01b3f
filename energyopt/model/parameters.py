"""Drive-train parameter objects (motor, inverter, controller, gearbox) and their data files.

All values are SI and referred to the side named in the field (motor side unless the
name says joint). Objects are immutable and validated at construction, so a value
that reaches the simulator is known to be finite and in range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from ..errors import InputError
from .schema import SourcedTable, Table, check_number, read_toml

SQRT3 = math.sqrt(3.0)
RAD_S_PER_KRPM = 1000.0 * 2.0 * math.pi / 60.0


def _validate(obj: Any, origin: str, rules: dict[str, dict[str, float]]) -> None:
    for f in fields(obj):
        if f.name in rules:
            check_number(getattr(obj, f.name), origin, f.name, **rules[f.name])


@dataclass(frozen=True)
class Motor:
    """PMSM data as a data sheet gives it (line-to-line R and L), motor side.

    Current convention: ``current`` everywhere means the rms phase current of the
    torque-producing (q) component; torque = ``torque_constant_nm_per_a`` * current and
    copper loss = 3 * R_phase * current**2 with R_phase = R12 / 2 (star equivalent).
    """

    name: str
    continuous_torque_nm: float
    peak_torque_nm: float
    max_speed_rad_s: float
    pole_pairs: int
    rotor_inertia_kg_m2: float
    voltage_constant_v_per_krpm: float
    torque_constant_nm_per_a: float
    resistance_line_to_line_ohm: float
    inductance_line_to_line_h: float
    peak_current_a: float
    coulomb_friction_nm: float
    viscous_friction_nm_s_per_rad: float
    iron_hysteresis_coefficient_nm: float
    iron_eddy_coefficient_nm_s_per_rad: float
    thermal_time_constant_s: float
    origin: str = "motor"

    def __post_init__(self):
        # documented ranges (docs/study-format.md): wide enough for any industrial servo motor,
        # narrow enough that no value can overflow the simulation
        _validate(self, self.origin, {
            "continuous_torque_nm": {"gt": 0.0, "le": 1e5}, "peak_torque_nm": {"gt": 0.0, "le": 1e5},
            "max_speed_rad_s": {"gt": 0.0, "le": 1e5}, "rotor_inertia_kg_m2": {"ge": 1e-9, "le": 1e3},
            "voltage_constant_v_per_krpm": {"gt": 0.0, "le": 1e5}, "torque_constant_nm_per_a": {"gt": 0.0, "le": 1e4},
            "resistance_line_to_line_ohm": {"ge": 1e-6, "le": 1e4}, "inductance_line_to_line_h": {"ge": 1e-7, "le": 10.0},
            "peak_current_a": {"gt": 0.0, "le": 1e5},
            "coulomb_friction_nm": {"ge": 0.0, "le": 1e4}, "viscous_friction_nm_s_per_rad": {"ge": 0.0, "le": 1e4},
            "iron_hysteresis_coefficient_nm": {"ge": 0.0, "le": 1e4},
            "iron_eddy_coefficient_nm_s_per_rad": {"ge": 0.0, "le": 1e4},
            "thermal_time_constant_s": {"gt": 0.0, "le": 1e6},
        })
        if isinstance(self.pole_pairs, bool) or not isinstance(self.pole_pairs, int) or not 1 <= self.pole_pairs <= 100:
            raise InputError(self.origin, "pole_pairs", f"is {self.pole_pairs!r}; allowed: an integer 1..100")
        if self.peak_torque_nm < self.continuous_torque_nm:
            raise InputError(self.origin, "peak_torque_nm", "must be >= continuous_torque_nm")
        # K_T and K_E describe the same flux linkage; a factor-of-sqrt(2)/sqrt(3) slip between
        # rms/peak or phase/line values is the classic data-entry error, so check consistency.
        expected_kt = SQRT3 * self.voltage_constant_v_per_krpm / RAD_S_PER_KRPM
        if abs(self.torque_constant_nm_per_a / expected_kt - 1.0) > 0.15:
            raise InputError(self.origin, "torque_constant_nm_per_a",
                             f"is {self.torque_constant_nm_per_a:g} Nm/A but voltage_constant_v_per_krpm implies "
                             f"{expected_kt:.4g} Nm/A (sqrt(3)*KE/104.72); allowed: within 15 % of it")

    @property
    def phase_resistance_ohm(self) -> float:
        """Star-equivalent phase resistance R = R12 / 2 [ohm]."""
        return self.resistance_line_to_line_ohm / 2.0

    @property
    def phase_inductance_h(self) -> float:
        """Star-equivalent phase (q-axis) inductance L = L12 / 2 [H]."""
        return self.inductance_line_to_line_h / 2.0

    @property
    def back_emf_v_s_per_rad(self) -> float:
        """rms phase back-EMF per mechanical rad/s, = K_T / 3 so that 3 e i = K_T i w [V s/rad]."""
        return self.torque_constant_nm_per_a / 3.0


@dataclass(frozen=True)
class Inverter:
    """Servo inverter (power stage) with the standard datasheet loss model."""

    continuous_current_a: float
    peak_current_a: float
    overload_time_constant_s: float
    igbt_threshold_voltage_v: float
    igbt_slope_resistance_ohm: float
    diode_threshold_voltage_v: float
    diode_slope_resistance_ohm: float
    switching_energy_j: float
    recovery_energy_j: float
    switching_reference_current_a: float
    switching_reference_voltage_v: float
    switching_voltage_exponent: float
    switching_frequency_hz: float
    standby_power_w: float
    dc_link_capacitance_f: float
    max_modulation: float
    origin: str = "inverter"

    def __post_init__(self):
        _validate(self, self.origin, {
            "continuous_current_a": {"gt": 0.0, "le": 1e5}, "peak_current_a": {"gt": 0.0, "le": 1e5},
            "overload_time_constant_s": {"gt": 0.0, "le": 1e6},
            "igbt_threshold_voltage_v": {"ge": 0.0, "le": 10.0}, "igbt_slope_resistance_ohm": {"ge": 0.0, "le": 100.0},
            "diode_threshold_voltage_v": {"ge": 0.0, "le": 10.0}, "diode_slope_resistance_ohm": {"ge": 0.0, "le": 100.0},
            "switching_energy_j": {"ge": 0.0, "le": 10.0}, "recovery_energy_j": {"ge": 0.0, "le": 10.0},
            "switching_reference_current_a": {"gt": 0.0, "le": 1e5},
            "switching_reference_voltage_v": {"ge": 1.0, "le": 1e4}, "switching_voltage_exponent": {"ge": 0.0, "le": 3.0},
            "switching_frequency_hz": {"gt": 0.0, "le": 1e6}, "standby_power_w": {"ge": 0.0, "le": 1e5},
            "dc_link_capacitance_f": {"gt": 0.0, "le": 1.0},
            # m cos(phi) must stay below ~1.15 for the diode conduction terms to stay positive
            "max_modulation": {"gt": 0.0, "le": 1.0},
        })
        if self.peak_current_a < self.continuous_current_a:
            raise InputError(self.origin, "peak_current_a", "must be >= continuous_current_a")


#: the velocity PI's integral time must be at least this many current-loop time constants (Controller)
STABLE_INTEGRAL_MARGIN = 2.0


@dataclass(frozen=True)
class Controller:
    """Firmware settings of the cascaded position / velocity / current control."""

    control_cycle_s: float
    current_loop_bandwidth_hz: float
    velocity_loop_bandwidth_hz: float
    velocity_integral_time_s: float
    position_loop_gain_per_s: float
    velocity_feedforward: float
    acceleration_feedforward: float
    following_error_limit_rad: float
    overspeed_factor: float
    overcurrent_factor: float
    fault_deceleration_rad_s2: float
    origin: str = "controller"

    def __post_init__(self):
        _validate(self, self.origin, {
            "control_cycle_s": {"ge": 1e-6, "le": 0.01},
            "current_loop_bandwidth_hz": {"gt": 0.0, "le": 1e5}, "velocity_loop_bandwidth_hz": {"gt": 0.0, "le": 1e4},
            "velocity_integral_time_s": {"ge": 1e-5, "le": 100.0}, "position_loop_gain_per_s": {"ge": 0.0, "le": 1e4},
            "velocity_feedforward": {"ge": 0.0, "le": 1.5}, "acceleration_feedforward": {"ge": 0.0, "le": 1.5},
            "following_error_limit_rad": {"gt": 0.0, "le": 1e3}, "overspeed_factor": {"ge": 1.0, "le": 2.0},
            "overcurrent_factor": {"ge": 1.0, "le": 3.0}, "fault_deceleration_rad_s2": {"gt": 0.0, "le": 1e6},
        })
        # the velocity PI on the inertia with a first-order current loop: s^3 + w_c s^2 + w_c w_v s + w_c w_v / Tn,
        # stable (Routh-Hurwitz) only for w_c Tn > 1, whatever the inertia and the velocity gain; the sampled
        # loop's delay moves the edge up (measured on the reference study: a limit cycle at the current limit
        # up to w_c Tn = 1.0, none from 1.5), so twice the edge is required
        shortest = STABLE_INTEGRAL_MARGIN / (2.0 * math.pi * self.current_loop_bandwidth_hz)
        if self.velocity_integral_time_s < shortest:
            raise InputError(self.origin, "velocity_integral_time_s", f"is {self.velocity_integral_time_s:g} s; allowed: at "
                             f"least {shortest:.4g} s = {STABLE_INTEGRAL_MARGIN:g} / (2 pi current_loop_bandwidth_hz): "
                             "a shorter integral time makes the velocity loop unstable on the current loop (it would "
                             "oscillate at the current limit)")


@dataclass(frozen=True)
class Gearbox:
    """Gear between motor and joint, plus joint-side friction.

    ``gear_ratio`` = motor speed / joint speed. Efficiency ``forward`` applies when the motor
    drives the load (power flows motor -> joint), ``backward`` when the load drives the motor.
    """

    gear_ratio: float
    efficiency_forward: float
    efficiency_backward: float
    coulomb_friction_nm: float = 0.0
    viscous_friction_nm_s_per_rad: float = 0.0
    #: the gear's own inertia at its input (wave generator, sun and input shaft) [kg m^2]; it turns with the rotor
    input_inertia_kg_m2: float = 0.0
    #: the output torques the gear is rated for: continuous (its rated torque, against the run's rms) and peak
    #: (repeated peak, against the run's largest) [N m]; 0: not stated, not checked by the sizing verdict
    rated_output_torque_nm: float = 0.0
    peak_output_torque_nm: float = 0.0
    origin: str = "gearbox"

    def __post_init__(self):
        _validate(self, self.origin, {
            "efficiency_forward": {"ge": 0.05, "le": 1.0}, "efficiency_backward": {"ge": 0.05, "le": 1.0},
            "coulomb_friction_nm": {"ge": 0.0, "le": 1e5}, "viscous_friction_nm_s_per_rad": {"ge": 0.0, "le": 1e5},
            "input_inertia_kg_m2": {"ge": 0.0, "le": 1e3}, "rated_output_torque_nm": {"ge": 0.0, "le": 1e7},
            "peak_output_torque_nm": {"ge": 0.0, "le": 1e7},
        })
        check_number(self.gear_ratio, self.origin, "gear_ratio", ge=-1e5, le=1e5)
        if abs(self.gear_ratio) < 1e-3:
            raise InputError(self.origin, "gear_ratio", f"is {self.gear_ratio:g}; allowed: |ratio| >= 0.001 and <= "
                             "1e5 (motor speed / joint speed; negative reverses)")


@dataclass(frozen=True)
class Brake:
    """A motor's fail-safe holding brake (electrically releasing: it holds while its coil is off), motor side.

    ``coil_power_w`` is drawn from the 24 V control supply whenever the brake is released; ``engage_time_s``
    (the data sheets' connection time t1, "close") runs from the coil switched off until the brake holds,
    ``release_time_s`` (disconnection time t2, "open") from the coil switched on until the shaft is free."""

    holding_torque_nm: float
    coil_power_w: float
    engage_time_s: float
    release_time_s: float
    origin: str = "brake"

    def __post_init__(self):
        _validate(self, self.origin, {
            "holding_torque_nm": {"gt": 0.0, "le": 1e5}, "coil_power_w": {"ge": 0.0, "le": 1e4},
            "engage_time_s": {"ge": 0.0, "le": 10.0}, "release_time_s": {"ge": 0.0, "le": 10.0},
        })


@dataclass(frozen=True)
class ControlSupply:
    """A drive's 24 V side: its control electronics, the power-saving levels a fieldbus energy profile
    (PROFIenergy, Sercos Energy) can command, and the supply that feeds it (and the motor's brake) from the mains."""

    electronics_power_w: float
    off_power_w: float
    power_stage_enable_time_s: float
    wake_time_s: float
    supply_efficiency: float
    origin: str = "control"

    def __post_init__(self):
        _validate(self, self.origin, {
            "electronics_power_w": {"ge": 0.0, "le": 1e4}, "off_power_w": {"ge": 0.0, "le": 1e4},
            "power_stage_enable_time_s": {"ge": 0.0, "le": 10.0}, "wake_time_s": {"ge": 0.0, "le": 600.0},
            "supply_efficiency": {"gt": 0.0, "le": 1.0},
        })
        if self.off_power_w > self.electronics_power_w:
            raise InputError(self.origin, "off_power_w", f"is {self.off_power_w:g} W; allowed: at most "
                             f"electronics_power_w ({self.electronics_power_w:g} W)")


#: the 24 V side of a drive whose file has no [control] table: nothing counted, no power-saving mode but brake
NO_CONTROL_DATA = ControlSupply(0.0, 0.0, 0.0, 0.0, 1.0, "no [control] table")


@dataclass(frozen=True)
class DriveTrain:
    """Everything between the DC link and one joint."""

    motor: Motor
    inverter: Inverter
    controller: Controller
    gearbox: Gearbox
    sources: dict[str, str] = field(default_factory=dict, compare=False)
    #: the motor's holding brake (None: the motor file has no [brake] table)
    brake: Brake | None = None
    #: the drive's 24 V side (the drive file's [control] table)
    control: ControlSupply = NO_CONTROL_DATA

    @property
    def current_limit_a(self) -> float:
        """Current the drive allows: the smaller of motor and inverter peak currents [A rms]."""
        return min(self.motor.peak_current_a, self.inverter.peak_current_a)

    @property
    def torque_limit_nm(self) -> float:
        """Motor-side torque limit [N m]: peak torque and the current limit."""
        return min(self.motor.peak_torque_nm, self.current_limit_a * self.motor.torque_constant_nm_per_a)

    @property
    def reflected_inertia_kg_m2(self) -> float:
        """The rotor's and the gear input's inertia seen at the joint, (J_rotor + J_gear_in) N^2 [kg m^2]: the
        joint's armature in the multibody model."""
        return (self.motor.rotor_inertia_kg_m2 + self.gearbox.input_inertia_kg_m2) * self.gearbox.gear_ratio ** 2


# --------------------------------------------------------------------------- files
#: the gearbox fields a gearboxes file may leave out: joint friction (then the URDF's <dynamics>, or 0), the gear's
#: input inertia (0) and its rated output torques (0: not stated)
GEARBOX_OPTIONAL = ("coulomb_friction_nm", "viscous_friction_nm_s_per_rad", "input_inertia_kg_m2",
                    "rated_output_torque_nm", "peak_output_torque_nm")


def _read_sourced(table_data: Any, cls: type, file: str, section: str, overrides: Table | None,
                  defaults: dict[str, tuple[float, str]] | None = None) -> tuple[Any, dict]:
    """Build a dataclass from a ``{value, source}`` table, applying plain-number overrides.

    ``defaults``: name -> (value, source) for optional fields the table leaves out (gearbox friction
    from the URDF's ``<dynamics>``)."""
    sourced = SourcedTable(table_data, file, section)
    names = [f.name for f in fields(cls) if f.name != "origin"]
    values: dict[str, Any] = {}
    for name in names:
        if name == "name":
            values[name] = sourced.string(name) if sourced.has(name) else "motor"
        elif name == "pole_pairs":
            values[name] = sourced.integer(name, ge=1, le=100)
        elif name in GEARBOX_OPTIONAL and not sourced.has(name) and cls is Gearbox:
            value, source = (defaults or {}).get(name, (0.0, ""))
            values[name] = value
            if source:
                sourced.sources[name] = source
        else:
            values[name] = sourced.number(name)
    sourced.finish()
    sources = {f"{section}.{k}": v for k, v in sourced.sources.items()}
    origin = f"{file} [{section}]"
    as_filed = dict(values)
    if overrides is not None:
        for name in overrides.keys():
            if name not in names or name == "name":
                raise overrides.error(name, f"unknown {section} parameter; allowed: {', '.join(n for n in names if n != 'name')}")
            if name == "pole_pairs":
                values[name] = overrides.integer(name, ge=1, le=100)
            else:
                values[name] = overrides.number(name)
            sources[f"{section}.{name}"] = f"override in {overrides.file}"
        overrides.finish()
    try:
        return cls(**values, origin=origin), sources
    except InputError as exc:
        # a bad value that came from the study's override table is reported there
        if overrides is not None and exc.field in overrides.keys():
            raise overrides.error(exc.field, exc.problem) from None
        if overrides is not None and overrides.keys() and _builds(cls, as_filed, origin):
            # a rule between fields that only the overridden values break: the override is what changed
            changed = list(overrides.keys())
            raise overrides.error(changed[0], f"with the overrides of {', '.join(changed)}, {section}."
                                  f"{exc.field} of {file} breaks a rule: {exc.problem}") from None
        raise


def _builds(cls: type, values: dict, origin: str) -> bool:
    try:
        cls(**values, origin=origin)
    except InputError:
        return False
    return True


def load_motor(path: Path, overrides: Table | None = None) -> tuple[Motor, dict]:
    """A motor file (``robots/drives/``) with its overrides: the Motor and each value's source."""
    doc = read_toml(path)
    top = Table(doc, path)
    motor, sources = _read_sourced(top.raw("motor"), Motor, str(path), "motor", overrides)
    top.raw("brake", None)              # read by load_brake
    top.finish()
    return motor, sources


def _optional_section(path: Path, section: str, cls: type, overrides: Table | None, absent: Any) -> tuple[Any, dict]:
    """The optional ``[section]`` of a data file as ``cls`` with its sources (``absent`` when the file has none;
    overrides of a missing table are an error naming the first)."""
    doc = read_toml(path)
    if section not in doc:
        if overrides is not None and overrides.keys():
            raise overrides.error(overrides.keys()[0], f"{path} has no [{section}] table to override")
        return absent, {}
    return _read_sourced(doc[section], cls, str(path), section, overrides)


def load_brake(path: Path, overrides: Table | None = None) -> tuple[Brake | None, dict]:
    """The ``[brake]`` table of a motor file (None when the motor has none) and each value's source."""
    return _optional_section(path, "brake", Brake, overrides, None)


def load_control(path: Path, overrides: Table | None = None) -> tuple[ControlSupply, dict]:
    """The ``[control]`` table of a drive file (:data:`NO_CONTROL_DATA` when it has none) and the sources."""
    return _optional_section(path, "control", ControlSupply, overrides, NO_CONTROL_DATA)


def load_drive(path: Path, inverter_overrides: Table | None = None,
               controller_overrides: Table | None = None) -> tuple[Inverter, Controller, dict]:
    """A drive file with its overrides: its Inverter and Controller and each value's source."""
    doc = read_toml(path)
    top = Table(doc, path)
    inverter, s1 = _read_sourced(top.raw("inverter"), Inverter, str(path), "inverter", inverter_overrides)
    controller, s2 = _read_sourced(top.raw("controller"), Controller, str(path), "controller", controller_overrides)
    top.raw("control", None)            # read by load_control
    top.finish()
    return inverter, controller, {**s1, **s2}


def check_gearbox_file(path: Path, joints: list[str], types: dict[str, str] | None = None, robot_file: str = "") -> None:
    """Validate every entry of a gearboxes file, driven joint or not: a bad value for a joint that
    has no axis today is still a bad value, and it would surface the day an axis is added. ``types``: the robot
    file's joint types, so that an entry for a joint the robot file made fixed says so."""
    doc = read_toml(path, "robot.gearboxes")
    for joint, entry in doc.items():
        if joint not in joints:
            kind = (types or {}).get(joint)
            what = (f"{joint!r} is a {kind} joint in {robot_file}, which has no gear" if kind else
                    f"no such joint in the robot{' ' + robot_file if robot_file else ''}")
            raise InputError(str(path), joint, f"{what}; its movable joints are: {', '.join(joints)}")
        _read_sourced(entry, Gearbox, str(path), joint, None)


def load_gearbox(path: Path, joint: str, overrides: Table | None = None,
                 urdf_friction: tuple[float | None, float | None, str] | None = None) -> tuple[Gearbox, dict]:
    """The gearbox entry of ``joint``. ``urdf_friction`` = (damping, friction, URDF file) from the joint's
    ``<dynamics>``: used as joint viscous / Coulomb friction where the entry does not set them (the
    gearboxes file wins; a study's gearbox_overrides win over both). The source of each of these fields says
    which was used: the URDF's, or the file's "used instead of" the URDF's value."""
    doc = read_toml(path)
    if joint not in doc:
        raise InputError(str(path), joint, f"no gearbox for joint {joint!r}; this file has: {', '.join(doc) or '(none)'}")
    defaults = {}
    if urdf_friction is not None:
        damping, friction, urdf = urdf_friction
        if damping is not None:
            defaults["viscous_friction_nm_s_per_rad"] = (damping, f"URDF {urdf}: <dynamics damping> of {joint}")
        if friction is not None:
            defaults["coulomb_friction_nm"] = (friction, f"URDF {urdf}: <dynamics friction> of {joint}")
    gearbox, sources = _read_sourced(doc[joint], Gearbox, str(path), joint, overrides, defaults)
    sources = {k.replace(f"{joint}.", "gearbox.", 1): v for k, v in sources.items()}
    for name, (value, urdf_source) in defaults.items():     # one line per field: which of the two was used
        key = f"gearbox.{name}"
        if key in sources and sources[key] != urdf_source:
            sources[key] = f"{sources[key]} (used instead of {urdf_source} = {value:g})"
    return gearbox, sources


def with_changes(obj: Any, **changes: Any) -> Any:
    """A copy of a parameter object with some fields changed (validated again)."""
    return replace(obj, **changes)
