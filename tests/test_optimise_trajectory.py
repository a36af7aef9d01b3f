"""Minimum-energy point-to-point trajectories (optimise --vary trajectory): closed form, gravity, limits in
closed loop, predicted against closed-loop energy, exact re-simulation, clear errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

import energyopt
from energyopt.report.optimisation import write_result
from conftest import IDEAL_GEAR, LOSSLESS_MOTOR, REFERENCE_STUDY, pendulum_document, single_axis_document, write_study
from energyopt.cli import main
from energyopt.errors import InputError
from energyopt.optimisers.core import cycle_energy
from energyopt.optimisers.trajectory import optimise_trajectory
from energyopt.sim.setup import axis_parameters
from energyopt.study import initial_positions
from energyopt.optimisers.trajectory_problem import minimum_energy_trajectory, shortest_duration

NO_INVERTER_LOSS = {"igbt_threshold_voltage_v": 0.0, "diode_threshold_voltage_v": 0.0, "igbt_slope_resistance_ohm": 0.0,
                    "diode_slope_resistance_ohm": 0.0, "switching_energy_j": 0.0, "recovery_energy_j": 0.0}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("trajectory")
    study = energyopt.load_study(REFERENCE_STUDY)
    result = optimise_trajectory(study)
    write_result(result, out)
    return study, result, out


def test_flywheel_with_copper_loss_only_finds_the_closed_form_minimum(tmp_path):
    """Pure inertia, copper loss only, rest to rest in T: the least copper energy is k J^2 12 D^2 / T^3 (cubic
    position, linear acceleration; k = 3R / (K_T N)^2). The problem starts and ends at zero acceleration with
    a bounded jerk, which the cubic does not: a jerk limit far above the cubic's needs and 2.5 ms intervals
    (the ramp from zero acceleration over the first interval costs about h / T of the energy)."""
    distance, duration = 6.0, 1.0
    doc = single_axis_document("flywheel", "shaft", 0.0, [{"targets_rad": {"X": distance}, "dwell_s": 0.1}],
                               motor_overrides=LOSSLESS_MOTOR, gearbox_overrides=IDEAL_GEAR,
                               inverter_overrides=NO_INVERTER_LOSS, max_velocity_rad_s=20.0,
                               max_acceleration_rad_s2=200.0, max_jerk_rad_s3=1e5)
    study = energyopt.load_study(write_study(tmp_path, doc))
    solution = minimum_energy_trajectory(study, 0, initial_positions(study), duration, axis_parameters(study),
                                         interval_s=0.0025)
    assert solution.status == "Solve_Succeeded" and solution.t[-1] == pytest.approx(duration, rel=1e-6)
    # copper energy of the solution, exactly: a is linear over each interval
    h = np.diff(solution.t)[:, None]
    a0, a1 = solution.acceleration[:-1], solution.acceleration[1:]
    integral_a2 = float(np.sum(h * (a0 * a0 + a0 * a1 + a1 * a1) / 3.0))
    J = study.mechanics.mass_matrix(np.zeros(1))[0, 0]
    motor = study.axes[0].drivetrain.motor
    k = 3.0 * motor.phase_resistance_ohm / (motor.torque_constant_nm_per_a * study.axes[0].drivetrain.gearbox.gear_ratio) ** 2
    assert k * J ** 2 * integral_a2 == pytest.approx(k * J ** 2 * 12.0 * distance ** 2 / duration ** 3, rel=0.01)
    # the acceleration falls linearly from +6D/T^2 to -6D/T^2 away from the ends
    inner = (solution.t > 0.1) & (solution.t < 0.9)
    slope, intercept = np.polyfit(solution.t[inner], solution.acceleration[inner, 0], 1)
    assert slope == pytest.approx(-12.0 * distance / duration ** 3, rel=0.02)
    assert intercept == pytest.approx(6.0 * distance / duration ** 2, rel=0.02)


def test_on_a_pendulum_the_trajectory_uses_gravity_and_costs_less_than_ruckig_at_equal_duration(tmp_path):
    doc = pendulum_document("pendulum_trajectory", dwells=(0.5, 0.5))
    for move in doc["moves"]:
        move["min_dwell_s"] = 0.1
    study = energyopt.load_study(write_study(tmp_path, doc))
    result = optimise_trajectory(study)
    candidates = result.stats["candidates"]
    # "uniform" is the drive's ruckig profile slowed into the same time: equal duration, closed loop
    assert candidates["trajectory"]["duration_s"] == pytest.approx(candidates["uniform"]["duration_s"])
    assert candidates["trajectory"]["cycle_energy_j"] < candidates["uniform"]["cycle_energy_j"]
    assert result.stats["chosen"] == "trajectory"


def test_reference_optimum_respects_every_limit_in_closed_loop(reference):
    study, result, _ = reference
    assert result.stats["chosen"] == "trajectory"
    r = result.optimised
    assert r.summary()["faults"] == []
    for k, axis in enumerate(study.axes):
        dt = axis.drivetrain
        assert np.max(np.abs(r.velocity[:, k])) <= axis.max_velocity
        assert np.max(np.abs(r.current_a[:, k])) <= dt.current_limit_a
        assert np.max(np.abs(r.torque_nm[:, k])) <= dt.torque_limit_nm
        assert study.mechanics.lower_limits[k] <= np.min(r.position[:, k])
        assert np.max(r.position[:, k]) <= study.mechanics.upper_limits[k]
        acceleration = np.gradient(r.velocity[:, k], r.step_s)
        assert np.max(np.abs(acceleration)) <= axis.max_acceleration


def test_reference_optimum_costs_less_than_the_uniform_stretch_and_its_prediction_holds(reference):
    _, result, _ = reference
    candidates = result.stats["candidates"]
    assert candidates["trajectory"]["cycle_energy_j"] < candidates["uniform"]["cycle_energy_j"] \
        < candidates["baseline"]["cycle_energy_j"]
    for move in result.stats["trajectory"]:
        assert move["status"] == "Solve_Succeeded"
        assert move["predicted_energy_j"] == pytest.approx(move["closed_loop_energy_j"], rel=0.03)
        assert move["predicted_energy_j"] < move["warm_start_energy_j"]


def test_reference_optimum_re_simulates_exactly_from_its_files(reference):
    _, result, out = reference
    again = energyopt.simulate(energyopt.load_study(out / "optimised_study.toml"))
    assert cycle_energy(again.summary()) == pytest.approx(cycle_energy(result.optimised.summary()), rel=1e-12)
    written = json.loads((out / "optimisation.json").read_text())
    assert written["vary"] == "trajectory" and len(written["solver"]["trajectory"]) == 2
    assert (out / "trajectories.png").stat().st_size > 10_000


def test_a_duration_below_the_shortest_motion_is_a_clear_error_naming_it(tmp_path, capsys):
    study = energyopt.load_study(REFERENCE_STUDY)
    start = initial_positions(study)
    shortest = shortest_duration(start, np.array([-1.3963, 1.8326]), study.axes)
    with pytest.raises(InputError, match=f"at least {shortest:.4f} s"):
        minimum_energy_trajectory(study, 0, start, 0.5 * shortest, axis_parameters(study))
    # from the CLI: no spare dwell, so the moves keep the full-limit duration the optimiser's shares cannot meet
    doc = pendulum_document("pendulum_no_spare")
    path = write_study(tmp_path, doc)
    assert main(["optimise", str(path), "--vary", "trajectory", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "moves[0]" in err and "at least" in err and "shortest" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args, phrase", [
    (["--moves", "x"], "--moves"),
    (["--moves", "7"], "names move 7"),
    (["--vary", "limits", "--moves", "0"], "--vary limits does not take this option"),
])
def test_trajectory_optimiser_input_errors(tmp_path, capsys, args, phrase):
    path = write_study(tmp_path, pendulum_document("pendulum_errors", dwells=(0.5, 0.5)))
    argv = ["optimise", str(path), "--out", str(tmp_path / "out")] + (args if "--vary" in args else
                                                                       ["--vary", "trajectory"] + args)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert phrase in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
