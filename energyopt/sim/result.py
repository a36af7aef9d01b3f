"""Simulation results: named time series with units, per-axis and per-link totals (typed, by name), the headline
figures (cycle energy, peak supply current) and the summary dict (summary.json)."""

from __future__ import annotations

import html
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ..frozen import FrozenDict

if TYPE_CHECKING:
    import pandas

    from ..motion.interpolator import Reference
    from ..study import Study

from ..model.bus import BS, BUS_PARAMS, supply_flow
from ..model.losses import NUMPY
from .closed_loop import FAULT, FAULT_CODES, S
from .standby import ControlBooks, control_books

#: summary fields of one axis, with their units (docs/output-format.md lists the same)
AXIS_FIELDS = {
    "energy_j": "J", "consumed_energy_j": "J", "recovered_energy_j": "J", "mechanical_energy_j": "J",
    "copper_loss_j": "J", "iron_loss_j": "J", "friction_loss_j": "J", "gear_loss_j": "J", "inverter_loss_j": "J",
    "magnetic_energy_change_j": "J", "user_model_energy_j": "J", "peak_current_a": "A", "rms_current_a": "A",
    "peak_torque_nm": "N m", "max_following_error": "rad", "brake_coil_energy_j": "J",
    "control_electronics_energy_j": "J",
}
_ENERGY_MAP = {"consumed_energy_j": "e_consumed", "recovered_energy_j": "e_recovered",
               "mechanical_energy_j": "e_mechanical", "copper_loss_j": "e_copper", "iron_loss_j": "e_iron",
               "friction_loss_j": "e_friction", "gear_loss_j": "e_gear", "inverter_loss_j": "e_inverter",
               "magnetic_energy_change_j": "e_magnetic"}


class Fault(NamedTuple):
    """A drive's fault: the axis, when it tripped [s], its code and cause (docs/cli.md lists the causes)."""

    axis: str
    time_s: float
    code: int
    cause: str


def cycle_energy(summary: Mapping[str, Any]) -> float:
    """The cost of one cycle [J], from a summary (:meth:`SimulationResult.summary`): of a periodic steady cycle
    its grid import - export; of a single run grid import - export - the energy left in the DC links'
    capacitors (which the next cycle would use); and the brake coils from the mains through the 24 V supply (and
    what hibernating links change, sim.standby). The drives' electronics are reported beside it
    (``control_supply.electronics_energy_j``). The figure every optimiser minimises and docs quote."""
    buses = summary["buses"]
    credit = 0.0 if "periodic" in summary else 1.0
    control = summary.get("control_supply", {})
    return float(sum(b["grid_import_energy_j"] - b["grid_export_energy_j"] - credit * b["capacitor_energy_change_j"]
                     for b in buses.values()) + control.get("brake_coil_energy_j", 0.0)
                 + control.get("hibernation_energy_j", 0.0))


def peak_supply_current(result: "SimulationResult") -> float:
    """Peak of the summed DC-side supply currents of all links [A] (the figure ``peak-current`` minimises)."""
    return float(np.max(np.abs(np.sum([b.supply_current_a for b in result.bus_series], axis=0))))


