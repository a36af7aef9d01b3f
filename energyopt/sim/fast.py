"""Fast evaluation tier: a motion's energy from its reference trajectory, no closed loop.

For screening thousands of candidate limit sets. Each candidate's interpolator reference
(the same ruckig planning as the closed loop) is taken as the actual motion; inverse dynamics
over all samples at once gives the joint torques, and the *same* gear, motor, inverter
formulas as the closed-loop step (``losses.py``) give currents, voltages and DC-side power.
The DC links are modelled quasi-statically: the capacitor stores braking energy between the
supply's level and the chopper threshold, the diode supplies deficits, the chopper burns the
excess, a regenerative supply feeds it back.

Inverse dynamics: ``backend="compiled"`` evaluates energyopt's symbolic RNEA (held to
``pinocchio.rnea`` to 1e-9 by the tests) as compiled C mapped over all samples;
``backend="pinocchio"`` calls ``pinocchio.rnea`` sample by sample (the reference, slower).
What the tier leaves out: tracking error, current-loop lag, the voltage limit's effect on the
motion (it is only checked), DC-link voltage variation in the losses.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model.bus import BS, RECTIFIER_FACTOR
from .compile import call_in_place, compiled
from ..motion.interpolator import Move, Reference, plan
from ..model.losses import NUMPY, drive_dc_power, motor_current
from .standby import coil_power_w
from .setup import axis_parameters, initial_bus_state, initial_state, max_samples
from ..study import Study, bus_membership, initial_positions

#: samples per call of the compiled inverse dynamics
_CHUNK = 4096
#: memory of one evaluation batch [bytes], and the (candidate, sample, axis) arrays it holds at once
BATCH_BYTES = 256 * 1024 ** 2
ARRAYS_PER_SAMPLE = 24


@dataclass(frozen=True)
class MoveLimits:
    """Deployable parameters of one move: per-axis joint-side limits and the dwell after it."""

    max_velocity: dict[str, float]
    max_acceleration: dict[str, float]
    max_jerk: dict[str, float]
    dwell_s: float


def study_limits(study: Study) -> tuple[MoveLimits, ...]:
    """The limits a study's own moves use."""
    return tuple(MoveLimits(dict(m.max_velocity), dict(m.max_acceleration), dict(m.max_jerk), m.dwell_s)
                 for m in study.moves)


def moves_with(study: Study, limits: tuple[MoveLimits, ...]) -> list[Move]:
    """The study's moves with the given limits and dwells."""
    return [Move(targets=m.targets, max_velocity=l.max_velocity, max_acceleration=l.max_acceleration,
                 max_jerk=l.max_jerk, dwell_s=l.dwell_s, synchronized=m.synchronized)
            for m, l in zip(study.moves, limits)]


def reference_with(study: Study, limits: tuple[MoveLimits, ...], sample_s: float, min_duration_s: float = 0.0,
                   trajectories=None) -> Reference:
    """The interpolator's reference of the study's moves with these limits, sampled every ``sample_s``."""
    sim = study.simulation
    return plan(study.axis_names, initial_positions(study), moves_with(study, limits), start_delay_s=sim.start_delay_s,
                bus_cycle_s=sim.bus_cycle_s, sample_s=sample_s, min_duration_s=max(min_duration_s, sim.min_duration_s),
                origin=str(study.path), trajectories=trajectories, max_samples=max_samples(study, sample_s))


@dataclass
class FastResult:
    """Per-candidate metrics (first axis: candidate). Energies [J], currents [A], torques [N m]."""

    axis_energy_j: np.ndarray          # (C, n) net DC-side energy per axis
    copper_loss_j: np.ndarray          # (C, n)
    inverter_loss_j: np.ndarray        # (C, n)
    peak_current_a: np.ndarray         # (C, n)
    peak_torque_nm: np.ndarray         # (C, n)
    current_ratio: np.ndarray          # (C,) max over axes of peak current / current limit
    torque_ratio: np.ndarray           # (C,) ... of peak torque / torque limit
    voltage_ratio: np.ndarray          # (C,) ... of the needed voltage / the inverter's limit at nominal DC voltage
    speed_ratio: np.ndarray            # (C,) ... of motor speed / max speed
    grid_import_j: np.ndarray          # (C,) summed over DC links
    grid_export_j: np.ndarray          # (C,)
    chopper_j: np.ndarray              # (C,)
    capacitor_change_j: np.ndarray     # (C,)
    peak_supply_current_a: np.ndarray  # (C,) of the summed supply currents
    duration_s: np.ndarray             # (C,)
    brake_coil_j: np.ndarray | float = 0.0   # (C,) the brake coils from the mains (no rests in this tier)

    @property
    def cycle_energy_j(self) -> np.ndarray:
        """Grid import - export - energy left in the DC links, and the brake coils: what the cycle costs (as
        sim.result.cycle_energy counts it; the rests of power-saving modes are the closed loop's)."""
        return self.grid_import_j - self.grid_export_j - self.capacitor_change_j + self.brake_coil_j


