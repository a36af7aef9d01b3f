"""The study's own value types: an axis with its drive train, and the simulation's time grid and settings."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..model.parameters import DriveTrain


@dataclass(frozen=True)
class Axis:
    """One actuated joint with its drive train, joint-side default limits and start position."""

    name: str
    joint: str
    drivetrain: DriveTrain
    initial_position: float
    max_velocity: float
    max_acceleration: float
    max_jerk: float
    velocity_limit: float = math.inf     # hard limit: min(URDF, motor max speed / N) [rad/s]
    sources: dict[str, str] = field(default_factory=dict, compare=False)


@dataclass(frozen=True)
class SimulationSettings:
    """Time grid: step [s], current-controller cycles per step, bus (command) cycle [s]."""

    step_s: float = 1e-3
    substeps: int = 8
    bus_cycle_s: float = 2e-3
    start_delay_s: float = 0.1
    initial_thermal_load: float = 0.0
    min_duration_s: float = 0.0
    enable_time_s: float = 0.0
    integrator: str = "rk4"          # plant integrator over one controller cycle: "rk4" or "rk3" (Kutta)
    #: periodic operation: the cell cycle [s] (None: one run from rest), and the most cycles run to settle
    cycle_time_s: float | None = None
    max_cycles: int = 30

    @property
    def substep_s(self) -> float:
        """The current controller's cycle [s]: the step over the substeps."""
        return self.step_s / self.substeps
