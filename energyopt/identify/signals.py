"""A log's signals as identification needs them: velocity and acceleration from the measured positions, as
identification practice derives them (the log's own velocity only where the column map says so), the currents
through the same filter, and the velocity's noise, which decides where its sign is uncertain.

- **The filter**: a fourth-order Butterworth low-pass run forwards and backwards (``scipy.signal.sosfiltfilt``:
  zero phase, so positions and currents keep their timing), its cut-off chosen by ``cutoff_hz`` from the log's
  rate and the motion's bandwidth: CUTOFF_PER_MOTION times the fastest corner of the study's jerk-limited
  profiles (j_max / a_max over 2 pi, per axis, the highest), at most CUTOFF_PER_RATE of the sampling rate, at
  least MIN_CUTOFF_HZ. Velocity and acceleration are the filtered positions' first and second central
  differences (``numpy.gradient``).
- **The velocity's noise**: the filter's high-pass residual (the signal less its filtered self) has the
  position's (or the logged velocity's) noise less what the filter keeps; divided by the residual's own gain
  on white noise it gives that noise's level, and times the gain of filter-and-difference on white noise the
  noise left in the derived velocity (both gains computed from the filter's impulse response). Within
  SIGN_BAND_SIGMAS of that of zero the velocity's sign is uncertain (fit.py leaves those samples out). The
  current's noise level is found the same way (the guard's uncertainty of a measured energy: guard.py).
- **Edges**: the filter's start-up at each end of a log is left out: EDGE_PERIODS periods of the cut-off, at
  least model.EDGE_SAMPLES.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, sosfiltfilt

#: the cut-off as a multiple of the motion's fastest corner frequency
CUTOFF_PER_MOTION = 40.0
#: the cut-off's upper bound as a share of the sampling rate
CUTOFF_PER_RATE = 0.2
MIN_CUTOFF_HZ = 2.0
#: when the study names no jerk-limited move (streams only): the cut-off as a share of the sampling rate
STREAM_CUTOFF_PER_RATE = 0.1
ORDER = 4
SIGN_BAND_SIGMAS = 3.0
EDGE_PERIODS = 2.0


@dataclass(frozen=True)
class Signals:
    """A log's signals after the filter (module docstring), (T, n) each over the whole log, with what was
    chosen: the cut-off [Hz], the velocity's source ("positions" or "log"), the derived velocity's noise per
    axis [rad/s] and the band of uncertain sign [rad/s], the samples to leave out at each end."""

    position_rad: np.ndarray
    velocity_rad_s: np.ndarray
    acceleration_rad_s2: np.ndarray
    current_a: np.ndarray
    cutoff_hz: float
    velocity_source: str
    velocity_noise_rad_s: np.ndarray
    sign_band_rad_s: np.ndarray
    edge: int
    #: per axis the level of white noise on the log's current [A] (before the filter), as the velocity's
    current_noise_a: np.ndarray


def motion_corner_hz(study) -> float | None:
    """The fastest corner of the study's jerk-limited profiles [Hz]: j_max / a_max / 2 pi, the highest over
    its positioning moves and their axes (None when it has none: streams and paths only)."""
    corners = [move.max_jerk[a] / move.max_acceleration[a] / (2.0 * math.pi) for move in study.moves
               if move.targets and not move.streamed and move.path is None for a in move.targets
               if math.isfinite(move.max_jerk[a]) and move.max_acceleration[a] > 0]
    return max(corners) if corners else None


def cutoff_hz(study, step_s: float) -> float:
    """The filter's cut-off [Hz] for a log sampled every ``step_s`` of ``study``'s motion (module docstring)."""
    rate = 1.0 / step_s
    corner = motion_corner_hz(study)
    if corner is None:
        return max(MIN_CUTOFF_HZ, STREAM_CUTOFF_PER_RATE * rate)
    return float(min(CUTOFF_PER_RATE * rate, max(MIN_CUTOFF_HZ, CUTOFF_PER_MOTION * corner)))


def _gains(sos: np.ndarray, step_s: float) -> tuple[float, float, float]:
    """On white noise of unit level: the gain of the filter's residual (x - filtered x), of the filter, and of
    filter-and-difference [1/s] (norms of their impulse responses)."""
    n = 4097
    impulse = np.zeros(n)
    impulse[n // 2] = 1.0
    kept = sosfiltfilt(sos, impulse)
    residual = impulse - kept
    derivative = np.gradient(kept, step_s)
    return float(np.linalg.norm(residual)), float(np.linalg.norm(kept)), float(np.linalg.norm(derivative))


def _noise(x: np.ndarray, filtered: np.ndarray, residual_gain: float, edge: int) -> np.ndarray:
    """The level of white noise on ``x`` (per column) from its high-pass residual (robust: 1.4826 x the
    median absolute deviation)."""
    r = (x - filtered)[edge:len(x) - edge]
    mad = np.median(np.abs(r - np.median(r, axis=0)), axis=0)
    return 1.4826 * mad / residual_gain


def derive(study, log, use_log_velocity: bool = False, edge_min: int = 10) -> Signals:
    """The log's filtered signals (module docstring); ``use_log_velocity``: the velocity is the log's own
    column through the filter, its acceleration that column's difference."""
    step = log.step_s
    fc = cutoff_hz(study, step)
    sos = butter(ORDER, fc, btype="low", fs=1.0 / step, output="sos")
    edge = max(edge_min, int(math.ceil(EDGE_PERIODS / fc / step)))
    q = sosfiltfilt(sos, log.position_rad, axis=0)
    i = sosfiltfilt(sos, log.current_a, axis=0)
    residual_gain, kept_gain, derivative_gain = _gains(sos, step)
    if use_log_velocity:
        v = sosfiltfilt(sos, log.velocity_rad_s, axis=0)
        noise = _noise(log.velocity_rad_s, v, residual_gain, edge) * kept_gain
    else:
        v = np.gradient(q, step, axis=0)
        noise = _noise(log.position_rad, q, residual_gain, edge) * derivative_gain
    a = np.gradient(v, step, axis=0)
    return Signals(q, v, a, i, fc, "log" if use_log_velocity else "positions", noise, SIGN_BAND_SIGMAS * noise,
                   edge, _noise(log.current_a, i, residual_gain, edge))
