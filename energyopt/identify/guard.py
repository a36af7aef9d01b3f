"""What a calibration can claim: which parameters the logs could not tell apart (stated, never guessed), and
the guard: the calibrated study against the uncalibrated one on logs the fit did not see.

- **Identifiability**: per axis whether its Coulomb and viscous friction were separable (fit.py keeps the
  study's split where not, with one factor on both); per axis the current offset's standard error where it
  exceeds OFFSET_NOTE_SHARE of the motor's continuous current (the log's poses vary too little to tell a
  constant current from gravity); with the loss chain, that the copper factor and the power stage's losses
  are not separated (losses.py keeps the power stage's data-sheet values). Each statement points at
  ``--design-excitation``.
- **The guard**: on every held-out log (the ``hold_out`` logs, or the last HOLD_OUT_SHARE of each fitted log
  when none is given), per axis the electrical energy's error and the rms current error before and after;
  per link the DC energy's error where the loss chain was identified. The calibration is *worse* where an
  energy error grows by more than ENERGY_MARGIN_PERCENT (percentage points), or by more than NOISE_SIGMAS
  standard errors of the measured energy where that is larger (the log's current noise: a held-out log cannot
  resolve a change smaller than that), or an rms current error grows by more than RMS_MARGIN of itself. The
  held-out logs are judged on the velocity from their positions, whatever the fit used. ``energyopt identify``
  then writes nothing unless ``--force`` (calibrated_document raises unless ``force``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

#: the share of each fitted log held out when no hold-out log is given (its last rows)
HOLD_OUT_SHARE = 0.25
#: how much larger a held-out energy error may be after calibration [percentage points]
ENERGY_MARGIN_PERCENT = 0.1
#: the measured energy's standard errors (the current's noise) within which a change is not resolved
NOISE_SIGMAS = 2.0
#: how much larger a held-out rms current error may be after calibration (share of the error before)
RMS_MARGIN = 0.02
#: a current offset whose standard error exceeds this share of the motor's continuous current is stated
OFFSET_NOTE_SHARE = 0.001
ADVICE = "record a designed excitation (energyopt identify --design-excitation) and fit on its log"


@dataclass(frozen=True)
class GuardRow:
    """One held-out log and axis (or link): the errors before and after calibration, the growth allowed
    (``margin``, in the quantity's unit); ``worse`` when the calibration predicts it worse (module docstring)."""

    log: str
    name: str
    quantity: str
    before: float
    after: float
    margin: float
    worse: bool


@dataclass(frozen=True)
class Guard:
    """The guard's figures (module docstring); ``judged``: there was held-out data to judge on."""

    rows: tuple[GuardRow, ...]
    judged: bool

    @property
    def worse(self) -> bool:
        """The calibration predicts some held-out log worse than the uncalibrated study."""
        return any(r.worse for r in self.rows)

    def message(self) -> str:
        """The comparison of every row where the calibration predicts worse, in one sentence."""
        cells = [f"{r.name} on {r.log}: {r.quantity} {r.before:+.3g} before, {r.after:+.3g} after "
                 f"(growth allowed {r.margin:.2g})"
                 for r in self.rows if r.worse]
        return ("the calibrated study predicts the held-out logs worse than the study as written (" + "; ".join(cells)
                + f"); nothing written; {ADVICE}, or pass {{{{force}}}} to write it anyway")

    def to_dict(self) -> dict[str, Any]:
        """The guard's figures for identification.json."""
        return {"judged": self.judged, "worse": self.worse,
                "margins": {"energy_percentage_points": ENERGY_MARGIN_PERCENT, "noise_sigmas": NOISE_SIGMAS,
                            "rms_share": RMS_MARGIN},
                "rows": [{"log": r.log, "name": r.name, "quantity": r.quantity, "before": r.before, "after": r.after,
                          "margin": r.margin, "worse": r.worse} for r in self.rows]}


def judge(held: list[str], before: dict, after: dict, links: dict) -> Guard:
    """The guard over the held-out logs ``held`` (their keys in ``before``/``after``: per axis AxisFigures;
    ``links``: per log and link (measured, before, after) DC energies [J], where identified)."""
    rows = []
    for log in held:
        for axis, b in before[log].items():
            a = after[log][axis]
            noise = 100.0 * NOISE_SIGMAS * b.energy_standard_error_j / abs(b.measured_energy_j) \
                if b.measured_energy_j else 0.0
            margin = max(ENERGY_MARGIN_PERCENT, noise)
            rows.append(GuardRow(log, axis, "energy error %", b.energy_error_percent, a.energy_error_percent, margin,
                                 abs(a.energy_error_percent) > abs(b.energy_error_percent) + margin))
            rows.append(GuardRow(log, axis, "rms current error A", b.rms_error_a, a.rms_error_a,
                                 RMS_MARGIN * b.rms_error_a, a.rms_error_a > b.rms_error_a * (1.0 + RMS_MARGIN)))
        for link, (measured, old, new) in links.get(log, {}).items():
            e0, e1 = (100.0 * (x - measured) / abs(measured) if measured else 0.0 for x in (old, new))
            rows.append(GuardRow(log, link, "DC energy error %", e0, e1, ENERGY_MARGIN_PERCENT,
                                 abs(e1) > abs(e0) + ENERGY_MARGIN_PERCENT))
    return Guard(tuple(rows), bool(held))


def identifiability(study, fit, what: tuple[str, ...]) -> list[dict[str, Any]]:
    """The statements of the module docstring, one dict each: the parameters, whether the logs separated or
    determined them, what was kept, and the advice."""
    out: list[dict[str, Any]] = []
    names = study.axis_names
    if fit is not None and "friction" in what:
        for k, axis in enumerate(names):
            kept = fit.friction_split_kept[k]
            out.append({"parameters": [f"{axis}.coulomb_friction", f"{axis}.viscous_friction"],
                        "separable": not kept, "correlation": _number(fit.friction_correlation[k]),
                        **({"kept": "the study's split of the two, one factor on both fitted", "advice": ADVICE}
                           if kept else {})})
    if fit is not None:
        for k, a in enumerate(study.axes):
            rated = a.drivetrain.motor.continuous_torque_nm / a.drivetrain.motor.torque_constant_nm_per_a
            error = _number(fit.current_offset_std_a[k])
            poorly = error is None or error > OFFSET_NOTE_SHARE * rated
            out.append({"parameters": [f"{a.name}.current_offset", "the bodies' gravity"], "separable": not poorly,
                        "standard_error_a": error, **({"advice": ADVICE} if poorly else {})})
    if "losses" in what:
        out.append({"parameters": ["copper factor", "power stage losses"], "separable": False,
                    "kept": "the power stage's data-sheet losses", "advice": ADVICE})
    return out


def _number(x) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None
