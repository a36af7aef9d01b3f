"""``energyopt identify STUDY --design-excitation``: a study of moves that makes the chosen parameters
identifiable, for the user to run on the machine and record.

The decision: MOVES positioning moves, each a target per axis inside the joint range (less MARGIN of it) and a
speed share of the axes' limits (the study's v, a, j times k, k^2, k^3, k from MIN_SPEED_SHARE to 1: several
speeds separate Coulomb from viscous friction). The motion of a candidate is the drive's own jerk-limited profile
of each move (ruckig, synchronised, rest to rest), sampled every SAMPLE_S; its regressor is fit.py's (the bodies'
columns, friction, the sampling's apparent inertia) on it. The objective: the condition number of the regressor's
base columns, each scaled to unit norm — the base columns those of a pooled rich motion (every candidate of the
first round together), so that a candidate is not rewarded for hiding a parameter. Search: seeded random
candidates, then rounds of random perturbations of the best (a target or a speed at a time), deterministic for a
seed. The written study is the study with these moves as its move list (dwell DWELL_S after each).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.linalg import qr

from ..errors import InputError
from ..model.losses import FRICTION_SMOOTHING_RAD_S
from ..study import Study, portable_document
from .fit import BASE_TOLERANCE, regressor_columns
from .model import Samples, body_of_frame, trains

MOVES = 6
MARGIN = 0.05
MIN_SPEED_SHARE = 0.3
SAMPLE_S = 0.02
DWELL_S = 0.2
CANDIDATES = 300
ROUNDS = 300


@dataclass(frozen=True)
class Excitation:
    """The designed moves (targets (MOVES, n) [rad], speed shares (MOVES,)), their condition number and the
    study's own motion's, and the study document that runs them."""

    targets: np.ndarray
    speeds: np.ndarray
    condition_number: float
    study_condition_number: float
    base_columns: int
    document: dict[str, Any]


def _bodies(study: Study, what: tuple[str, ...]) -> list[int]:
    if "inertia" in what:
        return list(range(study.mechanics.model.njoints - 1))
    frame = study.document.get("robot", {}).get("payload", {}).get("frame") if "payload" in what else None
    return [body_of_frame(study, frame)] if frame else []


def _motion(study: Study, targets: np.ndarray, limits: list[tuple[np.ndarray, np.ndarray, np.ndarray]]):
    """q, qd, qdd (T, n) of the moves from the study's start (each with its v, a, j limits), every SAMPLE_S."""
    from ..optimisers.trajectory_problem import ruckig_rest_to_rest
    q = np.array([a.initial_position for a in study.axes])
    rows = []
    for target, (v, acc, jerk) in zip(targets, limits):
        profile = ruckig_rest_to_rest(q, target, v, acc, jerk)
        for t in np.arange(0.0, profile.duration, SAMPLE_S):
            rows.append(profile.at_time(t))
        rows += [profile.at_time(profile.duration)] * int(DWELL_S / SAMPLE_S)
        q = np.asarray(target, dtype=float)
    return tuple(np.array([r[j] for r in rows]) for j in range(3))


def _scaled(study: Study, speeds) -> list:
    v, a, j = (np.array([getattr(x, name) for x in study.axes]) for name in ("max_velocity", "max_acceleration",
                                                                            "max_jerk"))
    return [(v * k, a * k ** 2, j * k ** 3) for k in speeds]


def _with_return(study: Study, targets: np.ndarray, speeds: np.ndarray):
    """The designed moves and the move back to the start (at full speed), as _motion takes them."""
    home = np.array([a.initial_position for a in study.axes])
    return np.vstack([targets, home]), _scaled(study, list(speeds) + [1.0])


def _samples(study: Study, q, qd, qdd) -> Samples:
    mech = study.mechanics
    model, data = mech.model, mech.model.createData()
    reg = np.array([pin.computeJointTorqueRegressor(model, data, mech.model_coordinates(a), b, c)
                    for a, b, c in zip(q, qd, qdd)])
    ratio = np.array([t.gear_ratio for t in trains(study)])
    sign = np.sign(ratio) * np.tanh(ratio * qd / FRICTION_SMOOTHING_RAD_S)
    return Samples(q, qd, qdd, np.zeros_like(q), sign, reg, np.zeros_like(q), np.ones(q.shape, dtype=bool), None,
                   np.arange(len(q)) * SAMPLE_S)


def _condition(W: np.ndarray, base: np.ndarray) -> float:
    Wb = W[:, base]
    norms = np.linalg.norm(Wb, axis=0)
    if np.any(norms <= 0):
        return float("inf")
    return float(np.linalg.cond(Wb / norms))


