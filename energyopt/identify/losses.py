"""The loss chain from a log's DC side: each link's measured power U I_s against what its drives draw, linear in
the loss factors identified (docs/identify.md).

A link's DC balance over a window of the log (sim/closed_loop.py's bus, read the other way):

    integral U I_s dt = sum_k E_k + (C/2) (U_end^2 - U_start^2) + E_supply standby        (+ the chopper's, when on)

with E_k the DC energy of drive k over the window. E_k is the study's own, computed by the online twin
(energyopt.online.Twin, tracking) fed the log's measured positions as its setpoints: the twin's drives move as
the machine's did, current loop and PWM averages included, so its losses are those of the currents inside each
frame, which a log's samples (one per frame) cannot give: sampled at a frame's end, the current's square is 14 %
below its mean over the frame on the reference study's A2 (a drive interpolating per bus cycle accelerates in
bursts inside it). Identified:

- per axis the copper factor, on the winding's copper loss 3 R i^2 (the twin's copper loss): the motor's
  resistance as the machine has it (a winding at 120 degC has about 1.4 times its resistance at 20 degC);
- per link its standby, its drives' and its supply's together [W].

A factor 1 and the study's standby are the study. The rest of E_k is known: the mechanical work, the motor's
iron and friction losses (which the current shows: ``--what friction``), the magnetic energy, and the power
stage's conduction and switching losses (its data sheet's: with the copper loss they rise together with the
current, and a log of one motion cannot tell them apart: on the reference study fitting both gave factors 0.0
to 2.1 for a machine with 1.5 and 1, condition number 45, though its energy within 0.4 %). The capacitor's
charging is known from the link's voltage. Windows are WINDOW_S long; a
window where a chopper could be on (U above its off threshold) is left out. The factors are non-negative least
squares (scipy.optimize.nnls) on unit-scaled columns; their standard errors are those of ordinary least squares
on the columns off their bound, sigma^2 (X^T X)^-1, which treats the windows' residuals as independent (they are
not quite: a lower bound). Axes that always move together are told apart less well: the condition number says
how well.

``nonnegative_fit`` is also the fit of ``energyopt validate``'s measured case (voraus-AD), which has each
axis' electrical power and identifies the motor and power-stage chain from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from ..errors import InputError
from .logs import Log

#: the windows the DC balance is integrated over [s]
WINDOW_S = 0.02
#: the fewest windows a link's fit needs, per unknown
MIN_WINDOWS_PER_UNKNOWN = 5


@dataclass(frozen=True)
class LinearFit:
    """A non-negative linear least-squares fit: the coefficients by name, their standard errors, the rows,
    the rms residual and the condition number of the (unit-scaled) columns."""

    names: tuple[str, ...]
    values: np.ndarray
    standard_errors: np.ndarray
    rows: int
    rms_residual: float
    condition_number: float

    def value(self, name: str) -> float:
        """The fitted value of the parameter ``name``."""
        return float(self.values[self.names.index(name)])


def nonnegative_fit(X: np.ndarray, y: np.ndarray, names) -> LinearFit:
    """min ||X b - y|| subject to b >= 0, with standard errors (module docstring)."""
    X, y = np.asarray(X, dtype=float), np.asarray(y, dtype=float)
    scale = np.linalg.norm(X, axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    b_scaled, _ = nnls(X / scale, y)
    b = b_scaled / scale
    residual = y - X @ b
    rows, free = len(y), b > 0
    sigma2 = float(residual @ residual) / max(rows - int(free.sum()), 1)
    errors = np.zeros_like(b)
    if free.any():
        Xf = X[:, free] / scale[free]
        errors[free] = np.sqrt(np.diag(np.linalg.pinv(Xf.T @ Xf)) * sigma2) / scale[free]
    singular = np.linalg.svd(X / scale, compute_uv=False)
    cond = float(singular[0] / singular[-1]) if singular[-1] > 0 else math.inf
    return LinearFit(tuple(names), b, errors, rows, float(np.sqrt(np.mean(residual ** 2))), cond)


@dataclass(frozen=True)
class LinkBalance:
    """One link's DC balance over one log, per window: the measured energy (integral U I_s dt), the known part,
    and the energies of the identified parts (columns: per axis on the link its copper loss; then the window's
    length, for the standby) [J]; the study's factors (1 per axis, its standby [W])."""

    measured_j: np.ndarray
    known_j: np.ndarray
    columns_j: np.ndarray
    study: np.ndarray

    def predicted_j(self, factors: np.ndarray) -> float:
        """The link's predicted energy [J] with the loss ``factors``: the known part plus the factors' columns."""
        return float(np.sum(self.known_j) + np.sum(self.columns_j @ factors))


