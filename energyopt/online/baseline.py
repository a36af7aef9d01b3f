"""The residual baseline of the online twin: the normal difference between measured and predicted current
as a function of the motion, learnt on the first frames, and the anomaly score's statistics (docs/online.md)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

#: EWMA factors of the residual per frame: a slow one (time constant 50 frames, 0.1 s at 2 ms) for small steady
#: changes, a fast one (4 frames) for large sudden ones; the score is the larger of the two in units of its spread
SMOOTHINGS = np.array([0.02, 0.25])
#: the residual baseline learns on this many of the study's cycles by default, on at least MIN_LEARN_FRAMES frames
LEARN_CYCLES = 2
MIN_LEARN_FRAMES = 500
#: the normal residual's features (ResidualBaseline), the velocity scale of its friction term [rad/s] and the
#: least spread of the residual, as a share of the axis' rms current on the learning frames
BASELINE_FEATURES = ("constant", "current", "current_rate", "velocity", "friction_sign", "acceleration")
V_FRICTION = 0.01
SPREAD_FLOOR_SHARE = 0.01


def default_learn_frames(study) -> int:
    """LEARN_CYCLES of the study's cycle (a cell's cycle time, else its planned run) in frames, at least
    MIN_LEARN_FRAMES: the baseline sees the whole motion it will judge."""
    sim = study.simulation
    if sim.cycle_time_s is not None:
        cycle = sim.cycle_time_s
    else:
        from ..sim.setup import reference_for
        cycle = reference_for(study).duration_s
    return max(MIN_LEARN_FRAMES, int(math.ceil(LEARN_CYCLES * cycle / sim.bus_cycle_s)))


#: an EWMA step's weights of the old value and of the new one, one row per factor of SMOOTHINGS
EWMA_KEEP, EWMA_TAKE = (1 - SMOOTHINGS)[:, None], SMOOTHINGS[:, None]


def smoothed(ewma: np.ndarray, value: np.ndarray) -> np.ndarray:
    """The residual's EWMAs (one row per factor of SMOOTHINGS) after one more frame's ``value``."""
    return EWMA_KEEP * ewma + EWMA_TAKE * value


def baseline_features(i, v, i0, v0, rate):
    """The residual baseline's features (BASELINE_FEATURES) of each axis, as casadi expressions of its current
    ``i`` and velocity ``v``, those at the frame before ``i0``, ``v0``, and ``rate`` (1 / the frame's length; 0
    at the first frame, whose rates are zero)."""
    return ca.horzcat(ca.DM.ones(i.shape[0]), i, (i - i0) * rate, v, ca.tanh(v / V_FRICTION), (v - v0) * rate)


class ResidualBaseline:
    """The normal residual (measured - predicted current) of each axis as a function of the motion, learnt on
    the first ``frames`` frames in two halves. The first half fits it by least squares on the twin's own current
    i, its rate di/dt, velocity v, tanh(v / V_FRICTION) and acceleration dv/dt and a constant (baseline_features),
    which takes up a steady model mismatch (a gain, a time shift, friction, inertia), so that only a change of it
    is an anomaly;
    the fit is accumulated as sums (memory does not grow with ``frames``). The second half measures the score's
    own statistics, the EWMAs (SMOOTHINGS) of the residual less the fit: ``spread`` (one row per EWMA) is their
    rms there (the structure the fit leaves is not white noise, so the white-noise rule sigma sqrt(a / (2 - a))
    would underrate it), at least SPREAD_FLOOR_SHARE of the axis' rms current times that rule."""

    def __init__(self, n: int, frames: int):
        self.n, self.frames, self.seen = n, max(int(frames), 2), 0
        m = len(BASELINE_FEATURES)
        self.xtx, self.xty = np.zeros((n, m, m)), np.zeros((n, m))
        self.current2 = np.zeros(n)
        self.coefficients, self.spread = np.zeros((n, m)), None
        self._ewma, self._ewma2, self._calibrated = np.zeros((len(SMOOTHINGS), n)), np.zeros((len(SMOOTHINGS), n)), 0

    @property
    def learning(self) -> bool:
        """Whether the baseline still learns (fewer frames seen than it learns from)."""
        return self.seen < self.frames

    def learn(self, features: np.ndarray, residual: np.ndarray, deviation: np.ndarray) -> None:
        """One frame's (n, m) features (baseline_features), residual and deviation from the fit so far (the
        residual less the coefficients' expected residual, as the frame function computes it)."""
        ok = np.isfinite(residual) & np.all(np.isfinite(features), axis=1)
        f, r = np.where(ok[:, None], features, 0.0), np.where(ok, residual, 0.0)
        self.seen += 1
        self.current2 += f[:, 1] ** 2
        if self.seen <= self.frames // 2:
            self.xtx += f[:, :, None] * f[:, None, :]
            self.xty += f * r[:, None]
            if self.seen == self.frames // 2:
                self._fit()
        else:
            self._ewma = smoothed(self._ewma, np.where(ok, deviation, 0.0))
            self._ewma2 += self._ewma ** 2
            self._calibrated += 1
        if not self.learning:
            white = np.sqrt(SMOOTHINGS / (2 - SMOOTHINGS))[:, None]
            floor = SPREAD_FLOOR_SHARE * np.sqrt(self.current2 / self.seen)[None, :] * white
            self.spread = np.maximum(np.maximum(np.sqrt(self._ewma2 / max(self._calibrated, 1)), floor), 1e-5)

    def _fit(self) -> None:
        m = self.xtx.shape[1]
        for k in range(self.n):
            scale = np.sqrt(np.maximum(np.diag(self.xtx[k]), 1e-30))       # columns of unit size, lightly ridged
            a = self.xtx[k] / np.outer(scale, scale) + 1e-9 * np.eye(m)
            self.coefficients[k] = np.linalg.solve(a, self.xty[k] / scale) / scale
