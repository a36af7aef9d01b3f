"""The measurement equation of identification: a log's currents as joint torques, linear in what is identified.

Per axis the drive train backwards (energyopt/model/losses.py read the other way): the measured current gives
the electromagnetic torque k_t i; less the iron drag (k_h sgn w + k_e w, motor side, from the data file) it is
the shaft torque, N times which is the gear's input T; less the gear loss (1 - eta_f or 1/eta_b - 1 of |T|,
by the power's direction) it reaches the joint, where it moves the links and overcomes friction:

    y = N (k_t i - k_h s_m - k_e w) - k_dir |T| s = Y(q, qd, qdd) pi + J_arm qdd + F_c s + F_v qd

with w = N qd, s_m = tanh(w / w_s), s = sgn(N) s_m (the simulator's own smoothing), Y the joint torque regressor
of pinocchio (``computeJointTorqueRegressor``, on the study's reduced model: the locked joints and the payload
merged into their bodies), pi the bodies' dynamic parameters (m, m c, I about the body's frame: pinocchio's
``toDynamicParameters`` order), J_arm the reflected rotor inertia. F_c and F_v are the axis' total Coulomb and
viscous friction on the joint side: the motor's (|N| T_c,motor and N^2 b_motor) and the gear's, which the current
alone cannot tell apart. The gear loss needs T, which holds the motor's friction: it is taken from the current
estimate and the fit repeated (fit.py).

q, qd, qdd and the current are the log's through signals.py's zero-phase filter, qd and qdd the filtered
positions' differences (the log's own velocity where its column map says so). A sample whose velocity lies
within the band of uncertain sign (signals.py) is marked: its friction is not known (fit.py leaves it out).
A current sensor's offset i0 per axis (a nuisance of the measurement: fit.py) enters y through dy/di
(``current_gain``). The fit takes the gear loss's |T| and direction from the model's torque (``gear_torque``),
not from the measured current, whose noise would bias |T| near T = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from ..errors import InputError
from ..model.losses import FRICTION_SMOOTHING_RAD_S
from .logs import Log
from .signals import Signals, derive

#: the fewest samples left out at each end of a log (the filter's edge: signals.py)
EDGE_SAMPLES = 10


@dataclass(frozen=True)
class AxisTrain:
    """What the measurement equation needs of one axis' drive train (from the study's data files)."""

    gear_ratio: float
    torque_constant: float
    iron_hysteresis_nm: float
    iron_eddy_nm_s: float
    motor_coulomb_nm: float
    motor_viscous_nm_s: float
    joint_coulomb_nm: float
    joint_viscous_nm_s: float
    loss_forward: float
    loss_backward: float

    @property
    def coulomb_total_nm(self) -> float:
        """The axis' Coulomb friction, joint side [N m]."""
        return abs(self.gear_ratio) * self.motor_coulomb_nm + self.joint_coulomb_nm

    @property
    def viscous_total_nm_s(self) -> float:
        """The axis' viscous friction at the joint [N m s/rad]: the motor's through the gear squared plus the
        joint's."""
        return self.gear_ratio ** 2 * self.motor_viscous_nm_s + self.joint_viscous_nm_s


def trains(study) -> list[AxisTrain]:
    """Each axis' drive-train constants the identification needs (gear, motor constants, friction), in the
    study's order."""
    out = []
    for axis in study.axes:
        dt = axis.drivetrain
        m, g = dt.motor, dt.gearbox
        out.append(AxisTrain(g.gear_ratio, m.torque_constant_nm_per_a, m.iron_hysteresis_coefficient_nm,
                             m.iron_eddy_coefficient_nm_s_per_rad, m.coulomb_friction_nm,
                             m.viscous_friction_nm_s_per_rad, g.coulomb_friction_nm, g.viscous_friction_nm_s_per_rad,
                             1.0 - g.efficiency_forward, 1.0 / g.efficiency_backward - 1.0))
    return out


