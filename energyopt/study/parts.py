"""The parts of a study file before its motion: head, time grid, robot (with its payload), axes with their
drive trains, and the simulation settings the drives' loops allow. Each reader reports a bad value naming the
file, the field and what is allowed."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..model.mechanics import Payload, load_robot
from ..model.parameters import DriveTrain, check_gearbox_file, load_brake, load_control, load_drive, load_gearbox, load_motor
from ..model.schema import Table, short_text
from ..motion.limits import MAX_ACCELERATION, MAX_JERK, MIN_ACCELERATION, MIN_JERK, MIN_VELOCITY
from .files import MAX_AXES, StudyTable, check_name, data_file
from .types import Axis, SimulationSettings


@dataclass(frozen=True)
class TimeGrid:
    """The [simulation] table as read, before the drives set the default substeps."""

    table: Table
    step_s: float
    substeps: int | None
    bus_cycle_s: float
    timing: dict[str, Any]


@dataclass(frozen=True)
class Robot:
    """The [robot] table as read, with the parsed robot model."""

    file: Path
    gearboxes: Path
    gravity: tuple[float, float, float]
    strict_inertia: bool
    locked: dict[str, float]
    payload: Payload | None
    model: Any
    info: Any
    inertia_corrections: dict[str, tuple[float, ...]]


def read_head(top: StudyTable, path: Path) -> tuple[str, str]:
    """The ``[study]`` table: the study's name (default: its file's, or its folder's for study.toml) and
    description."""
    head = top.table("study", {})
    name = head.string("name", path.parent.name if path.stem == "study" else path.stem)
    if not name.strip() or len(name) > 200 or not name.isprintable():
        raise head.error("name", f"is {short_text(name)}; allowed: one line of at most 200 printable characters")
    description = head.string("description", "")
    head.finish()
    return name, description


def read_time_grid(top: StudyTable) -> TimeGrid:
    """The ``[simulation]`` table's time grid and timing, checked against each other (the drives set the default
    substeps)."""
    sim_t = top.table("simulation", {})
    step_s = sim_t.number("step_s", 1e-3, ge=1e-5, le=0.01)
    substeps = sim_t.integer("substeps", ge=1, le=64) if sim_t.has("substeps") else None
    bus_cycle_s = sim_t.number("bus_cycle_s", 2e-3, gt=0.0, le=0.1)
    if abs(bus_cycle_s / step_s - round(bus_cycle_s / step_s)) > 1e-6 or round(bus_cycle_s / step_s) < 1:
        raise sim_t.error("bus_cycle_s", f"is {bus_cycle_s:g} s; allowed: a whole multiple of step_s ({step_s:g} s)")
    timing: dict[str, Any] = dict(
        start_delay_s=sim_t.number("start_delay_s", 0.1, ge=0.0, le=60.0),
        initial_thermal_load=sim_t.number("initial_thermal_load", 0.0, ge=0.0, lt=1.0),
        min_duration_s=sim_t.number("min_duration_s", 0.0, ge=0.0, le=3600.0),
        enable_time_s=sim_t.number("enable_time_s", 0.0, ge=0.0, le=60.0),
        integrator=sim_t.string("integrator", "rk4", choices=("rk4", "rk3")),
        cycle_time_s=sim_t.number("cycle_time_s", ge=10 * bus_cycle_s, le=3600.0) if sim_t.has("cycle_time_s") else None,
        max_cycles=sim_t.integer("max_cycles", 30, ge=2, le=10_000))
    if timing["cycle_time_s"] is not None:
        cycles = timing["cycle_time_s"] / bus_cycle_s
        if abs(cycles - round(cycles)) > 1e-6:
            raise sim_t.error("cycle_time_s", f"is {timing['cycle_time_s']:g} s; allowed: a whole multiple of bus_cycle_s "
                              f"({bus_cycle_s:g} s)")
    if timing["enable_time_s"] > timing["start_delay_s"]:
        raise sim_t.error("enable_time_s", f"is {timing['enable_time_s']:g} s; allowed: <= start_delay_s "
                          f"({timing['start_delay_s']:g} s): the drives must be enabled before the first command")
    sim_t.finish()
    return TimeGrid(sim_t, step_s, substeps, bus_cycle_s, timing)


def read_robot(top: StudyTable) -> Robot:
    """The ``[robot]`` table: the robot file and its model, gearboxes, gravity, locked joints, payload, inertia
    corrections."""
    robot_t = top.table("robot")
    urdf = data_file(robot_t, "model", "robot", top.base_of("robot"))
    gear_path = urdf.parent / "gearboxes.toml"
    if robot_t.has("gearboxes"):  # a path relative to the study; default: beside the URDF
        gear_path = data_file(robot_t, "gearboxes", "gearboxes", top.base_of("robot"))
    gravity = _xyz(robot_t.vector("gravity_m_s2", 3, (0.0, 0.0, -9.81), ge=-1e3, le=1e3))
    strict_inertia = robot_t.boolean("strict_inertia", False)
    locked_t = robot_t.table("locked_configuration", {})
    locked = {k: locked_t.number(k, ge=-1e3, le=1e3) for k in locked_t.keys()}
    locked_t.finish()
    payload = _read_payload(robot_t.table("payload")) if robot_t.has("payload") else None
    corrections_t = robot_t.table("inertia_corrections", {})
    corrections = {joint: corrections_t.vector(joint, 10, ge=-1e6, le=1e6) for joint in corrections_t.keys()}
    corrections_t.finish()
    robot_t.finish()
    full_model, urdf_info = load_robot(urdf)
    if not robot_t.has("gearboxes") and not gear_path.is_file():
        raise robot_t.error("gearboxes", f"missing, and {urdf.name} has no gearboxes.toml beside it; allowed: the path "
                            "of a gearboxes file (gear ratio, efficiencies, friction per driven joint), relative to "
                            "the study")
    return Robot(urdf, gear_path, gravity, strict_inertia, locked, payload, full_model, urdf_info, corrections)


def _xyz(values: tuple[float, ...]) -> tuple[float, float, float]:
    """A vector of three read by Table.vector (which checked its length)."""
    return (values[0], values[1], values[2])


def _read_payload(pt: Table) -> Payload:
    payload = Payload(frame=pt.string("frame"), mass_kg=pt.number("mass_kg", ge=0.0, le=1e4),
                      center_of_mass_m=_xyz(pt.vector("center_of_mass_m", 3, (0.0, 0.0, 0.0), ge=-100.0, le=100.0)),
                      inertia_kg_m2=_xyz(pt.vector("inertia_kg_m2", 3, (0.0, 0.0, 0.0), ge=0.0, le=1e5)))
    moments = sorted(payload.inertia_kg_m2)
    if moments[0] + moments[1] < moments[2] * (1 - 1e-9):
        raise pt.error("inertia_kg_m2", f"is {list(payload.inertia_kg_m2)}; allowed: principal moments a rigid "
                       "body can have (I1 + I2 >= I3)")
    pt.finish()
    return payload


def read_axes(top: StudyTable, robot: Robot) -> list[Axis]:
    """The ``[axes]`` tables, each with its drive train (motor, drive, gearbox and their overrides)."""
    axes_t = top.table("axes")
    if not axes_t.keys():
        raise axes_t.error("", "at least one axis is required")
    if len(axes_t.keys()) > MAX_AXES:
        raise axes_t.error("", f"has {len(axes_t.keys())} axes; allowed: at most {MAX_AXES}")
    check_gearbox_file(robot.gearboxes, [str(n) for n in list(robot.model.names)[1:]],
                       {name: j.type for name, j in robot.info.joints.items()}, str(robot.file))
    axes: list[Axis] = []
    for axis_name in axes_t.keys():
        check_name(axes_t, axis_name, "axis")
        axes.append(_read_axis(axes_t.table(axis_name), axis_name, robot, top.base_of("axes"), axes))
    axes_t.finish()
    return axes


def _read_axis(at: Table, axis_name: str, robot: Robot, base: Path, earlier: list[Axis]) -> Axis:
    joint = at.string("joint")
    if joint in robot.locked:
        raise at.error("joint", f"{joint!r} is also in robot.locked_configuration; an axis joint cannot be locked")
    if joint in [a.joint for a in earlier]:
        raise at.error("joint", f"{joint!r} is already driven by another axis")
    def overrides(name: str) -> Table | None:
        return at.table(name) if at.has(name) else None
    motor_file, drive_file = data_file(at, "motor", "motor", base), data_file(at, "drive", "drive", base)
    motor, s_motor = load_motor(motor_file, overrides("motor_overrides"))
    brake, s_brake = load_brake(motor_file, overrides("brake_overrides"))
    inverter, controller, s_drive = load_drive(drive_file, overrides("inverter_overrides"),
                                               overrides("controller_overrides"))
    control, s_control = load_control(drive_file, overrides("control_overrides"))
    model, urdf = robot.model, robot.file
    if joint not in list(model.names)[1:]:
        described, movable = robot.info.joints.get(joint), ", ".join(list(model.names)[1:])
        if described is not None:
            raise at.error("joint", f"{joint!r} is a {described.type} joint in {urdf}, which has no drive; allowed: "
                           f"its movable joints: {movable}")
        raise at.error("joint", f"no such joint in {urdf}; its joints are: {movable}")
    urdf_joint = robot.info.joints.get(joint)
    friction = (urdf_joint.damping, urdf_joint.friction, urdf.name) if urdf_joint is not None else None
    gearbox, s_gear = load_gearbox(robot.gearboxes, joint,
                                   at.table("gearbox_overrides") if at.has("gearbox_overrides") else None, friction)
    drivetrain = DriveTrain(motor, inverter, controller, gearbox,
                            {**s_motor, **s_brake, **s_drive, **s_control, **s_gear}, brake, control)
    idx = model.joints[model.getJointId(joint)].idx_q
    lo, hi = float(model.lowerPositionLimit[idx]), float(model.upperPositionLimit[idx])
    v_joint_max = min(float(model.velocityLimit[idx]) or math.inf, motor.max_speed_rad_s / abs(gearbox.gear_ratio))
    q0 = at.number("initial_position_rad")
    if not lo <= q0 <= hi:
        raise at.error("initial_position_rad", f"is {q0:g} rad; allowed: within the joint limits [{lo:g}, {hi:g}] rad "
                       f"(<limit> of {joint!r} in {urdf})")
    vmax = at.number("max_velocity_rad_s", v_joint_max, ge=MIN_VELOCITY, le=v_joint_max)
    amax = at.number("max_acceleration_rad_s2", 10.0, ge=MIN_ACCELERATION, le=MAX_ACCELERATION)
    jmax = at.number("max_jerk_rad_s3", 100.0, ge=MIN_JERK, le=MAX_JERK)
    at.finish()
    return Axis(axis_name, joint, drivetrain, q0, vmax, amax, jmax, v_joint_max, drivetrain.sources)


def simulation_settings(grid: TimeGrid, axes: list[Axis]) -> SimulationSettings:
    """The time grid; without ``substeps`` the simulation's controller cycle is the drives' own."""
    substeps, sim_t = grid.substeps, grid.table
    if substeps is None:
        cycles = {a.drivetrain.controller.control_cycle_s for a in axes}
        if len(cycles) > 1:
            raise sim_t.error("substeps", "the drives have different control_cycle_s; allowed: set substeps "
                              "explicitly (all drives of a study run one controller cycle)")
        ratio = grid.step_s / cycles.pop()
        if abs(ratio - round(ratio)) > 1e-6 or not 1 <= round(ratio) <= 64:
            raise sim_t.error("step_s", f"is {grid.step_s:g} s; allowed: a whole multiple (1..64) of the drives' "
                              f"control_cycle_s ({grid.step_s / ratio:g} s), or set substeps explicitly")
        substeps = int(round(ratio))
    simulation = SimulationSettings(step_s=grid.step_s, substeps=substeps, bus_cycle_s=grid.bus_cycle_s, **grid.timing)
    _check_sampling(sim_t, axes, simulation)
    return simulation


def _check_sampling(sim_t: Table, axes: list[Axis], simulation: SimulationSettings) -> None:
    """The controller cycle must resolve the loops it samples, else the closed loop (and the integrator on it)
    is unstable and the run diverges: w_c h <= 1 for the current and velocity loops, h R / L <= 1 for the
    winding (RK4 is stable to about 2.8 on the real axis, RK3 to 2.5)."""
    h = simulation.substep_s
    where = "substeps" if sim_t.has("substeps") else "step_s"
    for a in axes:
        c, m = a.drivetrain.controller, a.drivetrain.motor
        for what, rate in (("current_loop_bandwidth_hz", 2 * math.pi * c.current_loop_bandwidth_hz),
                           ("velocity_loop_bandwidth_hz", 2 * math.pi * c.velocity_loop_bandwidth_hz),
                           ("the winding's R/L", m.phase_resistance_ohm / m.phase_inductance_h)):
            if rate * h > 1.0:
                raise sim_t.error(where, f"gives a controller cycle of {h * 1e6:.4g} us, too long for axis {a.name}'s "
                                  f"{what} ({rate:.4g} 1/s): the sampled loop would be unstable; allowed: a cycle of at "
                                  f"most {1e6 / rate:.4g} us (a smaller step_s or more substeps)")
