"""Power-saving modes in the dwells, as a drive and a PLC run them (docs/standby.md): when each axis rests, the
commands that take it there and back, the enable channel the closed-loop step reads, and the books of the 24 V
side (brake coils, drive electronics), which the DC link does not see.

An axis' dwell is a span in which its reference stands still (after a move, until its next move; in periodic
operation a span across the cycle's end is one dwell; in a single run the start delay before the first command is
the run's settling, not a dwell). Its modes (``[standby]``, energyopt.study.standby):

- ``hold``: position control holds the axis (no command).
- ``brake``: at the dwell's first bus cycle the PLC withdraws the enable; the drive switches the brake coil off
  and keeps holding for the brake's engage time, then removes the torque: the power stage stops switching and
  the brake holds the joint at rest. Before the next move the drive is enabled again (the power stage takes the
  load with the holding torque as pre-control, for its enable time), then the brake coil is switched on and the
  brake releases within its release time, just when the move starts.
- ``drive_off``: as ``brake``; while disabled the drive's electronics are down to their off level, and they
  wake (the wake time) before the enable.

A dwell too short for its mode's transitions runs ``hold`` (the rest says why); a brake that cannot hold the
joint's static load there (gravity at the dwell's position, motor side) is refused with an error naming the
field. A DC link whose drives all rest may ``hibernate``: its supply disconnects, the capacitor bleeds, and before
the first drive is enabled again the pre-charge takes its time and energy; the link's books are then corrected by
arithmetic (every drive on it disabled, the closed loop sees only the standby drain there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..errors import InputError

if TYPE_CHECKING:
    from ..motion.interpolator import Reference
    from ..study import Study

#: the reference stands still: |velocity| [rad/s] and |acceleration| [rad/s^2] at most these
REST_VELOCITY, REST_ACCELERATION = 1e-9, 1e-6
#: a standstill shorter than this many bus cycles is no dwell
MIN_DWELL_BUS_CYCLES = 2
#: pre-charge time of a link [s] per (V of mains x F of capacitance): Rexroth HMV01 charging time t4 ~ 0.7 U C
#: (shared/research/parameters.md sec. 4), the mains taken as the link's nominal DC voltage / 1.35
PRECHARGE_S_PER_V_F = 0.7


class Rest(NamedTuple):
    """One dwell of one axis and the mode it runs, with its command times [s from the run's or cycle's start;
    in periodic operation they may pass the cycle's end, taken modulo the cycle time]."""

    axis: str
    dwell: int
    mode: str                 # asked for
    effective: str            # run: the asked mode, or hold when the dwell is too short for it
    start_s: float            # the axis' reference reaches its target
    end_s: float              # its next move starts
    brake_on_s: float         # enable withdrawn: brake coil off (its engage time runs)
    disable_s: float          # the brake holds: torque removed, power stage off
    wake_s: float             # drive_off: electronics back up (= disable_s for brake)
    enable_s: float           # power stage on, takes the load
    brake_off_s: float        # brake coil on; the shaft free at end_s
    note: str = ""

    @property
    def rest_s(self) -> float:
        """How long the power stage is off [s]."""
        return self.enable_s - self.disable_s if self.effective != "hold" else 0.0

    @property
    def command_end_s(self) -> float:
        """When the PLC commands the mode's end: the wake for drive_off, the enable for brake."""
        return self.wake_s if self.effective == "drive_off" else self.enable_s


def _ceil_to(t: float, grid: float) -> float:
    return math.ceil(t / grid - 1e-9) * grid


def _floor_to(t: float, grid: float) -> float:
    return math.floor(t / grid + 1e-9) * grid


def dwell_windows(ref: "Reference", k: int, periodic: bool, bus_cycle_s: float) -> list[tuple[float, float, int]]:
    """Axis ``k``'s dwells in the reference: (start [s], end [s], sample index of the start), in time order."""
    still = (np.abs(ref.velocity[:, k]) <= REST_VELOCITY) & (np.abs(ref.acceleration[:, k]) <= REST_ACCELERATION)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(np.int8), [0]])))
    t, total = ref.t, ref.duration_s
    runs = [(int(a), int(b)) for a, b in zip(edges[0::2], edges[1::2])]
    windows = [(float(t[a]), float(t[b]) if b < len(t) else total, a) for a, b in runs]
    if periodic and len(windows) > 1 and runs[0][0] == 0 and runs[-1][1] == len(t):
        first = windows.pop(0)
        last = windows.pop()
        windows.append((last[0], first[1] + total, last[2]))
    elif not periodic and windows and runs[0][0] == 0:
        windows.pop(0)
    return [w for w in windows if w[1] - w[0] >= MIN_DWELL_BUS_CYCLES * bus_cycle_s - 1e-12]