def twin_rows(study, log: Log) -> list[dict]:
    """The online twin of ``study`` (tracking) fed ``log``'s samples as frames, its measured positions as the
    setpoints (CSP): its rows, one per sample it took (a sample the twin refuses, e.g. implausible, has none)."""
    from ..online import CSP, Frame, Twin
    twin = Twin(study, mode="tracking", learn_frames=len(log.time_s) + 1)
    n, rows = len(study.axes), []
    toggle, nan = np.zeros(n, dtype=int), np.full((n, 3), math.nan)
    for k, t in enumerate(log.time_s):
        measured = np.column_stack([log.position_rad[k], log.velocity_rad_s[k], log.current_a[k]])
        bus = np.column_stack([log.voltage_v[k], log.supply_current_a[k]])
        rows += twin.advance(Frame(k, float(t), np.full(n, CSP), toggle,
                                   np.column_stack([log.position_rad[k], nan]), measured, bus))
    twin.finish()
    return rows


def link_balance(study, log: Log, link: int, rows: list[dict]) -> LinkBalance:
    """The DC balance of the study's ``link`` over ``log`` (module docstring), from the twin's ``rows``
    (twin_rows)."""
    bus = study.buses[link]
    members = [a for a in study.axis_names if a in bus.axes]
    index = np.array([r["sequence"] for r in rows])
    t, U, I = log.time_s[index], log.voltage_v[index, link], log.supply_current_a[index, link]
    drive = {key: np.array([[r[f"{a}.{key}"] for a in members] for r in rows])
             for key in ("energy_j", "copper_loss_j")}
    standby = sum(a.drivetrain.inverter.standby_power_w for a in study.axes if a.name in bus.axes)
    # the supply current is the mean over the interval up to its sample (docs/online.md), the voltage a sample
    measured = np.concatenate([[0.0], np.cumsum(I[1:] * 0.5 * (U[1:] + U[:-1]) * np.diff(t))])
    per = max(int(round(WINDOW_S / float(np.median(np.diff(t))))), 1)
    edges = np.arange(0, len(t), per)
    start, end = edges[:-1], edges[1:]
    dt = t[end] - t[start]
    # a window counts where it is measured, has every sample the twin took, and no chopper may be on
    keep = np.isfinite(measured[end] - measured[start]) & (index[end] - index[start] == end - start)
    if bus.chopper is not None:
        on = np.concatenate([[0], np.cumsum(U > bus.chopper.off_voltage_v)])
        keep &= on[end + 1] - on[start] == 0
    change = {key: value[end] - value[start] for key, value in drive.items()}
    known = np.sum(change["energy_j"] - change["copper_loss_j"], axis=1) - standby * dt \
        + 0.5 * bus.capacitance_f * (U[end] ** 2 - U[start] ** 2)
    columns = np.column_stack([change["copper_loss_j"], dt])
    study_factors = np.concatenate([np.ones(len(members)), [bus.supply.standby_power_w + standby]])
    return LinkBalance((measured[end] - measured[start])[keep], known[keep], columns[keep], study_factors)


@dataclass(frozen=True)
class LossFit:
    """Per link the fit (link_balance's columns: per axis its copper factor, then the standby [W]); per axis
    its copper factor and standard error; per link the standby identified and the study's [W]."""

    links: dict[str, LinearFit]
    copper_factor: dict[str, float]
    copper_factor_error: dict[str, float]
    standby_w: dict[str, float]
    study_standby_w: dict[str, float]


def fit_losses(study, logs: list[Log]) -> LossFit:
    """The loss factors of every link of ``study`` from ``logs`` (module docstring)."""
    links, axes, errors, standby, study_standby = {}, {}, {}, {}, {}
    rows_of = [twin_rows(study, log) for log in logs]
    for j, bus in enumerate(study.buses):
        members = [a for a in study.axis_names if a in bus.axes]
        balances = [link_balance(study, log, j, rows) for log, rows in zip(logs, rows_of)]
        X = np.vstack([b.columns_j for b in balances])
        y = np.concatenate([b.measured_j - b.known_j for b in balances])
        unknowns = X.shape[1]
        if len(y) < MIN_WINDOWS_PER_UNKNOWN * unknowns or not np.any(X[:, :-1]):
            raise InputError("logs", ", ".join(str(log.path) for log in logs),
                             f"has {len(y)} usable windows of {WINDOW_S * 1e3:g} ms on link {bus.name!r} for "
                             f"{unknowns} loss factors; allowed: at least {MIN_WINDOWS_PER_UNKNOWN * unknowns}, with "
                             "its voltage and supply current measured and its drives moving ({{what=losses}})")
        names = [f"{a}.copper_factor" for a in members] + [f"{bus.name}.standby_w"]
        result = nonnegative_fit(X, y, names)
        links[bus.name] = result
        for k, a in enumerate(members):
            axes[a], errors[a] = float(result.values[k]), float(result.standard_errors[k])
        standby[bus.name] = result.value(f"{bus.name}.standby_w")
        study_standby[bus.name] = float(balances[0].study[-1])
    return LossFit(links, axes, errors, standby, study_standby)


def link_energies(study, log: Log) -> dict[str, tuple[float, float]]:
    """Per link the (measured, predicted) DC energy over ``log`` [J], the windows of link_balance: the twin of
    ``study`` fed the log, its link's energy (its drives', its capacitor's charging and its standby)."""
    rows = twin_rows(study, log)
    out = {}
    for j, bus in enumerate(study.buses):
        b = link_balance(study, log, j, rows)
        out[bus.name] = (float(np.sum(b.measured_j)), b.predicted_j(b.study))
    return out
