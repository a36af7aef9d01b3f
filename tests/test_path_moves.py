"""Path moves: TOPP-RA time-optimal and uniform timing along waypoints, streamed in CSP, in closed loop."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import energyopt
from conftest import REPO
from energyopt.cli import main

SWING = REPO / "studies" / "validation" / "kr10_swing.toml"
WAYPOINTS = [[-0.6, -1.3963, 1.9], [-0.2, -1.5, 1.8], [0.2, -1.45, 1.6], [0.5, -1.1, 1.5], [0.8, -0.7, 1.4]]


def _path_study(tmp_path: Path, timing: str = "time-optimal", extra: str = "", waypoints=None) -> Path:
    rows = ", ".join(str(w) for w in (waypoints or WAYPOINTS))
    text = (f'extends = "{SWING}"\n[study]\nname = "kr10_path"\n[[moves]]\n'
            f'path = {{ axes = ["A1", "A2", "A3"], waypoints_rad = [{rows}] }}\ntiming = "{timing}"\n{extra}dwell_s = 0.3\n'
            '[[moves]]\ntargets_rad = { A1 = -0.6, A2 = -1.3963, A3 = 1.9 }\ndwell_s = 0.2\n')
    path = tmp_path / f"{timing}.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def time_optimal(tmp_path_factory):
    study = energyopt.load_study(_path_study(tmp_path_factory.mktemp("path")))
    return study, energyopt.simulate(study)


def test_time_optimal_path_respects_every_limit_in_closed_loop(time_optimal):
    study, result = time_optimal
    assert result.summary()["faults"] == []
    move = result.time_s <= result.move_ends_s[0]
    active = []
    for k, axis in enumerate(study.axes):
        v = result.velocity[move, k]
        a = np.gradient(v, result.step_s)
        assert np.max(np.abs(v)) <= axis.max_velocity
        assert np.max(np.abs(a)) <= axis.max_acceleration
        torque_limit = axis.drivetrain.torque_limit_nm
        assert np.max(np.abs(result.torque_nm[move, k])) <= torque_limit
        active.append(max(np.max(np.abs(v)) / axis.max_velocity, np.max(np.abs(a)) / axis.max_acceleration,
                          np.max(np.abs(result.torque_nm[move, k])) / torque_limit))
    # time-optimal: a limit is nearly reached (TOPP-RA plans at 90-97 % of them), else it could be faster
    assert max(active) >= 0.85


def test_the_path_passes_through_every_waypoint(time_optimal):
    study, result = time_optimal
    q = result.position
    for w in WAYPOINTS:
        assert np.min(np.linalg.norm(q - np.array(w), axis=1)) <= 2e-3
    # and the energy books close on a streamed move too
    s = result.summary()
    for a in s["axes"].values():
        assert a["energy_j"] == pytest.approx(sum(a[k] for k in ("mechanical_energy_j", "copper_loss_j", "iron_loss_j",
                                                                  "friction_loss_j", "gear_loss_j", "inverter_loss_j",
                                                                  "magnetic_energy_change_j")), rel=1e-9)


def test_uniform_timing_takes_its_duration_and_costs_no_more_peak_current(tmp_path, time_optimal):
    study, fast = time_optimal
    optimal_move = fast.move_ends_s[0] - fast.move_starts_s[0]
    slow_study = energyopt.load_study(_path_study(tmp_path, "uniform", "duration_s = 2.0\n"))
    slow = energyopt.simulate(slow_study)
    stream = slow_study.moves[0].setpoints()
    # duration_s is the streamed length (stretched timing plus the jerk smoothing); the drive adds its latency
    assert slow.move_ends_s[0] - slow.move_starts_s[0] == pytest.approx(stream.duration)
    assert stream.duration - stream.latency_s == pytest.approx(2.0, abs=slow_study.simulation.bus_cycle_s)
    assert stream.duration > optimal_move
    assert slow.summary()["faults"] == []
    # over the path move itself (the positioning move back is the same in both), slower needs less current
    def peak(result):
        during = (result.time_s >= result.move_starts_s[0]) & (result.time_s <= result.move_ends_s[0])
        return np.max(np.abs(result.current_a[during]), axis=0)
    assert np.all(peak(slow) < peak(fast))


@pytest.mark.parametrize("change, phrase", [
    (dict(waypoints=[[0.0, -1.3963, 1.9]] + WAYPOINTS[1:]), "starts where its axes are"),
    (dict(waypoints=[WAYPOINTS[0], [0.1, 0.2]]), "3 positions"),
    (dict(waypoints=[WAYPOINTS[0], [0.1, -1.0, 9.0]]), "joint limits"),
    (dict(waypoints=[WAYPOINTS[0], WAYPOINTS[0], WAYPOINTS[1]]), "distinct consecutive waypoints"),
    (dict(timing="uniform", extra="duration_s = 0.1\n"), "at least the time-optimal"),
    (dict(timing="uniform"), "duration_s: missing"),
    (dict(extra="duration_s = 3.0\n"), "only a uniform or energy-optimal timing"),
    (dict(timing="energy-optimal"), "duration_s: missing"),
    (dict(timing="energy-optimal", extra="duration_s = 0.1\n"), "at least the time-optimal"),
    (dict(timing="fastest"), "allowed: 'time-optimal', 'uniform', 'energy-optimal'"),
])
def test_bad_path_moves_are_clear_errors(tmp_path, capsys, change, phrase):
    study = _path_study(tmp_path, **change)
    assert main(["simulate", str(study), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "moves[0]" in err and phrase in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_energy_optimal_timing_matches_the_closed_form_minimum_copper_motion(tmp_path):
    """Pure inertia, copper loss only, rest to rest in T: the optimum is the cubic position profile with
    linear acceleration, whose copper energy is k J^2 12 D^2 / T^3 (k = 3R / (K_T N)^2)."""
    import toppra as ta
    from conftest import IDEAL_GEAR, LOSSLESS_MOTOR, single_axis_document, write_study
    from energyopt.motion.energy_timing import energy_optimal_sd
    from energyopt.motion.path_moves import GRID_POINTS
    no_inverter = {"igbt_threshold_voltage_v": 0.0, "diode_threshold_voltage_v": 0.0, "igbt_slope_resistance_ohm": 0.0,
                   "diode_slope_resistance_ohm": 0.0, "switching_energy_j": 0.0, "recovery_energy_j": 0.0}
    doc = single_axis_document("flywheel", "shaft", 0.0, [], motor_overrides=LOSSLESS_MOTOR, gearbox_overrides=IDEAL_GEAR,
                               inverter_overrides=no_inverter, max_velocity_rad_s=20.0, max_acceleration_rad_s2=100.0)
    study = energyopt.load_study(write_study(tmp_path, doc))
    axis, mech = study.axes[0], study.mechanics
    distance, duration = 6.0, 1.0
    path = ta.SplineInterpolator(np.array([0.0, 1.0]), np.array([[0.0], [distance]]))
    grid = np.linspace(0.0, 1.0, GRID_POINTS + 1)
    sd = energy_optimal_sd("test", "path", path, grid, duration, lambda q, v, a: mech.inverse_dynamics(q, v, a)[0],
                           [axis], np.array([20.0]), np.array([100.0]), np.array([1e3]), 1.0)
    dt = 2.0 * np.diff(grid) / (sd[:-1] + sd[1:])
    acceleration = np.diff(distance * sd) / dt                     # joint acceleration per interval
    J = mech.mass_matrix(np.zeros(1))[0, 0]
    motor = axis.drivetrain.motor
    k = 3.0 * motor.phase_resistance_ohm / (motor.torque_constant_nm_per_a * axis.drivetrain.gearbox.gear_ratio) ** 2
    found = k * np.sum((J * acceleration) ** 2 * dt)
    assert np.sum(dt) == pytest.approx(duration, rel=1e-3)
    assert found == pytest.approx(k * J ** 2 * 12.0 * distance ** 2 / duration ** 3, rel=0.01)
    # and the acceleration is linear in time: +6D/T^2 at the start, -6D/T^2 at the end
    t_mid = np.cumsum(dt) - 0.5 * dt
    slope, intercept = np.polyfit(t_mid, acceleration, 1)
    assert intercept == pytest.approx(6 * distance / duration ** 2, rel=0.02)
    assert slope == pytest.approx(-12 * distance / duration ** 3, rel=0.02)


def test_energy_optimal_timing_costs_no_more_than_uniform_at_equal_duration_in_closed_loop(tmp_path):
    uniform = energyopt.simulate(energyopt.load_study(_path_study(tmp_path, "uniform", "duration_s = 2.0\n")))
    optimal = energyopt.simulate(energyopt.load_study(_path_study(tmp_path, "energy-optimal", "duration_s = 2.0\n")))
    a, b = uniform.summary(), optimal.summary()
    assert b["faults"] == [] and b["duration_s"] == pytest.approx(a["duration_s"], abs=0.005)
    assert b["total_grid_energy_j"] <= a["total_grid_energy_j"]
    assert b["total_energy_j"] <= a["total_energy_j"]


def _clipped_grid_energy(result, move: int = 0) -> float:
    """DC-side energy of a move when the link returns no braking energy: the axes' net DC power, summed,
    clipped at zero, integrated over the move [J] (what the diode-supplied link draws, without storage)."""
    i0, i1 = (int(round(t / result.step_s)) for t in (result.move_starts_s[move], result.move_ends_s[move]))
    return float(np.sum(np.maximum(result.power_w[i0 + 1:i1 + 1].sum(axis=1), 0.0)) * result.step_s)


@pytest.mark.parametrize("duration", [1.8, 2.6])
def test_the_convex_programs_predicted_energy_is_within_3_percent_of_the_closed_loop(tmp_path, duration):
    """The KR10 path on its diode-supplied link (no regeneration credited), three axes under gravity: the
    program's own energy model of its solution against the closed-loop re-simulation of the stream it gives,
    both for the same motion, so every approximation of the program (and of its timing grid) shows."""
    from energyopt.motion.path_moves import path_stream
    from energyopt.model.bus import regeneration_credit_and_voltage
    study = energyopt.load_study(_path_study(tmp_path, "energy-optimal", f"duration_s = {duration}\n"))
    result = energyopt.simulate(study)
    assert result.summary()["faults"] == []
    _, info = path_stream("test", "path", study.axis_names, [0, 1, 2], result.position[0], np.array(WAYPOINTS),
                          "energy-optimal", duration, study.mechanics, list(study.axes), study.simulation.bus_cycle_s,
                          *regeneration_credit_and_voltage(study.buses, "A1"))
    assert regeneration_credit_and_voltage(study.buses, "A1")[0] == 0.0 and info["predicted"]["regeneration_lost_j"] > 5.0
    assert info["predicted"]["energy_j"] == pytest.approx(_clipped_grid_energy(result), rel=0.03)


def test_loading_a_study_plans_no_path_and_equal_paths_are_planned_once(tmp_path, monkeypatch):
    """load_study reads and checks a path move but solves nothing; the stream is planned when a run needs
    it, once per content: a second study with the same path move (another file) reuses it, a changed
    waypoint does not."""
    import energyopt.motion.path_moves as path_moves
    calls = []
    real = path_moves.path_stream
    monkeypatch.setattr(path_moves, "_PLANNED", {})
    monkeypatch.setattr(path_moves, "path_stream", lambda *a, **k: calls.append(a[5].copy()) or real(*a, **k))
    first = energyopt.load_study(_path_study(tmp_path))
    again = energyopt.load_study(_path_study(tmp_path))
    assert calls == []
    stream = first.moves[0].setpoints()
    assert len(calls) == 1 and again.moves[0].setpoints() is stream
    assert np.allclose(stream.values[-1], WAYPOINTS[-1], atol=1e-12)
    assert first.moves[0].targets == dict(zip(("A1", "A2", "A3"), WAYPOINTS[-1]))
    other = tmp_path / "other"
    other.mkdir()
    changed = WAYPOINTS[:-1] + [[0.8, -0.7, 1.45]]
    energyopt.load_study(_path_study(other, waypoints=changed)).moves[0].setpoints()
    assert len(calls) == 2 and np.allclose(calls[1][-1], changed[-1])