def transitions_s(study: "Study", k: int, mode: str) -> float:
    """The least dwell [s] mode ``mode`` fits in on axis ``k`` (engage + wake + enable + release, and one bus
    cycle to round the commands onto the bus cycle at each end)."""
    if mode == "hold":
        return 0.0
    dt = study.axes[k].drivetrain
    assert dt.brake is not None, "a rest mode needs a brake (checked when the study is read)"
    wake = dt.control.wake_time_s if mode == "drive_off" else 0.0
    return (dt.brake.engage_time_s + wake + dt.control.power_stage_enable_time_s + dt.brake.release_time_s
            + 2.0 * study.simulation.bus_cycle_s)


def static_load_nm(study: "Study", ref: "Reference", sample: int, k: int) -> float:
    """The static torque the brake of axis ``k`` holds at the reference's position at ``sample`` [N m, motor
    side]: gravity on the joint through the gear (no gear efficiency credited)."""
    gravity = study.mechanics.gravity_torque(np.asarray(ref.position[sample], dtype=float))
    return abs(float(gravity[k])) / abs(study.axes[k].drivetrain.gearbox.gear_ratio)


def brake_holds(study: "Study", ref: "Reference", sample: int, k: int) -> bool:
    """The brake of axis ``k`` holds the static load at ``sample`` (no brake: False)."""
    brake = study.axes[k].drivetrain.brake
    return brake is not None and brake.holding_torque_nm >= static_load_nm(study, ref, sample, k)


def _rest(study: "Study", k: int, dwell: int, mode: str, window: tuple[float, float, int]) -> Rest:
    start, end, _ = window
    name, dt, bus = study.axes[k].name, study.axes[k].drivetrain, study.simulation.bus_cycle_s
    if mode == "hold":
        return Rest(name, dwell, mode, "hold", start, end, end, end, end, end, end)
    assert dt.brake is not None, "a rest mode needs a brake (checked when the study is read)"
    brake_on = _ceil_to(start, bus)
    disable = brake_on + dt.brake.engage_time_s
    enable = _floor_to(end - dt.brake.release_time_s - dt.control.power_stage_enable_time_s, bus)
    wake = enable - dt.control.wake_time_s if mode == "drive_off" else enable
    if wake <= disable + 1e-12:
        note = (f"the dwell of {end - start:.4g} s is shorter than {mode}'s transitions "
                f"({transitions_s(study, k, mode):.4g} s with the bus-cycle rounding): held")
        return Rest(name, dwell, mode, "hold", start, end, end, end, end, end, end, note)
    return Rest(name, dwell, mode, mode, start, end, brake_on, disable, wake, enable,
                enable + dt.control.power_stage_enable_time_s)


def rests(study: "Study", ref: "Reference") -> tuple[Rest, ...]:
    """Every dwell of every axis with the mode the study's ``[standby]`` asks and what runs there; a brake that
    cannot hold its dwell's static load is an InputError naming the field."""
    periodic = study.simulation.cycle_time_s is not None
    out: list[Rest] = []
    for k, axis in enumerate(study.axes):
        for dwell, window in enumerate(dwell_windows(ref, k, periodic, study.simulation.bus_cycle_s)):
            mode = study.standby.axis_mode(axis.name, dwell)
            if mode != "hold" and not brake_holds(study, ref, window[2], k):
                brake = axis.drivetrain.brake
                raise InputError(str(study.origins.get("standby", study.path)), f"standby.axes.{axis.name}[{dwell}]",
                                 f"is {mode!r}, but the brake holds {brake.holding_torque_nm if brake else 0:g} N m and "
                                 f"the joint's static load there is {static_load_nm(study, ref, window[2], k):.4g} N m "
                                 "(motor side); allowed here: hold")
            out.append(_rest(study, k, dwell, mode, window))
    return tuple(out)