class FastEvaluator:
    """Batch evaluation of reference trajectories of one study (see the module docstring)."""

    def __init__(self, study: Study, backend: str = "compiled"):
        if backend not in ("compiled", "pinocchio"):
            raise ValueError("backend must be 'compiled' or 'pinocchio'")
        self.study = study
        self.backend = backend
        self.sample_s = study.simulation.step_s
        self.params = axis_parameters(study)
        self.n = len(study.axes)
        self.membership = bus_membership(study)
        self.max_speed = np.array([a.drivetrain.motor.max_speed_rad_s for a in study.axes])
        #: the brake coils' draw from the mains while released [W] (the closed loop's books, sim.standby)
        self.coil_w = coil_power_w(study)
        x0 = initial_state(study, self.params)
        self.bus_voltage = initial_bus_state(study, self.params, x0)[:, BS["voltage"]]
        if backend == "compiled":
            dyn = study.mechanics.symbolic()
            q, v, a = (ca.SX.sym(s, self.n) for s in ("q", "v", "a"))
            M, b = dyn.terms(q, v)
            single = ca.Function("energyopt_invdyn", [q, v, a], [ca.mtimes(M, a) + b])
            # the loop over samples is part of the generated C code: one call per chunk of samples
            self._invdyn = compiled(single.map(f"energyopt_invdyn_{_CHUNK}", "serial", _CHUNK, [], []))

    # -- pieces ----------------------------------------------------------------------------
    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Joint torques for samples (S, n) [N m], links + reflected rotors."""
        if self.backend == "pinocchio":
            return self.study.mechanics.inverse_dynamics(q, v, a)
        count = q.shape[0]
        chunks = -(-count // _CHUNK)
        padded = chunks * _CHUNK
        out = np.empty((self.n, padded))
        args = [np.zeros((self.n, padded)) for _ in range(3)]
        for arr, x in zip(args, (q, v, a)):
            arr[:, :count] = x.T
        for k in range(chunks):
            cols = slice(k * _CHUNK, (k + 1) * _CHUNK)
            out[:, cols] = call_in_place(self._invdyn, [arg[:, cols] for arg in args])[0]
        return out[:, :count].T

    def evaluate(self, references: list[Reference]) -> FastResult:
        """Metrics of candidates given by their references (all sampled at ``sample_s``), evaluated in
        batches whose arrays stay within :data:`BATCH_BYTES` whatever the population."""
        length = max(len(r.t) for r in references)
        batch = max(1, int(BATCH_BYTES // (length * self.n * 8 * ARRAYS_PER_SAMPLE)))
        if len(references) <= batch:
            return self._evaluate(references, length)
        # every batch padded to the same length, so a candidate's figures do not depend on its batch
        parts = [self._evaluate(references[k:k + batch], length) for k in range(0, len(references), batch)]
        return FastResult(**{f.name: np.concatenate([getattr(part, f.name) for part in parts])
                             for f in dataclasses.fields(FastResult)})

    def _evaluate(self, references: list[Reference], length: int) -> FastResult:
        C, n = len(references), self.n

        def stack(attr):
            out = np.empty((C, length, n))
            for c, r in enumerate(references):
                arr = getattr(r, attr)
                out[c, :len(arr)] = arr
                out[c, len(arr):] = arr[-1] if attr == "position" else 0.0
            return out

        q, v, a = stack("position"), stack("velocity"), stack("acceleration")
        # candidates of different lengths share the batch: samples past a candidate's end do not count
        valid = (np.arange(length)[None, :] < np.array([len(r.t) for r in references])[:, None]).astype(float)
        tau = self.inverse_dynamics(q.reshape(-1, n), v.reshape(-1, n), a.reshape(-1, n)).reshape(C, length, n)
        p = self.params
        current, tau_em, w = motor_current(NUMPY, tau, v, p)
        di = np.gradient(current, self.sample_s, axis=1)
        dc = self.membership.T @ self.bus_voltage                      # (n,) each axis' link voltage
        p_dc, u_q, u_d, p_inv = drive_dc_power(NUMPY, current, w, di, dc, p)
        p_dc = p_dc * valid[:, :, None]
        current = current * valid[:, :, None]
        p_inv = p_inv * valid[:, :, None]
        dt = self.sample_s
        energy = p_dc.sum(axis=1) * dt
        u_max = p["max_modulation"] * dc / math.sqrt(6.0)
        grid = self._buses(p_dc, valid)
        return FastResult(
            axis_energy_j=energy, copper_loss_j=(3.0 * p["resistance"] * current ** 2).sum(axis=1) * dt,
            inverter_loss_j=p_inv.sum(axis=1) * dt,
            peak_current_a=np.abs(current).max(axis=1), peak_torque_nm=np.abs(tau_em).max(axis=1),
            current_ratio=(np.abs(current).max(axis=1) / p["current_limit"]).max(axis=1),
            torque_ratio=(np.abs(tau_em).max(axis=1) / p["torque_limit"]).max(axis=1),
            voltage_ratio=(np.sqrt(u_q ** 2 + u_d ** 2).max(axis=1) / u_max).max(axis=1),
            speed_ratio=(np.abs(w).max(axis=1) / self.max_speed).max(axis=1),
            duration_s=np.array([r.duration_s for r in references]), brake_coil_j=self._coils(references), **grid)

    def _coils(self, references: list[Reference]) -> np.ndarray:
        """The coils' energy over each candidate's run as the closed loop counts it: whole steps, or the cycle."""
        sim = self.study.simulation
        if sim.cycle_time_s is not None:
            return np.full(len(references), self.coil_w * sim.cycle_time_s)
        step = sim.step_s
        return np.array([self.coil_w * math.ceil(r.duration_s / step - 1e-9) * step for r in references])

    def _buses(self, p_dc: np.ndarray, valid: np.ndarray) -> dict[str, np.ndarray]:
        """Quasi-static DC links, vectorised over candidates, stepped over samples."""
        C, S, _ = p_dc.shape
        dt = self.sample_s
        totals = {k: np.zeros(C) for k in ("grid_import_j", "grid_export_j", "chopper_j", "capacitor_change_j")}
        supply_current = np.zeros((C, S))
        for b, bus in enumerate(self.study.buses):
            load = p_dc[:, :, self.membership[b] > 0].sum(axis=2) + bus.supply.standby_power_w * valid   # (C, S)
            s = bus.supply
            v0 = float(self.bus_voltage[b])
            if s.type == "ideal":
                totals["grid_import_j"] += np.clip(load, 0, None).sum(axis=1) * dt
                totals["grid_export_j"] += np.clip(-load, 0, None).sum(axis=1) * dt
                supply_current += load / v0
                continue
            top = bus.chopper.on_voltage_v if bus.chopper else s.overvoltage_v
            capacity = 0.5 * bus.capacitance_f * (top ** 2 - v0 ** 2)
            stored = np.zeros(C)
            if s.type == "diode":
                grid_j, chopper_j, i_s, stored = _diode_link(load, capacity, v0, RECTIFIER_FACTOR * s.mains_voltage_v,
                                                             dt, laps=1)
                totals["chopper_j"] += chopper_j
                supply_current += i_s
                totals["grid_import_j"] += grid_j
            else:  # regenerative: holds the voltage; feeds back up to its power limit
                limit = s.max_power_w
                drawn = np.clip(load, 0, None)
                fed = np.clip(-load, 0, None)
                totals["chopper_j"] += np.clip(fed - limit, 0, None).sum(axis=1) * dt
                totals["grid_import_j"] += (np.minimum(drawn, limit) / s.efficiency).sum(axis=1) * dt
                totals["grid_export_j"] += (np.minimum(fed, limit) * s.efficiency).sum(axis=1) * dt
                supply_current += (np.minimum(drawn, limit) - np.minimum(fed, limit)) / v0
            totals["capacitor_change_j"] += stored
        totals["peak_supply_current_a"] = np.abs(supply_current).max(axis=1)
        return totals


def periodic_link_totals(study: Study, load: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steady periodic cycle of the DC links, quasi-static and vectorised over candidates: ``load`` (C, n_bus,
    S) the drives' net DC power per link over one cycle [W], sampled every ``dt`` [s]. Returns per candidate
    the cycle's grid import - export [J], its peak summed supply current [A] and its chopper energy [J].

    Per link: an ideal supply takes and returns everything; a diode supply draws only what the capacitor, charged
    by braking up to the chopper threshold, does not cover (the rest of the braking burns in the chopper); a
    regenerative supply returns braking at its efficiency up to its power limit. The cycle is run twice from an
    empty capacitor and the second counted, so energy stored at the cycle's end is carried, not credited."""
    C, n_bus, S = load.shape
    energy, chopper = np.zeros(C), np.zeros(C)
    current = np.zeros((C, S))
    for b, bus in enumerate(study.buses):
        demand = load[:, b, :] + bus.supply.standby_power_w
        s = bus.supply
        v0 = s.nominal_voltage_v
        if s.type == "ideal":
            energy += demand.sum(axis=1) * dt
            current += demand / v0
            continue
        if s.type == "regenerative":
            drawn, fed = np.clip(demand, 0, None), np.clip(-demand, 0, None)
            energy += (np.minimum(drawn, s.max_power_w) / s.efficiency
                       - np.minimum(fed, s.max_power_w) * s.efficiency).sum(axis=1) * dt
            chopper += np.clip(fed - s.max_power_w, 0, None).sum(axis=1) * dt
            current += (np.minimum(drawn, s.max_power_w) - np.minimum(fed, s.max_power_w)) / v0
            continue
        top = bus.chopper.on_voltage_v if bus.chopper else s.overvoltage_v
        capacity = 0.5 * bus.capacitance_f * max(top ** 2 - v0 ** 2, 0.0)
        grid_j, chopper_j, i_s, _ = _diode_link(demand, capacity, v0, RECTIFIER_FACTOR * s.mains_voltage_v, dt, laps=2)
        energy += grid_j
        chopper += chopper_j
        current += i_s
    return energy, np.abs(current).max(axis=1), chopper