def _equal(a: Any, b: Any) -> bool:
    """Values of a result's fields equal (arrays element by element, NaN equal to NaN; dicts by key)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape
                and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f" and b.dtype.kind == "f")))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and not hasattr(a, "_fields"):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, BusResult):
        return _fields_equal(a, b)
    return bool(a == b)


def _fields_equal(one: Any, other: Any) -> bool:
    return type(one) is type(other) and all(_equal(getattr(one, f.name), getattr(other, f.name))
                                            for f in fields(one))


@dataclass(frozen=True)
class AxisSummary:
    """One axis' totals over the run (rows of :meth:`SimulationResult.summary`'s ``axes``), units in the names;
    energies DC side, > 0 drawn (docs/cli.md)."""

    name: str
    bus: str
    energy_j: float
    consumed_energy_j: float
    recovered_energy_j: float
    mechanical_energy_j: float
    copper_loss_j: float
    iron_loss_j: float
    friction_loss_j: float
    gear_loss_j: float
    inverter_loss_j: float
    magnetic_energy_change_j: float
    user_model_energy_j: float
    peak_current_a: float
    rms_current_a: float
    peak_torque_nm: float
    max_following_error_rad: float
    faults: tuple[Fault, ...]
    brake_coil_energy_j: float = 0.0
    control_electronics_energy_j: float = 0.0


@dataclass(frozen=True)
class BusSummary:
    """One DC link's totals over the run, units in the names (docs/cli.md); ``supply`` its supply's type."""

    name: str
    supply: str
    axes: tuple[str, ...]
    capacitance_f: float
    grid_import_energy_j: float
    grid_export_energy_j: float
    chopper_energy_j: float
    capacitor_energy_change_j: float
    supply_loss_j: float
    standby_energy_j: float
    reused_recuperation_j: float
    peak_supply_current_a: float
    rms_supply_current_a: float
    peak_supply_power_w: float
    peak_chopper_power_w: float
    min_voltage_v: float
    max_voltage_v: float
    books_residual_j: float


@dataclass(frozen=True, eq=False, repr=False)
class SimulationResult:
    """Time series (rows = ``time_s``, columns = axes in ``axis_names``) and totals of one run.

    Arrays (N+1, n_axes) unless noted, joint side unless noted:
    ``position`` [rad], ``velocity`` [rad/s], ``position_command`` [rad] (interpolator output),
    ``following_error`` [rad], ``current_a`` [A rms, torque-producing], ``torque_nm`` [N m, motor
    electromagnetic], ``voltage_q_v`` [V rms phase], ``power_w`` [W, DC side, > 0 drawn, mean over the
    step ending at that row], ``energy_j`` [J, net DC-side energy since t = 0], ``drive_state`` (1 ready,
    2 operational, 3 fault), ``energies`` (dict of (N+1, n) cumulative energy terms [J]).
    """

    study_name: str
    axis_names: list[str]
    step_s: float
    time_s: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    position_command: np.ndarray
    following_error: np.ndarray
    current_a: np.ndarray
    torque_nm: np.ndarray
    voltage_q_v: np.ndarray
    power_w: np.ndarray
    energy_j: np.ndarray
    drive_state: np.ndarray
    energies: dict[str, np.ndarray]
    faults: tuple[Fault, ...]
    move_starts_s: tuple[float, ...]
    move_ends_s: tuple[float, ...]
    phase_resistance_ohm: np.ndarray
    #: the time series of each DC link, in the study's order (their totals by name: :attr:`buses`)
    bus_series: tuple["BusResult", ...] = ()
    axis_bus: dict[str, str] = field(default_factory=dict)
    #: periodic operation: the cycles run until the DC links repeated (this result is the last, steady one)
    periodic_cycles: int | None = None
    #: the 24 V side: brake coils, drive electronics, the axes' rests in power-saving modes (sim.standby)
    control: ControlBooks | None = None

    @classmethod
    def from_run(cls, study: "Study", ref: "Reference", x0: np.ndarray, x_all: np.ndarray, y_all: np.ndarray,
                 params: dict[str, np.ndarray], xb0: np.ndarray, xb_all: np.ndarray, bus_params: np.ndarray,
                 periodic_cycles: int | None = None) -> "SimulationResult":
        """The result of one closed-loop run: the states ``x0``, ``x_all`` (per step, axis, state) and outputs
        ``y_all`` of the compiled step, the links' states ``xb0``, ``xb_all``, and the parameters it ran with."""
        n = len(study.axes)
        n_steps = x_all.shape[0]
        ns = study.simulation.substeps
        step = study.simulation.step_s
        x = np.concatenate([x0[None], x_all], axis=0)          # (N+1, n, nstate)
        t = np.arange(n_steps + 1) * step
        idx = np.minimum(np.arange(n_steps + 1) * ns, len(ref.t) - 1)
        command = ref.position[idx]
        state = x[:, :, S["drive_state"]]
        following = np.where(state == FAULT, 0.0, command - x[:, :, S["q"]])
        tau = np.concatenate([x0[:, S["i"]][None] * params["torque_constant"], y_all[0:n].T], axis=0)
        u_q = np.concatenate([x0[:, S["cur_integral"]][None], y_all[n:2 * n].T], axis=0)
        energies = {key: x[:, :, S[col]] for key, col in _ENERGY_MAP.items()}
        net = energies["consumed_energy_j"] - energies["recovered_energy_j"]
        power = np.diff(net, axis=0) / step
        power = np.concatenate([power[:1], power], axis=0)
        faults = []
        codes = x[:, :, S["fault_code"]]
        for k, name in enumerate(study.axis_names):
            hit = np.nonzero(codes[:, k] > 0)[0]
            if hit.size:
                code = int(codes[hit[0], k])
                faults.append(Fault(name, float(t[hit[0]]), code, FAULT_CODES.get(code, "unknown")))
        xb = np.concatenate([xb0[None], xb_all], axis=0)        # (N+1, nb, nbstate)
        buses = []
        for b, bus in enumerate(study.buses):
            on_bus = [study.axis_names.index(a) for a in bus.axes]
            buses.append(BusResult.from_states(bus, t, xb[:, b, :], power[:, on_bus].sum(axis=1),
                                               {name: bus_params[k, b] for k, name in enumerate(BUS_PARAMS)}, step))
        axis_bus = {a: bus.name for bus in study.buses for a in bus.axes}
        return cls(study_name=study.name, axis_names=study.axis_names, step_s=step, time_s=t,
                   position=x[:, :, S["q"]], velocity=x[:, :, S["v"]], position_command=command,
                   following_error=following, current_a=x[:, :, S["i"]], torque_nm=tau, voltage_q_v=u_q,
                   power_w=power, energy_j=net, drive_state=state, energies=energies, faults=tuple(faults),
                   move_starts_s=ref.move_starts_s, move_ends_s=ref.move_ends_s,
                   phase_resistance_ohm=params["resistance"], bus_series=tuple(buses), axis_bus=axis_bus,
                   periodic_cycles=periodic_cycles, control=control_books(study, ref, float(t[-1])))

    # -- totals ------------------------------------------------------------------------------
    @property
    def duration_s(self) -> float:
        """The run's length [s] (its last row's time)."""
        return float(self.time_s[-1])

    @property
    def cycle_energy_j(self) -> float:
        """The cost of one cycle [J]: grid import - export, less the energy left in the DC links of a single run
        (:func:`cycle_energy`); the figure the optimisers minimise and docs quote."""
        return cycle_energy(self.summary())

    @property
    def peak_supply_current_a(self) -> float:
        """Peak of the summed DC-side supply currents of all links [A] (:func:`peak_supply_current`)."""
        return peak_supply_current(self)

    @property
    def ok(self) -> bool:
        """No drive faulted."""
        return not self.faults

    @property
    def axes(self) -> Mapping[str, AxisSummary]:
        """Each axis' totals by name (``result.axes["A2"].energy_j``), read-only."""
        return FrozenDict({name: _axis_summary(name, a) for name, a in self.summary()["axes"].items()})

    @property
    def buses(self) -> Mapping[str, BusSummary]:
        """Each DC link's totals by name (``result.buses["bus"].chopper_energy_j``), read-only; their time series
        in :attr:`bus_series`."""
        def typed(name: str, b: dict[str, Any]) -> BusSummary:
            values: dict[str, Any] = {k: tuple(v) if k == "axes" else v for k, v in b.items()}
            return BusSummary(name=name, **values)
        return FrozenDict({name: typed(name, b) for name, b in self.summary()["buses"].items()})

    def axis_summary(self, axis: int | str) -> dict[str, Any]:
        """One axis' totals as in summary.json, by its index or name (typed: :attr:`axes`)."""
        if isinstance(axis, str):
            if axis not in self.axis_names:
                raise KeyError(f"no axis {axis!r} in this result; axes: {', '.join(self.axis_names)}")
            k = self.axis_names.index(axis)
        elif isinstance(axis, (int, np.integer)) and not isinstance(axis, bool) and -len(self.axis_names) <= axis < len(self.axis_names):
            k = int(axis) % len(self.axis_names)
        else:
            raise KeyError(f"axis {axis!r}: allowed: an axis name ({', '.join(self.axis_names)}) or an index from 0 to "
                           f"{len(self.axis_names) - 1}")
        final = {key: float(v[-1, k]) for key, v in self.energies.items()}
        energy = final["consumed_energy_j"] - final["recovered_energy_j"]
        rms = math.sqrt(max(final["copper_loss_j"], 0.0) / (3.0 * self.phase_resistance_ohm[k] * self.duration_s))
        out: dict[str, Any] = {"energy_j": energy}
        out.update({key: final[key] for key in _ENERGY_MAP})
        # generic user model: motor torque x motor speed + I^2 R, i.e. everything but the inverter
        # (and the stored magnetic energy); the air-gap power is mechanical + friction + iron + gear
        out["user_model_energy_j"] = (final["mechanical_energy_j"] + final["friction_loss_j"] + final["iron_loss_j"]
                                      + final["gear_loss_j"] + final["copper_loss_j"])
        out["peak_current_a"] = float(np.max(np.abs(self.current_a[:, k])))
        out["rms_current_a"] = rms
        out["peak_torque_nm"] = float(np.max(np.abs(self.torque_nm[:, k])))
        out["max_following_error"] = float(np.max(np.abs(self.following_error[:, k])))
        out["faults"] = [f._asdict() for f in self.faults if f.axis == self.axis_names[k]]
        out["bus"] = self.axis_bus.get(self.axis_names[k], "")
        if self.control is not None:
            out.update(self.control.axis_energies(k))
        return out

    def summary(self) -> dict[str, Any]:
        """The content of summary.json (see docs/output-format.md)."""
        axes = {name: self.axis_summary(k) for k, name in enumerate(self.axis_names)}
        summary: dict[str, Any] = {
            "study": self.study_name,
            "duration_s": self.duration_s,
            "step_s": self.step_s,
            "total_energy_j": float(sum(a["energy_j"] for a in axes.values())),
            "total_user_model_energy_j": float(sum(a["user_model_energy_j"] for a in axes.values())),
            "axes": axes,
            "faults": [f._asdict() for f in self.faults],
            "units": {**AXIS_FIELDS, "duration_s": "s", "step_s": "s", "total_energy_j": "J"},
        }
        bus_summaries = {bus.name: bus.summary(axes) for bus in self.bus_series}
        summary["buses"] = bus_summaries            # one shape for one link (named "bus" by default) or many
        summary["total_grid_energy_j"] = float(sum(b["grid_import_energy_j"] - b["grid_export_energy_j"]
                                                   for b in bus_summaries.values()))
        if self.control is not None:
            summary["control_supply"] = self.control.summary()
            summary["units"]["control_supply"] = "J"
        if self.periodic_cycles is not None:
            summary["periodic"] = {"cycles_to_settle": self.periodic_cycles, "cycle_time_s": self.duration_s}
        summary["units"].update(BUS_FIELDS)
        summary["units"]["total_grid_energy_j"] = "J"
        return summary

    # -- views -------------------------------------------------------------------------------
    def __eq__(self, other: object) -> bool:
        """Equal when every time series and total is (arrays element by element); never raises."""
        if not isinstance(other, SimulationResult):
            return NotImplemented
        return self is other or _fields_equal(self, other)

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        state = "ok" if self.ok else f"{len(self.faults)} fault(s): " + ", ".join(f"{f.axis} {f.cause}" for f in self.faults)
        return (f"SimulationResult({self.study_name!r}: {self.duration_s:.3f} s, cycle energy {self.cycle_energy_j:.2f} J, "
                f"peak supply current {self.peak_supply_current_a:.3f} A, {state})")

    def _repr_html_(self) -> str:
        """The summary table, for a notebook."""
        return summary_html(self)

    def to_dataframe(self) -> "pandas.DataFrame":
        """The time series as a pandas DataFrame: time [s] as the index (``time_s``), one column per series and
        axis or link, each named ``<axis or link>.<quantity>_<unit>`` (the columns of timeseries.csv)."""
        import pandas

        cols = self.timeseries_columns()
        index = pandas.Index(cols.pop("time_s"), name="time_s")
        return pandas.DataFrame(cols, index=index)

    # -- files -------------------------------------------------------------------------------
    def timeseries_columns(self) -> dict[str, np.ndarray]:
        """The time series by column name, a unit in each (``A2.position_rad``; ``drive_state`` is a code), as in
        timeseries.csv and :meth:`to_dataframe` (docs/cli.md)."""
        cols: dict[str, np.ndarray] = {"time_s": self.time_s}
        for k, name in enumerate(self.axis_names):
            cols[f"{name}.position_command_rad"] = self.position_command[:, k]
            cols[f"{name}.position_rad"] = self.position[:, k]
            cols[f"{name}.velocity_rad_s"] = self.velocity[:, k]
            cols[f"{name}.torque_nm"] = self.torque_nm[:, k]
            cols[f"{name}.current_a"] = self.current_a[:, k]
            cols[f"{name}.power_w"] = self.power_w[:, k]
            cols[f"{name}.energy_j"] = self.energy_j[:, k]
            cols[f"{name}.following_error_rad"] = self.following_error[:, k]
            cols[f"{name}.drive_state"] = self.drive_state[:, k]
        for bus in self.bus_series:
            cols[f"{bus.name}.voltage_v"] = bus.voltage_v
            cols[f"{bus.name}.supply_power_w"] = bus.supply_power_w
            cols[f"{bus.name}.supply_current_a"] = bus.supply_current_a
            cols[f"{bus.name}.chopper_power_w"] = bus.chopper_power_w
        return cols

    def write(self, out_dir: Path) -> list[Path]:
        """Write summary.json and timeseries.csv into ``out_dir`` (figures: energyopt.report.plots)."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        written = []
        summary_path = out_dir / "summary.json"
        summary_path.write_text(json.dumps(self.summary(), indent=2) + "\n")
        written.append(summary_path)
        cols = self.timeseries_columns()
        csv_path = out_dir / "timeseries.csv"
        np.savetxt(csv_path, np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols),
                   comments="", fmt="%.10g")
        written.append(csv_path)
        return written


#: summary fields of one DC link, with their units
BUS_FIELDS = {
    "grid_import_energy_j": "J", "grid_export_energy_j": "J", "chopper_energy_j": "J",
    "capacitor_energy_change_j": "J", "supply_loss_j": "J", "standby_energy_j": "J", "reused_recuperation_j": "J",
    "peak_supply_current_a": "A", "rms_supply_current_a": "A", "peak_supply_power_w": "W",
    "peak_chopper_power_w": "W", "min_voltage_v": "V", "max_voltage_v": "V", "books_residual_j": "J",
}


@dataclass(frozen=True, eq=False)
class BusResult:
    """Time series of one DC link (rows as in :class:`SimulationResult`).

    ``voltage_v`` [V], ``supply_current_a`` [A, DC side, > 0 into the link] and ``grid_power_now_w``
    [W] at the row's instant; ``supply_power_w`` [W, grid side, > 0 drawn from the mains] and
    ``chopper_power_w`` [W] as means over the step ending at the row; ``energies`` cumulative [J].
    """

    name: str
    supply: str
    axes: tuple[str, ...]
    capacitance_f: float
    chopper_on_v: float | None
    chopper_off_v: float | None
    voltage_v: np.ndarray
    supply_current_a: np.ndarray
    supply_power_w: np.ndarray
    grid_power_now_w: np.ndarray
    chopper_power_w: np.ndarray
    energies: dict[str, np.ndarray]
    min_voltage_v: float
    max_voltage_v: float
    duration_s: float

    @classmethod
    def from_states(cls, bus, t, xb, drive_power, b, step) -> "BusResult":
        """``drive_power``: the drives' net DC power per row [W]; ``b``: the link's BUS_PARAMS values."""
        energies = {key: xb[:, BS[key]] for key in ("e_import", "e_export", "e_chopper", "e_supply_loss", "e_standby",
                                                    "e_capacitor", "e_reused", "e_supply_current2")}

        def mean_power(e):
            p = np.diff(e) / step
            return np.concatenate([p[:1], p])

        grid = mean_power(energies["e_import"] - energies["e_export"])
        chopper_power = mean_power(energies["e_chopper"])
        voltage = xb[:, BS["voltage"]]
        # supply current and grid power at each row's instant, from the link voltage (diode, regenerative)
        # or the power balance (ideal), with the same formula the step integrates
        current, grid_now = supply_flow(NUMPY, bus.supply.type, voltage, drive_power + chopper_power
                                        + bus.supply.standby_power_w, b)
        chopper = bus.chopper
        return cls(name=bus.name, supply=bus.supply.type, axes=bus.axes, capacitance_f=bus.capacitance_f,
                   chopper_on_v=chopper.on_voltage_v if chopper else None,
                   chopper_off_v=chopper.off_voltage_v if chopper else None,
                   voltage_v=voltage, supply_current_a=np.asarray(current, dtype=float), supply_power_w=grid,
                   grid_power_now_w=np.asarray(grid_now, dtype=float), chopper_power_w=chopper_power,
                   energies=energies,
                   min_voltage_v=float(xb[-1, BS["min_voltage"]]), max_voltage_v=float(xb[-1, BS["max_voltage"]]),
                   duration_s=float(t[-1]))

    def summary(self, axes_summary: dict[str, dict]) -> dict[str, Any]:
        """The link's totals as in summary.json; ``axes_summary`` gives the drives' energies for its books."""
        e = {k: float(v[-1]) for k, v in self.energies.items()}
        v0, v1 = float(self.voltage_v[0]), float(self.voltage_v[-1])
        capacitor = 0.5 * self.capacitance_f * (v1 * v1 - v0 * v0)
        drives = sum(axes_summary[a]["energy_j"] for a in self.axes)
        out: dict[str, Any] = {
            "supply": self.supply,
            "axes": list(self.axes),
            "capacitance_f": self.capacitance_f,
            "grid_import_energy_j": e["e_import"],
            "grid_export_energy_j": e["e_export"],
            "chopper_energy_j": e["e_chopper"],
            "capacitor_energy_change_j": capacitor,
            "supply_loss_j": e["e_supply_loss"],
            "standby_energy_j": e["e_standby"],
            "reused_recuperation_j": e["e_reused"],
            "peak_supply_current_a": float(np.max(np.abs(self.supply_current_a))),
            "rms_supply_current_a": float(np.sqrt(max(e["e_supply_current2"], 0.0) / self.duration_s)),
            "peak_supply_power_w": float(max(np.max(self.supply_power_w), np.max(self.grid_power_now_w))),
            "peak_chopper_power_w": float(np.max(self.chopper_power_w)),
            "min_voltage_v": self.min_voltage_v,
            "max_voltage_v": self.max_voltage_v,
        }
        # grid import - export = drives + chopper + capacitor + supply loss + standby (to the integrator's error)
        out["books_residual_j"] = (out["grid_import_energy_j"] - out["grid_export_energy_j"]
                                   - (drives + out["chopper_energy_j"] + capacitor + out["supply_loss_j"]
                                      + out["standby_energy_j"]))
        return out


def _axis_summary(name: str, a: Mapping[str, Any]) -> AxisSummary:
    values: dict[str, Any] = {k: v for k, v in a.items() if k not in ("faults", "max_following_error")}
    return AxisSummary(name=name, max_following_error_rad=a["max_following_error"],
                       faults=tuple(Fault(**f) for f in a["faults"]), **values)


def summary_html(result: SimulationResult) -> str:
    """A result's headline figures and per-axis and per-link totals as an HTML table (a notebook's view)."""
    e = html.escape
    rows = "".join(f"<tr><td>{e(n)}</td><td>{a.energy_j:.3f}</td><td>{a.consumed_energy_j:.3f}</td>"
                   f"<td>{a.recovered_energy_j:.3f}</td><td>{a.peak_current_a:.3f}</td><td>{a.rms_current_a:.3f}</td>"
                   f"<td>{a.max_following_error_rad:.2e}</td></tr>" for n, a in result.axes.items())
    links = "".join(f"<tr><td>{e(n)} ({e(b.supply)})</td><td>{b.grid_import_energy_j:.2f}</td>"
                    f"<td>{b.grid_export_energy_j:.2f}</td><td>{b.chopper_energy_j:.2f}</td>"
                    f"<td>{b.capacitor_energy_change_j:+.2f}</td><td>{b.peak_supply_current_a:.3f}</td></tr>"
                    for n, b in result.buses.items())
    faults = "".join(f"<p>FAULT {e(f.axis)} at {f.time_s:.3f} s: {e(f.cause)}</p>" for f in result.faults)
    return (f"<div><b>{e(result.study_name)}</b>: {result.duration_s:.3f} s, cycle energy "
            f"<b>{result.cycle_energy_j:.2f} J</b>, peak supply current {result.peak_supply_current_a:.3f} A{faults}"
            "<table><tr><th>axis</th><th>energy [J]</th><th>consumed [J]</th><th>recovered [J]</th>"
            f"<th>peak I [A]</th><th>rms I [A]</th><th>max following error [rad]</th></tr>{rows}</table>"
            "<table><tr><th>DC link</th><th>grid import [J]</th><th>grid export [J]</th><th>chopper [J]</th>"
            f"<th>capacitor change [J]</th><th>peak supply current [A]</th></tr>{links}</table></div>")