@dataclass(frozen=True)
class Samples:
    """A log's samples for the fit (edges trimmed): q, qd, qdd (T, n); the current (T, n) [A]; the smoothed
    friction sign s (T, n); the regressor Y (T, n, 10 n_bodies); the armature torque J_arm qdd (T, n);
    ``certain`` (T, n): the velocity's sign is certain (outside signals.py's band); the filter's choices."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    current: np.ndarray
    sign: np.ndarray
    regressor: np.ndarray
    armature: np.ndarray
    certain: np.ndarray
    #: None where the samples are a designed motion's, not a log's (excitation.py)
    signals: Signals | None
    time_s: np.ndarray

    def corrected(self, offset_a: np.ndarray) -> "Samples":
        """These samples with the current sensor's offset (n,) [A] taken off the measured current."""
        return replace(self, current=self.current - offset_a)


def samples(study, log: Log) -> Samples:
    """The log's samples with their regressor (module docstring)."""
    mech = study.mechanics
    if mech.coupled:
        raise InputError(str(study.path), "robot", "identify does not handle mimic joints (a coupled mechanism); "
                         "allowed: a robot whose axes each drive one joint")
    sig = derive(study, log, log.velocity_source == "log", EDGE_SAMPLES)
    keep = slice(sig.edge, len(log.time_s) - sig.edge)
    if keep.stop - keep.start < EDGE_SAMPLES:
        raise InputError(str(log.path), "rows", f"has {len(log.time_s)} rows, fewer than the filter's edges "
                         f"({2 * sig.edge} rows at {sig.cutoff_hz:.3g} Hz); allowed: a longer log")
    q, qd, qdd = sig.position_rad[keep], sig.velocity_rad_s[keep], sig.acceleration_rad_s2[keep]
    model, data = mech.model, mech.model.createData()
    rows = np.empty((len(q), mech.n, 10 * (model.njoints - 1)))
    for k in range(len(q)):
        rows[k] = pin.computeJointTorqueRegressor(model, data, mech.model_coordinates(q[k]), qd[k], qdd[k])
    ratio = np.array([t.gear_ratio for t in trains(study)])
    sign = np.sign(ratio) * np.tanh(ratio * qd / FRICTION_SMOOTHING_RAD_S)
    armature = np.asarray(model.armature, dtype=float)[None, :] * qdd
    certain = np.abs(qd) >= sig.sign_band_rad_s[None, :]
    return Samples(q, qd, qdd, sig.current_a[keep], sign, rows, armature, certain, sig, log.time_s[keep])


def current_gain(s: Samples, axes: list[AxisTrain]) -> np.ndarray:
    """dy/di (T, n) [N m/A]: how a change of the measured current moves joint_torque's y with its gear loss on
    the model's torque (gear_torque): N k_t, a current offset's column in the fit."""
    return np.column_stack([np.full(len(s.current), a.gear_ratio * a.torque_constant) for a in axes])


def friction_parts(s: Samples, axes: list[AxisTrain], coulomb: np.ndarray, viscous: np.ndarray):
    """The total friction F_c s + F_v qd (T, n) split into the motor's share (joint side) and the gear's, in
    the study's proportions (all of it the gear's where the study has none)."""
    motor = np.empty_like(s.qd)
    for k, a in enumerate(axes):
        share_c = abs(a.gear_ratio) * a.motor_coulomb_nm / a.coulomb_total_nm if a.coulomb_total_nm > 0 else 0.0
        share_v = a.gear_ratio ** 2 * a.motor_viscous_nm_s / a.viscous_total_nm_s if a.viscous_total_nm_s > 0 else 0.0
        motor[:, k] = share_c * coulomb[k] * s.sign[:, k] + share_v * viscous[k] * s.qd[:, k]
    total = coulomb * s.sign + viscous * s.qd
    return motor, total - motor


def _iron(a: AxisTrain, qd: np.ndarray) -> np.ndarray:
    w = a.gear_ratio * qd
    return a.iron_hysteresis_nm * np.tanh(w / FRICTION_SMOOTHING_RAD_S) + a.iron_eddy_nm_s * w


