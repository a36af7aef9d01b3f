"""The calibration of ``energyopt identify``: a study calibrated to a machine from its logs (docs/identify.md).

logs.py reads and checks the logs, model.py is the measurement equation (the drive train backwards, linear in
what is identified, pinocchio's joint torque regressor for the bodies), fit.py the base parameters and the
physically consistent fit (clarabel), losses.py the loss chain from the links' DC side. This module runs them
(the mechanics first: the loss chain is fitted on the study with the mechanics identified), judges the result
on held-out logs and writes the calibrated study.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ArgumentError, InputError
from ..study import Study, extended, portable_document, study_from_document
from .fit import Fit, fit
from .guard import HOLD_OUT_SHARE, Guard, identifiability, judge
from .logs import MIN_ROWS, Log
from .losses import LossFit, fit_losses, link_energies
from .model import (AxisTrain, Samples, body_of_frame, dynamic_parameters, predicted_current, pseudo_inertia,
                    samples, trains)

WHAT = ("friction", "payload", "inertia", "losses")
#: what the current (the measurement equation of model.py) identifies; "losses" needs the links' DC side
MECHANICAL = ("friction", "payload", "inertia")


def parse_what(text: str) -> tuple[str, ...]:
    """``what`` as the tuple of things to identify (a comma-separated text); ArgumentError naming the unknown."""
    parts = tuple(dict.fromkeys(p.strip() for p in str(text).split(",") if p.strip()))
    bad = [p for p in parts if p not in WHAT]
    if bad or not parts:
        raise ArgumentError("what", f"is {text!r}; allowed: a comma-separated choice of {', '.join(WHAT)}")
    return parts


@dataclass(frozen=True)
class AxisFigures:
    """Per axis of one log: rms of measured - predicted current [A] and the electrical energy [J] measured and
    predicted (motor terminal power k_t i w + 3 R i^2 over the log), and the standard error of the measured
    energy that the current's noise leaves [J]: k_t sigma dt sqrt(sum w^2) and 6 R sigma dt sqrt(sum i^2) in
    quadrature (sigma the white noise on the log's current, signals.py)."""

    rms_error_a: float
    measured_energy_j: float
    predicted_energy_j: float
    energy_standard_error_j: float = 0.0

    @property
    def energy_error_percent(self) -> float:
        """The predicted energy's error against the measured one [%] (0 when nothing was measured)."""
        return 100.0 * (self.predicted_energy_j - self.measured_energy_j) / abs(self.measured_energy_j) \
            if self.measured_energy_j else 0.0


@dataclass
class Identification:
    """The identified parameters and how well the study before and after predicts each log."""

    study: Study
    what: tuple[str, ...]
    #: the mechanical fit; None when only the losses are identified
    fit: Fit | None
    bodies: list[int]
    logs: list[str]
    hold_out: list[str]
    before: dict[str, dict[str, AxisFigures]]
    after: dict[str, dict[str, AxisFigures]]
    payload: dict[str, Any] | None
    series: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    #: the loss chain (losses.py), and per log and link its DC energy: (measured, before, after) [J]
    losses: LossFit | None = None
    link_energies: dict[str, dict[str, tuple[float, float, float]]] = field(default_factory=dict)
    #: the calibration against the study on the held-out logs, and what the logs could not tell (guard.py)
    guard: Guard | None = None
    identifiability: list[dict[str, Any]] = field(default_factory=list)
    #: per log the filter's choices (signals.py) and the samples left out (uncertain sign) per axis
    signals: dict[str, dict[str, Any]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The content of identification.json: what was fitted, its statistics and the residuals before and after."""
        out: dict[str, Any] = {
            "study": self.study.name, "what": list(self.what), "logs": list(self.logs), "hold_out": list(self.hold_out),
            "signals": self.signals, "identifiability": self.identifiability,
            "guard": self.guard.to_dict() if self.guard is not None else None}
        if self.fit is not None:
            out.update(self._mechanics_dict())
        out["residuals"] = {}
        for tag, table in (("before", self.before), ("after", self.after)):
            out["residuals"][tag] = {log: {a: {"rms_error_a": v.rms_error_a, "measured_energy_j": v.measured_energy_j,
                                               "measured_energy_standard_error_j": v.energy_standard_error_j,
                                               "predicted_energy_j": v.predicted_energy_j,
                                               "energy_error_percent": v.energy_error_percent}
                                           for a, v in axes_.items()} for log, axes_ in table.items()}
        if self.losses is not None:
            out["losses"] = _losses_dict(self.study, self.losses)
            out["link_energies"] = {log: {link: {"measured_j": m, "before_j": b, "after_j": a,
                                                 "before_error_percent": 100.0 * (b - m) / abs(m) if m else 0.0,
                                                 "after_error_percent": 100.0 * (a - m) / abs(m) if m else 0.0}
                                          for link, (m, b, a) in links.items()}
                                    for log, links in self.link_energies.items()}
        return out

    @property
    def mechanics(self) -> Fit:
        """The mechanical fit (ArgumentError where only the losses were identified)."""
        if self.fit is None:
            raise ArgumentError("what", f"is {','.join(self.what)!r}: no mechanical fit; allowed: friction, payload or "
                                "inertia among it")
        return self.fit

    def _mechanics_dict(self) -> dict[str, Any]:
        f, names = self.mechanics, self.study.axis_names
        axes = trains(self.study)
        model = self.study.mechanics.model
        out = {"rows": f.rows,
               "condition_number": f.condition_number,
               "base_parameters": [{"name": n, "value": float(v), "standard_error": float(e)}
                                   for n, v, e in zip(f.base_names, f.base_values, f.base_std)],
               "friction": {a: {"coulomb_nm": float(f.coulomb[k]), "viscous_nm_s_per_rad": float(f.viscous[k]),
                                "study_coulomb_nm": axes[k].coulomb_total_nm,
                                "study_viscous_nm_s_per_rad": axes[k].viscous_total_nm_s}
                            for k, a in enumerate(names)} if "friction" in self.what else None,
               "payload": self.payload,
               "sampling_inertia_kg_m2": {a: float(f.sampling_inertia[k]) for k, a in enumerate(names)},
               "current_offset_a": {a: {"value": float(f.current_offset_a[k]),
                                        "standard_error": _finite(f.current_offset_std_a[k])}
                                    for k, a in enumerate(names)},
               "samples_uncertain_sign": {a: f.uncertain_samples[k] for k, a in enumerate(names)},
               "bodies": {model.names[b + 1]: {"dynamic_parameters": [float(x) for x in f.pi[10 * b:10 * b + 10]],
                                               "unconstrained_dynamic_parameters":
                                                   [float(x) for x in f.unconstrained_pi[10 * b:10 * b + 10]],
                                               "unconstrained_min_pseudo_inertia_eigenvalue": float(np.min(
                                                   np.linalg.eigvalsh(pseudo_inertia(f.unconstrained_pi[10 * b:10 * b + 10]))))}
                          for b in self.bodies},
               "units": {"coulomb_nm": "N m (joint side, motor and gear together)",
                         "viscous_nm_s_per_rad": "N m s/rad", "rms_error_a": "A", "current_offset_a": "A",
                         "energy_j": "J", "dynamic_parameters": "kg, kg m, kg m^2 (pinocchio order)"}}
        return out


def _finite(x) -> float | None:
    return float(x) if np.isfinite(x) else None


def _losses_dict(study: Study, fit: LossFit) -> dict[str, Any]:
    return {"copper_factor": fit.copper_factor, "copper_factor_standard_error": fit.copper_factor_error,
            "resistance_line_to_line_ohm": {a.name: fit.copper_factor[a.name]
                                            * a.drivetrain.motor.resistance_line_to_line_ohm for a in study.axes},
            "study_resistance_line_to_line_ohm": {a.name: a.drivetrain.motor.resistance_line_to_line_ohm
                                                  for a in study.axes},
            "standby_w": fit.standby_w, "study_standby_w": fit.study_standby_w,
            "standby_standard_error_w": {b: float(f.standard_errors[-1]) for b, f in fit.links.items()},
            "windows": {b: f.rows for b, f in fit.links.items()},
            "condition_number": {b: f.condition_number for b, f in fit.links.items()},
            "rms_window_residual_j": {b: f.rms_residual for b, f in fit.links.items()}}


def _figures(study: Study, s: Samples, axes: list[AxisTrain], predicted: np.ndarray, step_s: float) -> dict[str, AxisFigures]:
    out = {}
    for k, a in enumerate(study.axes):
        R = a.drivetrain.motor.phase_resistance_ohm
        w = axes[k].gear_ratio * s.qd[:, k]
        sigma = float(s.signals.current_noise_a[k]) if s.signals is not None else 0.0

        def energy(i):
            return float(np.sum(axes[k].torque_constant * i * w + 3.0 * R * i * i) * step_s)
        error = sigma * step_s * float(np.hypot(axes[k].torque_constant * np.linalg.norm(w),
                                                6.0 * R * np.linalg.norm(s.current[:, k])))
        out[a.name] = AxisFigures(float(np.sqrt(np.mean((s.current[:, k] - predicted[:, k]) ** 2))),
                                  energy(s.current[:, k]), energy(predicted[:, k]), error)
    return out


def held_out(logs: Sequence[Log], hold_out: Sequence[Log]) -> tuple[list[Log], list[Log]]:
    """The logs to fit and to judge on: ``hold_out`` where given, else each log's last HOLD_OUT_SHARE held out
    (a log too short to lose a share is fitted whole)."""
    if hold_out:
        return list(logs), list(hold_out)
    fitted, held = [], []
    for log in logs:
        rows = len(log.time_s)
        cut = int(round(rows * (1.0 - HOLD_OUT_SHARE)))
        if rows - cut < 2 * MIN_ROWS or cut < 2 * MIN_ROWS:
            fitted.append(log)
            continue
        fitted.append(log.rows(0, cut, f"first {100 - 100 * HOLD_OUT_SHARE:.0f} %"))
        held.append(log.rows(cut, rows, f"last {100 * HOLD_OUT_SHARE:.0f} %, held out"))
    return fitted, held


def _bodies(study: Study, what: tuple[str, ...]) -> list[int]:
    """The bodies whose parameters are identified: all with ``inertia``, the payload's with ``payload``."""
    if "inertia" in what:
        return list(range(study.mechanics.model.njoints - 1))
    if "payload" in what:
        frame = _payload_frame(study)
        if frame is None:
            raise InputError(str(study.path), "robot.payload", "{{what=payload}} needs the study's payload frame; "
                             "allowed: a [robot.payload] table with its frame (mass_kg may be 0)")
        return [body_of_frame(study, frame)]
    return []


def identify(study: Study, logs: Sequence[Log], hold_out: Sequence[Log] = (),
             what: tuple[str, ...] = ("friction", "payload")) -> Identification:
    """Identify ``what`` of ``study`` from ``logs``; judge on ``hold_out`` (without: the last part of each log,
    kept out of the fit) and say what the logs could not tell (guard.py)."""
    axes, pi0, payload_frame = trains(study), dynamic_parameters(study), _payload_frame(study)
    bodies = _bodies(study, what)
    logs, hold_out = held_out(logs, hold_out)
    fitted = [samples(study, log) for log in logs]
    mechanical = any(w in MECHANICAL for w in what)
    result = fit(fitted, axes, pi0, bodies, "friction" in what) if mechanical else None
    before, after, series, signals = {}, {}, {}, {}
    coulomb0 = np.array([a.coulomb_total_nm for a in axes])
    viscous0 = np.array([a.viscous_total_nm_s for a in axes])
    offset = result.current_offset_a if result is not None else np.zeros(len(axes))
    # the held-out logs judged on the velocity from their positions, whatever the fit used (the guard's judge)
    judged = [(log, samples(study, replace(log, velocity_source="positions"))) for log in hold_out]
    for log, s in [(log, s) for log, s in zip(logs, fitted)] + judged:
        key, s = log.name, s.corrected(offset)      # the sensor's offset is the measurement's, not the model's
        p0 = predicted_current(s, axes, pi0, coulomb0, viscous0)
        p1 = predicted_current(s, axes, result.pi, result.coulomb, result.viscous, result.sampling_inertia) \
            if result is not None else p0
        before[key] = _figures(study, s, axes, p0, log.step_s)
        after[key] = _figures(study, s, axes, p1, log.step_s)
        series[key] = {"time_s": s.time_s, "measured": s.current, "before": p0, "after": p1}
        signals[key] = _signals_dict(study, s)
    payload_info = None
    if bodies and payload_frame is not None and "payload" in what and result is not None:
        payload_info = _payload(study, payload_frame, result, pi0)
    ident = Identification(study, tuple(what), result, bodies, [l.name for l in logs], [l.name for l in hold_out],
                           before, after, payload_info, series, signals=signals,
                           identifiability=identifiability(study, result, tuple(what)))
    if "losses" in what:
        _identify_losses(ident, logs, hold_out)
    ident.guard = judge([l.name for l in hold_out], before, after, ident.link_energies)
    return ident


def _signals_dict(study: Study, s: Samples) -> dict[str, Any]:
    g = s.signals
    if g is None:
        return {}
    return {"cutoff_hz": g.cutoff_hz, "velocity_source": g.velocity_source,
            "velocity_noise_rad_s": {a: float(v) for a, v in zip(study.axis_names, g.velocity_noise_rad_s)},
            "sign_band_rad_s": {a: float(v) for a, v in zip(study.axis_names, g.sign_band_rad_s)},
            "samples_uncertain_sign": {a: int(np.sum(~s.certain[:, k])) for k, a in enumerate(study.axis_names)},
            "edge_samples": g.edge}


def _identify_losses(ident: Identification, logs: list[Log], hold_out: list[Log]) -> None:
    """The loss chain (losses.py) on the study with its mechanics identified (applied in memory), and every log's
    link energies before and after: the twin of the study, of the calibrated study."""
    mechanics = calibrated_study(ident)
    ident.losses = fit_losses(mechanics, logs)
    calibrated = calibrated_study(ident)
    for log in list(logs) + list(hold_out):
        old, new = link_energies(ident.study, log), link_energies(calibrated, log)
        ident.link_energies[log.name] = {b: (old[b][0], old[b][1], new[b][1]) for b in old}


def calibrated_study(ident: Identification) -> Study:
    """The calibrated study (calibrated_document: the study it extends with its identified tables), validated in
    memory as a file of it would be."""
    document = extended(portable_document(ident.study), calibrated_document(ident, force=True))
    return study_from_document(document, ident.study.path.with_name("<calibrated>"))


def _payload_frame(study: Study) -> str | None:
    robot = study.document.get("robot", {})
    payload = robot.get("payload")
    return payload.get("frame") if isinstance(payload, dict) else None


def _payload(study: Study, frame: str, result: Fit, pi0: np.ndarray) -> dict[str, Any]:
    """The payload after identification: mass and centre of mass (exact: the body's change of mass and first
    moment), in the payload frame."""
    model = study.mechanics.model
    body = body_of_frame(study, frame)
    delta = result.pi[10 * body:10 * body + 10] - pi0[10 * body:10 * body + 10]
    placement = model.frames[model.getFrameId(frame)].placement
    old = study.document["robot"]["payload"]
    m0 = float(old.get("mass_kg", 0.0))
    c0 = np.array(old.get("center_of_mass_m", [0.0, 0.0, 0.0]), dtype=float)
    # first moments in the body frame: m c_body = m0 (p + R c0) + delta_h
    h_body = m0 * (placement.translation + placement.rotation @ c0) + delta[1:4]
    mass = m0 + float(delta[0])
    if not mass > 0 or not math.isfinite(mass):
        raise InputError(str(study.path), "robot.payload.mass_kg", f"identified as {mass:.4g} kg; allowed: a positive "
                         "mass (the log shows no payload: identify without payload)")
    com_frame = placement.rotation.T @ (h_body / mass - placement.translation)
    return {"frame": frame, "mass_kg": mass, "center_of_mass_m": [float(x) for x in com_frame],
            "study_mass_kg": m0, "study_center_of_mass_m": [float(x) for x in c0], "body": model.names[body + 1]}


def calibrated_document(ident: Identification, force: bool = False) -> dict[str, Any]:
    """``calibrated_study.toml``: ``extends`` the study and writes the tables that hold an identified field (the
    robot's, with the payload's mass and centre of mass and ``inertia_corrections``; the axes', with the
    friction as motor and gearbox overrides, split in the study's proportions, and the motor's resistance; the
    links', with the supply's standby). ArgumentError where the guard found the calibration predicting the
    held-out logs worse than the study (guard.py), unless ``force``."""
    import pinocchio as pin
    if not force and ident.guard is not None and ident.guard.worse:
        raise ArgumentError("hold_out", ident.guard.message())
    study = ident.study
    doc = portable_document(study)
    out: dict[str, Any] = {"extends": str(Path(study.path).resolve()),
                           "study": {**doc.get("study", {}), "name": f"{study.name}_calibrated"}}
    if "friction" in ident.what or ident.losses is not None:
        out["axes"] = _axes_document(ident, doc)
    if ident.losses is not None:
        _write_standby(out, doc, study, ident.losses)
    if ident.bodies:
        robot = copy.deepcopy(doc["robot"])
        pi0 = dynamic_parameters(study)
        model = study.mechanics.model
        corrections = {}
        for b in ident.bodies:
            delta = ident.mechanics.pi[10 * b:10 * b + 10] - pi0[10 * b:10 * b + 10]
            corrections[model.names[b + 1]] = delta
        if ident.payload is not None:
            # the payload's mass and centre of mass written as its own; the body keeps the rest of the change
            p = ident.payload
            old = robot["payload"]
            new_payload = dict(old, mass_kg=p["mass_kg"], center_of_mass_m=p["center_of_mass_m"])
            frame = model.frames[model.getFrameId(p["frame"])].placement
            inertia = np.diag(np.array(old.get("inertia_kg_m2", [0.0, 0.0, 0.0]), dtype=float))
            before = frame.act(pin.Inertia(float(old.get("mass_kg", 0.0)),
                                           np.array(old.get("center_of_mass_m", [0.0] * 3), dtype=float), inertia))
            after = frame.act(pin.Inertia(p["mass_kg"], np.array(p["center_of_mass_m"]), inertia))
            corrections[p["body"]] = corrections[p["body"]] - (after.toDynamicParameters()
                                                               - before.toDynamicParameters())
            robot["payload"] = new_payload
        robot["inertia_corrections"] = {joint: [float(x) for x in change] for joint, change in corrections.items()
                                        if np.max(np.abs(change)) > 1e-12}
        if not robot["inertia_corrections"]:
            del robot["inertia_corrections"]
        out["robot"] = robot
    return out


def _axes_document(ident: Identification, doc: dict[str, Any]) -> dict[str, Any]:
    """The study's axes tables with the identified friction (motor and gearbox overrides, split in the study's
    proportions) and the motor's resistance (the copper factor times the study's)."""
    study = ident.study
    axes_doc = copy.deepcopy(doc["axes"])
    for k, (axis, train) in enumerate(zip(study.axes, trains(study))):
        table = axes_doc[axis.name]
        motor = table.setdefault("motor_overrides", {})
        if ident.losses is not None:
            motor["resistance_line_to_line_ohm"] = float(ident.losses.copper_factor[axis.name]
                                                         * axis.drivetrain.motor.resistance_line_to_line_ohm)
        if "friction" not in ident.what:
            continue
        gear, f = table.setdefault("gearbox_overrides", {}), ident.mechanics
        for total, study_total, key, m_value, g_value in (
                (f.coulomb[k], train.coulomb_total_nm, "coulomb_friction_nm", train.motor_coulomb_nm,
                 train.joint_coulomb_nm),
                (f.viscous[k], train.viscous_total_nm_s, "viscous_friction_nm_s_per_rad", train.motor_viscous_nm_s,
                 train.joint_viscous_nm_s)):
            scale = total / study_total if study_total > 0 else None
            motor[key] = float(m_value * scale) if scale is not None else float(m_value)
            gear[key] = float(g_value * scale) if scale is not None else float(total)
    return axes_doc


def _write_standby(out: dict[str, Any], doc: dict[str, Any], study: Study, losses: LossFit) -> None:
    """Each link's identified standby written as its supply's (``supply_overrides``): the link's less its
    drives' own (their power stages' standby, as their data files have it), at least 0."""
    tables = copy.deepcopy(doc["buses"]) if "buses" in doc else None
    for bus in study.buses:
        drives = sum(a.drivetrain.inverter.standby_power_w for a in study.axes if a.name in bus.axes)
        value = max(losses.standby_w[bus.name] - drives, 0.0)
        if tables is not None:
            tables[bus.name].setdefault("supply_overrides", {})["standby_power_w"] = value
        else:
            table = out.setdefault("bus", copy.deepcopy(doc.get("bus", {"supply": "ideal_540v"})))   # (the default)
            table.setdefault("supply_overrides", {})["standby_power_w"] = value
    if tables is not None:
        out["buses"] = tables