def design_excitation(study: Study, what: tuple[str, ...], seed: int = 0, candidates: int = CANDIDATES,
                      rounds: int = ROUNDS) -> Excitation:
    """The moves of least condition number (module docstring): ``candidates`` random ones, then ``rounds``
    perturbations of the best."""
    if study.sequences or study.simulation.cycle_time_s is not None:
        raise InputError(str(study.path), "sequences", "{{design_excitation}} writes a move list for one robot; this "
                         "study is a cell or periodic; allowed: a study with one [[moves]] list")
    bodies, friction = _bodies(study, what), "friction" in what
    n = len(study.axes)
    lo, hi = study.mechanics.lower_limits, study.mechanics.upper_limits
    span = np.where(np.isfinite(hi - lo), hi - lo, 2.0 * np.pi)
    lo = np.where(np.isfinite(lo), lo + MARGIN * span, -np.pi)
    hi = np.where(np.isfinite(hi), hi - MARGIN * span, np.pi)
    rng = np.random.default_rng(seed)

    def regressor(targets, speeds) -> np.ndarray:
        return regressor_columns([_samples(study, *_motion(study, *_with_return(study, targets, speeds)))], bodies,
                                 friction, n)[0]

    pool = [(lo + (hi - lo) * rng.random((MOVES, n)), MIN_SPEED_SHARE + (1 - MIN_SPEED_SHARE) * rng.random(MOVES))
            for _ in range(candidates)]
    matrices = [regressor(t, k) for t, k in pool]
    rich = np.vstack(matrices)
    scale = np.linalg.norm(rich, axis=0)
    _, R, piv = qr(rich / np.where(scale > 0, scale, 1.0), mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    base = np.sort(piv[:int(np.sum(d > BASE_TOLERANCE * d[0]))])
    scores = [_condition(W, base) for W in matrices]
    best = int(np.argmin(scores))
    targets, speeds, value = pool[best][0].copy(), pool[best][1].copy(), scores[best]
    for _ in range(rounds):                          # a target or a speed at a time
        t, k = targets.copy(), speeds.copy()
        move = int(rng.integers(MOVES))
        if rng.random() < 0.25:
            k[move] = np.clip(k[move] + 0.2 * rng.standard_normal(), MIN_SPEED_SHARE, 1.0)
        else:
            axis = int(rng.integers(n))
            t[move, axis] = np.clip(t[move, axis] + 0.15 * span[axis] * rng.standard_normal(), lo[axis], hi[axis])
        c = _condition(regressor(t, k), base)
        if c < value:
            targets, speeds, value = t, k, c
    own = _own_condition(study, bodies, friction, base)
    return Excitation(targets, speeds, value, own, len(base), _document(study, targets, speeds))


def _own_condition(study: Study, bodies, friction, base) -> float:
    """The study's own motion (its positioning moves as the drive plans them), for comparison."""
    moves = [m for m in study.moves if not m.streamed]
    if len(moves) != len(study.moves) or not moves:
        return float("nan")
    names = study.axis_names
    targets, limits, q = [], [], np.array([a.initial_position for a in study.axes])
    for m in moves:
        q = q.copy()
        for a, value in m.targets.items():
            q[names.index(a)] = value
        targets.append(q)
        limits.append(tuple(np.array([getattr(m, attr).get(a, 1.0) for a in names])
                            for attr in ("max_velocity", "max_acceleration", "max_jerk")))
    W = regressor_columns([_samples(study, *_motion(study, np.array(targets), limits))], bodies, friction,
                          len(names))[0]
    return _condition(W, base)


def _document(study: Study, targets: np.ndarray, speeds: np.ndarray) -> dict[str, Any]:
    doc = copy.deepcopy(portable_document(study))
    doc.setdefault("study", {})["name"] = f"{study.name}_excitation"
    doc["study"]["description"] = "identification excitation written by energyopt identify --design-excitation"
    doc["moves"] = []
    for target, k in zip(targets, speeds):
        doc["moves"].append({
            "targets_rad": {a.name: float(x) for a, x in zip(study.axes, target)},
            "max_velocity_rad_s": {a.name: float(a.max_velocity * k) for a in study.axes},
            "max_acceleration_rad_s2": {a.name: float(a.max_acceleration * k ** 2) for a in study.axes},
            "max_jerk_rad_s3": {a.name: float(a.max_jerk * k ** 3) for a in study.axes},
            "dwell_s": DWELL_S})
    doc["moves"].append({"targets_rad": {a.name: float(a.initial_position) for a in study.axes}, "dwell_s": DWELL_S})
    return doc