def joint_torque(s: Samples, axes: list[AxisTrain], coulomb: np.ndarray, viscous: np.ndarray,
                 gear: np.ndarray | None = None) -> np.ndarray:
    """y (T, n): the torque the drive train delivers to each joint for the measured current (module
    docstring), its gear loss on T = N tau - the motor friction of the estimate ``coulomb``, ``viscous``; or,
    where given, on the model's ``gear`` input torque (gear_torque): the loss is then linear in the measured
    current, whose noise would otherwise bias |T| near T = 0 (errors in variables)."""
    motor, _ = friction_parts(s, axes, coulomb, viscous)
    out = np.empty_like(s.current)
    for k, a in enumerate(axes):
        x = a.gear_ratio * (a.torque_constant * s.current[:, k] - _iron(a, s.qd[:, k]))
        T = x - motor[:, k] if gear is None else gear[:, k]
        k_dir = np.where(T * s.qd[:, k] >= 0, a.loss_forward, a.loss_backward)
        out[:, k] = x - k_dir * np.abs(T) * s.sign[:, k]
    return out


def gear_torque(s: Samples, axes: list[AxisTrain], pi: np.ndarray, coulomb: np.ndarray, viscous: np.ndarray,
                sampling_inertia: np.ndarray | None = None) -> np.ndarray:
    """The gear's input torque T (T, n) [N m, joint side] the model with parameters pi, F_c, F_v needs along
    the samples' motion: the simulator's drive train inverted (losses.gear_input_torque), the friction split as
    friction_parts; ``sampling_inertia`` (n,): the measurement's apparent inertia (fit.py)."""
    _, joint = friction_parts(s, axes, coulomb, viscous)
    rigid = np.einsum("tkp,p->tk", s.regressor, pi) + s.armature
    if sampling_inertia is not None:
        rigid = rigid + sampling_inertia * s.qdd
    out = np.empty_like(rigid)
    for k, a in enumerate(axes):
        needed = rigid[:, k] + joint[:, k]
        out[:, k] = np.where(needed * s.qd[:, k] >= 0, needed / (1.0 - a.loss_forward * np.abs(s.sign[:, k])),
                             needed / (1.0 + a.loss_backward * np.abs(s.sign[:, k])))
    return out


def predicted_current(s: Samples, axes: list[AxisTrain], pi: np.ndarray, coulomb: np.ndarray,
                      viscous: np.ndarray, sampling_inertia: np.ndarray | None = None) -> np.ndarray:
    """The current (T, n) [A] the model with parameters pi, F_c, F_v needs along the log's motion: gear_torque
    through the motor (its friction and iron drag); ``sampling_inertia`` (n,): where the current is compared
    with a log's samples."""
    motor, _ = friction_parts(s, axes, coulomb, viscous)
    T = gear_torque(s, axes, pi, coulomb, viscous, sampling_inertia)
    return np.column_stack([((T[:, k] + motor[:, k]) / a.gear_ratio + _iron(a, s.qd[:, k])) / a.torque_constant
                            for k, a in enumerate(axes)])


def dynamic_parameters(study) -> np.ndarray:
    """pi of the study's reduced model: every body's 10 dynamic parameters, joint order."""
    model = study.mechanics.model
    return np.concatenate([model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)])


def pseudo_inertia(p: np.ndarray) -> np.ndarray:
    """The 4 x 4 pseudo-inertia of one body's dynamic parameters (m, h = m c, I about the frame):
    [[tr(I)/2 1 - I, h], [h^T, m]]; positive semidefinite exactly when some mass distribution has them."""
    m, h = p[0], p[1:4]
    I = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
    J = np.zeros((4, 4))
    J[:3, :3] = 0.5 * np.trace(I) * np.eye(3) - I
    J[:3, 3] = J[3, :3] = h
    J[3, 3] = m
    return J


def body_of_frame(study, frame: str) -> int:
    """The index (from 0) of the reduced model's body that carries ``frame``."""
    model = study.mechanics.model
    if not model.existFrame(frame):
        raise InputError(str(study.path), "robot.payload.frame", f"no frame {frame!r} in the reduced model")
    return int(model.frames[model.getFrameId(frame)].parentJoint) - 1