def _diode_link(demand: np.ndarray, capacity_j: float, v0: float, emf: float, dt: float, laps: int):
    """A diode-supplied link, quasi-static, over ``laps`` repetitions of the load ``demand`` (C, S) [W] from an
    empty capacitor: braking charges the capacitor up to ``capacity_j`` (beyond it the chopper burns it),
    motoring draws on the capacitor first, then on the rectifier. Returns the last lap's grid energy
    (the rectified mains emf behind the diode drops: emf * i_s) [J], chopper energy [J], supply current
    (C, S) [A], and the energy stored at its end [J].

    The stored energy follows x_k+1 = min(max(x_k - e_k, 0), capacity) with e_k the step's demand [J]. Without
    the ceiling this is Lindley's recursion, x_k = S_k - min(0, min_j<=k S_j) with S_k = -sum_i<k e_i, which
    numpy evaluates in two cumulative passes; candidates whose store never reaches the ceiling take that, the
    others the step-by-step recursion."""
    C, S = demand.shape
    e = np.tile(demand, (1, laps)) * dt                                     # (C, laps * S)
    S_k = np.concatenate([np.zeros((C, 1)), -np.cumsum(e, axis=1)], axis=1)
    stored = S_k - np.minimum(np.minimum.accumulate(S_k, axis=1), 0.0)      # (C, laps * S + 1)
    chopper = np.zeros(C)
    full = np.nonzero(stored.max(axis=1) > capacity_j)[0]
    for c in full:                                                          # the ceiling binds: step by step
        x = 0.0
        for k in range(laps * S):
            x = max(x - e[c, k], 0.0)
            if x > capacity_j:
                if k >= (laps - 1) * S:
                    chopper[c] += x - capacity_j
                x = capacity_j
            stored[c, k + 1] = x
    last = slice((laps - 1) * S, laps * S)
    drawn = np.clip(e[:, last] - stored[:, last], 0.0, None)              # what the capacitor does not cover [J]
    current = drawn / dt / v0
    return emf * current.sum(axis=1) * dt, chopper, current, stored[:, -1]