def coil_power_w(study: "Study") -> float:
    """The brake coils' draw from the mains while every brake is released [W] (the fast tiers add it to their
    cycle energy as the closed loop's books do; they know no rests)."""
    return float(sum(a.drivetrain.brake.coil_power_w / a.drivetrain.control.supply_efficiency
                     for a in study.axes if a.drivetrain.brake is not None))


def _intervals(rest_list, k_name: str, lo: str, hi: str) -> list[tuple[float, float]]:
    return [(getattr(r, lo), getattr(r, hi)) for r in rest_list if r.axis == k_name and r.effective != "hold"]


def folded(intervals: list[tuple[float, float]], period: float | None) -> list[tuple[float, float]]:
    """Intervals folded into [0, period) (periodic operation), a wrapping one split in two."""
    if period is None:
        return intervals
    out = []
    for a, b in intervals:
        shift = math.floor(a / period) * period
        a, b = a - shift, b - shift
        out.extend([(a, min(b, period))] + ([(0.0, b - period)] if b > period else []))
    return out


def covered(intervals: list[tuple[float, float]], edges: np.ndarray) -> np.ndarray:
    """Per span [edges[j], edges[j+1]) the time the intervals cover in it [s]."""
    out = np.zeros(len(edges) - 1)
    for a, b in intervals:
        out += np.clip(np.minimum(edges[1:], b) - np.maximum(edges[:-1], a), 0.0, None)
    return out


def enable_table(study: "Study", ref: "Reference", cycles: int) -> np.ndarray | None:
    """The enable channel per controller cycle and axis, (cycles, n), with the rests' disabled spans and the
    run's enable time; None when no axis rests (the step then reads the run's enable time alone)."""
    plan = rests(study, ref) if study.standby.active else ()
    if not any(r.effective != "hold" for r in plan):
        return None
    sim = study.simulation
    t = np.arange(cycles) * sim.substep_s
    table = np.repeat((t >= sim.enable_time_s - 1e-12).astype(float)[:, None], len(study.axes), axis=1)
    for k, axis in enumerate(study.axes):
        for a, b in folded(_intervals(plan, axis.name, "disable_s", "enable_s"), sim.cycle_time_s):
            table[(t >= a - 1e-12) & (t < b - 1e-12), k] = 0.0
    return table


@dataclass(frozen=True)
class ControlBooks:
    """The 24 V side of one run: per axis the brake coil's and the drive electronics' energy [J, 24 V side], the
    supply efficiency that turns them into energy from the mains, the rests behind them, and per link the
    hibernation's correction of the link's books [J from the mains: + pre-charge, - standby saved]."""

    axis_names: tuple[str, ...]
    brake_coil_j: np.ndarray
    electronics_j: np.ndarray
    efficiency: np.ndarray
    rests: tuple[Rest, ...]
    hibernation_j: dict[str, float]

    def axis_energies(self, k: int) -> dict[str, float]:
        """Axis ``k``'s brake coil and electronics energy [J, 24 V side] (its rows of summary.json)."""
        return {"brake_coil_energy_j": float(self.brake_coil_j[k]),
                "control_electronics_energy_j": float(self.electronics_j[k])}

    def summary(self) -> dict[str, float]:
        """summary.json's ``control_supply``: brake coils and electronics from the mains, the 24 V supply's loss."""
        coil = float(np.sum(self.brake_coil_j / self.efficiency))
        electronics = float(np.sum(self.electronics_j / self.efficiency))
        return {"brake_coil_energy_j": coil, "electronics_energy_j": electronics,
                "supply_loss_j": coil + electronics - float(np.sum(self.brake_coil_j + self.electronics_j)),
                "hibernation_energy_j": float(sum(self.hibernation_j.values()))}


