"""The online twin's per-frame arithmetic as casadi SX functions, each run through its own buffers by casadi's
virtual machine in about a microsecond (benchmarks/online.py): the row's figures, the residual's score and the
tracking correction (frame_function), tracking's reference (tracking_function) and the plausibility check."""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..sim.closed_loop import S
from .baseline import BASELINE_FEATURES, EWMA_KEEP, EWMA_TAKE, SMOOTHINGS, baseline_features

#: tracking mode: the share of the gap between the encoder's offset estimate and (measured - command) taken per
#: frame while the command stands still (a time constant of 50 frames: 0.1 s at 2 ms), and what standing still is
OFFSET_SMOOTHING = 0.02
#: tracking mode: the share of the gap between the machine's measured position and the twin's added to the twin's
#: reference per frame (an integrating outer loop of 25 1/s at 2 ms, below the position loops it acts through)
TRACKING_GAIN = 0.05
STILL_RAD = 1e-9
STILL_RAD_S = 1e-3
#: the winding-temperature virtual sensor: ambient [degC] and the winding's rise at continuous current [K]
#: (assumptions: a 40 degC cabinet, a motor designed for 100 K rise, thermal class F), on the drive's own I2t
#: model (first order with the motor's thermal time constant; load 1 = continuous current)
AMBIENT_C = 40.0
RATED_RISE_K = 100.0
LOSSES = ("copper", "iron", "friction", "gear", "inverter")
#: a row's numbers per axis, in the order the twin fills them (the anomaly flag follows, as a boolean)
VALUE_KEYS = ("current_a", "torque_nm", "dc_power_w", "energy_j", "residual_a", "score", "winding_temperature_c") \
    + tuple(f"{loss}_loss_j" for loss in LOSSES)


def _finite_or_zero(e):
    """``e`` where finite, else 0."""
    return ca.if_else(ca.fabs(e) < ca.inf, e, 0.0)     # NaN and inf compare false


def frame_function(n: int, nx: int, ny: int, membership: np.ndarray, standby: np.ndarray) -> ca.Function:
    """A frame's arithmetic after its steps, as one casadi SX function, which casadi's virtual machine runs
    through its buffers in about a microsecond, where the same few dozen numpy operations on a handful of axes
    cost that each (benchmarks/online.py). Inputs: the state before and after the steps (n, nx), the step's
    outputs (ny), the frame's measured (n, 3), the baseline's coefficients (n, m), the residual's EWMAs and their
    spread (len(SMOOTHINGS), n), tracking's encoder offsets and correction (n), the frame's length [s] and the
    features' rate factor (see baseline_features). Outputs: the row's values per axis (VALUE_KEYS), the
    features, the residual and its deviation from the baseline, the EWMAs after this frame, the score, the
    correction after this frame (tracking: TRACKING_GAIN of the gap between the measured position, less its
    offset, and the twin's, where measured) and each link's DC power (its drives' plus its standby)."""
    m, k = len(BASELINE_FEATURES), len(SMOOTHINGS)
    x0, x1, y = ca.SX.sym("x0", n, nx), ca.SX.sym("x1", n, nx), ca.SX.sym("y", ny)
    measured, coefficients = ca.SX.sym("measured", n, 3), ca.SX.sym("coefficients", n, m)
    ewma, spread = ca.SX.sym("ewma", k, n), ca.SX.sym("spread", k, n)
    offset, correction = ca.SX.sym("offset", n), ca.SX.sym("correction", n)
    dt, rate = ca.SX.sym("dt"), ca.SX.sym("rate")
    i, v = x1[:, S["i"]], x1[:, S["v"]]
    energy0 = x0[:, S["e_consumed"]] - x0[:, S["e_recovered"]]
    energy1 = x1[:, S["e_consumed"]] - x1[:, S["e_recovered"]]
    features = baseline_features(i, v, x0[:, S["i"]], x0[:, S["v"]], rate)
    residual = measured[:, 2] - i
    deviation = residual - ca.sum2(coefficients * features)
    after = ca.repmat(ca.DM(EWMA_KEEP), 1, n) * ewma + ca.DM(EWMA_TAKE) @ _finite_or_zero(deviation).T
    ratio = ca.fabs(after) / spread
    score = ratio[0, :]
    for row in range(1, k):
        score = ca.fmax(score, ratio[row, :])
    drive_power = (energy1 - energy0) / dt
    values = ca.horzcat(i, y[:n], drive_power, energy1, residual, score.T,
                        AMBIENT_C + RATED_RISE_K * x1[:, S["motor_load"]],
                        *[x1[:, S[f"e_{loss}"]] for loss in LOSSES])
    gap = measured[:, 0] - offset - x1[:, S["q"]]
    return ca.Function("energyopt_frame", [x0, x1, y, measured, coefficients, ewma, spread, offset, correction,
                                           dt, rate],
                       [values, features, residual, deviation, after, score.T,
                        correction + TRACKING_GAIN * _finite_or_zero(gap),
                        ca.DM(membership) @ drive_power + ca.DM(standby)])


def tracking_function(n: int) -> ca.Function:
    """Tracking mode's reference after the first frame (Twin._tracked_reference), a casadi SX function: inputs
    the frame's command (n), measured (n, 3), the encoder offsets, the command of the frame before and the
    correction (n); outputs the offsets after this frame and the reference. An axis' offset follows the gap
    between its measured position and the command (an EWMA, OFFSET_SMOOTHING) while the command stands still
    and the axis is not seen moving (a velocity not measured, NaN, does not count as moving)."""
    command, measured = ca.SX.sym("command", n), ca.SX.sym("measured", n, 3)
    offset, previous, correction = ca.SX.sym("offset", n), ca.SX.sym("previous", n), ca.SX.sym("correction", n)
    gap = measured[:, 0] - command
    still = ca.logic_and(ca.logic_and(ca.fabs(gap) < ca.inf, ca.fabs(command - previous) <= STILL_RAD),
                         ca.logic_not(ca.fabs(measured[:, 1]) > STILL_RAD_S))
    return ca.Function("energyopt_tracking", [command, measured, offset, previous, correction],
                       [ca.if_else(still, offset + OFFSET_SMOOTHING * (gap - offset), offset), command + correction])


def plausibility_function(lower: np.ndarray, upper: np.ndarray, setpoint: np.ndarray, bus: np.ndarray) -> ca.Function:
    """How many of a frame's values are implausible (Twin._plausible), a casadi SX function of its measured
    (n, 3), command (n, 4) and bus (nb, 2): measured below ``lower`` or above ``upper`` (n, 3), a setpoint beyond
    +-``setpoint`` (n), a link's voltage beyond +-``bus`` (nb). NaN (not measured) compares false: it passes."""
    measured = ca.SX.sym("measured", *lower.shape)
    command, link = ca.SX.sym("command", len(setpoint), 4), ca.SX.sym("bus", len(bus), 2)
    count = ca.sum1(ca.sum2((measured < ca.DM(lower)) + (measured > ca.DM(upper))))
    count += ca.sum1(ca.fabs(command[:, 0]) > ca.DM(setpoint)) + ca.sum1(ca.fabs(link[:, 0]) > ca.DM(bus))
    return ca.Function("energyopt_plausibility", [measured, command, link], [count])
