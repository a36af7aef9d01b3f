"""What planned motion may ask of the drives, in one place: the documented bounds of a move's limits, the shares
of the axes' limits a planned path or trajectory keeps in reserve for the closed loop, and the input of ruckig,
the drive interpolator's jerk-limited profile (for the study's positioning moves, the online twin's positioning
commands and the trajectory optimiser's warm start alike)."""

from __future__ import annotations

from collections.abc import Sequence

from ruckig import InputParameter

#: documented bounds of the joint-side move limits (docs/study-format.md); ruckig itself fails on
#: values far outside them (1e-300, 1e300) with errors of its own
MIN_VELOCITY, MIN_ACCELERATION, MIN_JERK = 1e-3, 1e-3, 1e-3        # [rad/s, rad/s^2, rad/s^3]
MAX_ACCELERATION, MAX_JERK = 1e5, 1e8                               # [rad/s^2, rad/s^3]
#: shares of the limits a planned path (TOPP-RA's time-optimal timing) or trajectory plans with: the jerk
#: smoothing, the drive's fine interpolation and its tracking add a little to the setpoints' velocity and
#: acceleration (measured on the KR10 path of the tests: up to 1 % and 8 % at full limits), and the current loop
#: needs a torque reserve
VELOCITY_SHARE = 0.97
ACCELERATION_SHARE = 0.9
TORQUE_SHARE = 0.9


def ruckig_input(position: Sequence[float], target: Sequence[float], max_velocity: Sequence[float],
                 max_acceleration: Sequence[float], max_jerk: Sequence[float],
                 velocity: Sequence[float] | None = None) -> InputParameter:
    """ruckig's input for a move of ``len(position)`` axes from ``position`` (moving at ``velocity``, default
    at rest, without acceleration) to ``target`` at rest, within the limits [rad, rad/s, rad/s^2, rad/s^3]."""
    n = len(position)
    inp = InputParameter(n)
    inp.current_position, inp.target_position = list(position), list(target)
    inp.current_velocity = list(velocity) if velocity is not None else [0.0] * n
    inp.current_acceleration = [0.0] * n
    inp.target_velocity, inp.target_acceleration = [0.0] * n, [0.0] * n
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(max_velocity), list(max_acceleration), list(max_jerk)
    return inp