def control_books(study: "Study", ref: "Reference", duration_s: float) -> ControlBooks:
    """The 24 V books of a run of ``duration_s`` (a cycle in periodic operation) with the study's rests: a brake
    coil draws while its brake is released, a drive's electronics their full power but while off."""
    sim = study.simulation
    plan = rests(study, ref) if study.standby.active else ()
    period = sim.cycle_time_s
    edges = np.array([0.0, duration_s])
    coil, electronics = np.zeros(len(study.axes)), np.zeros(len(study.axes))
    for k, axis in enumerate(study.axes):
        dt = axis.drivetrain
        if dt.brake is not None:
            engaged = folded(_intervals(plan, axis.name, "brake_on_s", "brake_off_s"), period)
            engaged += [(0.0, sim.enable_time_s)] if sim.enable_time_s > 0 else []
            coil[k] = dt.brake.coil_power_w * (duration_s - float(covered(engaged, edges)[0]))
        off = folded([(r.disable_s, r.wake_s) for r in plan if r.axis == axis.name and r.effective == "drive_off"],
                       period)
        saved = (dt.control.electronics_power_w - dt.control.off_power_w) * float(covered(off, edges)[0])
        electronics[k] = dt.control.electronics_power_w * duration_s - saved
    efficiency = np.array([a.drivetrain.control.supply_efficiency for a in study.axes])
    return ControlBooks(tuple(study.axis_names), coil, electronics, efficiency, tuple(plan),
                        hibernation(study, plan))


def link_rests(study: "Study", plan: tuple[Rest, ...]) -> dict[str, list[tuple[float, float]]]:
    """Per DC link the spans in which every drive on it is disabled [s] (the first drive's disable to the first
    enable), in time order."""
    out: dict[str, list[tuple[float, float]]] = {}
    for bus in study.buses:
        spans = None
        for name in bus.axes:
            own = sorted(_intervals(plan, name, "disable_s", "enable_s"))
            spans = own if spans is None else [(max(a, c), min(b, d)) for a, b in spans for c, d in own
                                               if min(b, d) > max(a, c)]
        out[bus.name] = spans or []
    return out


def precharge_s(capacitance_f: float, voltage_v: float) -> float:
    """A link's pre-charge time [s] after hibernation (:data:`PRECHARGE_S_PER_V_F`)."""
    return PRECHARGE_S_PER_V_F * voltage_v / 1.35 * capacitance_f


def hibernation(study: "Study", plan: tuple[Rest, ...]) -> dict[str, float]:
    """Per link, what its hibernations change in its books [J from the mains]: the pre-charge draws C U^2 (half
    of it stored again, half lost in the pre-charge resistor; the stored charge is lost in the bleeder while
    disconnected), the link's standby draw stops for the span less the pre-charge. A span too short for the
    pre-charge stays on (:func:`hibernation_fits`)."""
    out: dict[str, float] = {}
    spans = link_rests(study, plan)
    for bus in study.buses:
        total, voltage = 0.0, bus.supply.nominal_voltage_v
        standby = bus.supply.standby_power_w + sum(study.axis(a).drivetrain.inverter.standby_power_w for a in bus.axes)
        for j, (a, z) in enumerate(spans[bus.name]):
            if study.standby.link_mode(bus.name, j) == "hibernate" and hibernation_fits(bus.capacitance_f, voltage, z - a):
                total += bus.capacitance_f * voltage ** 2 - standby * (z - a - precharge_s(bus.capacitance_f, voltage))
        out[bus.name] = total
    return out


def hibernation_fits(capacitance_f: float, voltage_v: float, span_s: float) -> bool:
    """A link's rest of ``span_s`` long enough to bleed and pre-charge again."""
    return span_s > precharge_s(capacitance_f, voltage_v)
