"""The sizing verdict (energyopt.sim.sizing) against hand calculations: a flywheel axis (robots/flywheel: a
0.4 kg m^2 disc behind a gear of 10, a lossless drive train) on a 7-segment jerk-limited move, whose torque is
J a / N with closed-form peak and rms; the first-order thermal model's periodic peak against its closed form;
the voltage-limited current plugged back into the voltage equation; ``energyopt simulate`` naming an axis over
100 %."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import tomli_w

import energyopt
from conftest import REFERENCE_STUDY
from energyopt.cli import main
from energyopt.sim.sizing import INERTIA_GUIDELINE, periodic_peak, sizing

DISC_KG_M2 = 0.4                       # robots/flywheel/robot.urdf: 20 kg, r 0.2 m
V, A, J = 10.0, 40.0, 400.0            # joint-side limits of the move [rad/s, rad/s^2, rad/s^3]
LOSSLESS = {"motor_overrides": {"coulomb_friction_nm": 0.0, "viscous_friction_nm_s_per_rad": 0.0,
                                "iron_hysteresis_coefficient_nm": 0.0, "iron_eddy_coefficient_nm_s_per_rad": 0.0},
            "gearbox_overrides": {"efficiency_forward": 1.0, "efficiency_backward": 1.0}}


@pytest.fixture(scope="module")
def flywheel(tmp_path_factory):
    path = tmp_path_factory.mktemp("sizing") / "flywheel.toml"
    path.write_text(tomli_w.dumps({
        "robot": {"model": "flywheel"},
        "axes": {"X": {"joint": "shaft", "motor": "msk050b_0600", "drive": "compact_servo_400v",
                       "initial_position_rad": 0.0, "max_velocity_rad_s": V, "max_acceleration_rad_s2": A,
                       "max_jerk_rad_s3": J, **LOSSLESS}},
        "simulation": {"start_delay_s": 0.05}, "moves": [{"targets_rad": {"X": 20.0}, "dwell_s": 0.3}]}))
    study = energyopt.load_study(path)
    result = energyopt.simulate(study)
    return study, result, {u.name: u for u in sizing(study, result)[0].limits}


def test_a_flywheels_peak_and_rms_torque_speed_current_and_inertia_ratio_are_the_closed_forms(flywheel):
    study, result, v = flywheel
    motor, N = study.axes[0].drivetrain.motor, study.axes[0].drivetrain.gearbox.gear_ratio
    inertia = DISC_KG_M2 + motor.rotor_inertia_kg_m2 * N ** 2          # joint side
    t_j, t_a = A / J, V / A - A / J
    integral_a2 = 2.0 * A * A * (2.0 * t_j / 3.0 + t_a)                # ∫a² of the 7-segment profile
    duration = result.time_s[-1]
    assert v["peak_torque"].value == pytest.approx(inertia * A / N, rel=0.02)
    assert v["rms_torque"].value == pytest.approx(inertia / N * math.sqrt(integral_a2 / duration), rel=0.01)
    assert v["rms_torque"].limit == pytest.approx(motor.continuous_torque_nm, rel=1e-12)    # no iron loss
    assert v["speed"].value == pytest.approx(V * N, rel=2e-3)
    assert v["speed"].limit == motor.max_speed_rad_s
    i_rms = inertia / (N * motor.torque_constant_nm_per_a) * math.sqrt(integral_a2 / duration)
    assert v["drive_rms_current"].value == pytest.approx(i_rms, rel=0.01)
    assert v["inertia_ratio"].value == pytest.approx(DISC_KG_M2 / N ** 2 / motor.rotor_inertia_kg_m2, rel=1e-9)
    assert v["inertia_ratio"].limit == INERTIA_GUIDELINE


def test_the_winding_rise_is_the_first_order_models_periodic_state(flywheel):
    """The flywheel's winding: copper loss (i / I_0)^2 of the continuous current's; with a thermal time constant
    of 900 s over a 2.7 s cycle the periodic state is the mean loss within a fraction of a per cent."""
    study, result, v = flywheel
    motor = study.axes[0].drivetrain.motor
    i0 = motor.continuous_torque_nm / motor.torque_constant_nm_per_a
    mean_loss = float(np.mean((result.current_a[:, 0] / i0) ** 2))
    assert v["winding_rise"].value == pytest.approx(mean_loss, rel=0.01)
    assert v["winding_rise"].value > mean_loss                       # the peak of the ripple, not the mean


def test_the_periodic_peak_of_a_square_wave_loss_is_its_closed_form():
    """tau theta' = p - theta, p = 1 for t_on of every period T: the periodic maximum is
    (1 - e^(-t_on/tau)) / (1 - e^(-T/tau))."""
    for tau, period, on in ((2.0, 1.0, 0.3), (0.2, 1.0, 0.5), (50.0, 2.0, 0.1)):
        h = 1e-4
        loss = np.zeros(int(round(period / h)))
        loss[:int(round(on / h))] = 1.0
        closed = (1 - math.exp(-on / tau)) / (1 - math.exp(-period / tau))
        assert periodic_peak(loss, h, tau) == pytest.approx(closed, rel=1e-9)


def test_the_voltage_limited_current_meets_the_voltage_equation():
    from energyopt.sim.sizing import current_at_voltage
    R, X, e, U = 1.6, np.array([0.0, 0.5, 3.0]), np.array([100.0, 200.0, 250.0]), np.array([300.0, 300.0, 300.0])
    for direction in (1.0, -1.0):
        i = current_at_voltage(R, X, e, np.full(3, direction), U)
        signed = direction * i
        assert np.sqrt((R * signed + e) ** 2 + (X * signed) ** 2) == pytest.approx(U, rel=1e-12)
    motoring = current_at_voltage(R, X, e, np.ones(3), U)
    braking = current_at_voltage(R, X, e, -np.ones(3), U)
    assert np.all(braking > motoring)                                 # the back-EMF helps a braking current


def test_simulate_prints_the_verdict_writes_it_and_names_an_axis_over_100_percent(tmp_path, capsys):
    """A2's rotor made 28 times lighter: its load-to-motor inertia ratio goes over the guideline, and the
    command names the axis and the limit; sizing.json holds the same figures."""
    out = tmp_path / "out"
    assert main(["simulate", str(REFERENCE_STUDY), "--out", str(out), "--no-plots", "--no-report",
                 "--set", "axes.A2.motor_overrides.rotor_inertia_kg_m2=1e-5"]) == 0
    printed = capsys.readouterr().out
    assert "sizing (utilisation of each limit, %)" in printed
    assert "over 100 %: A2 (inertia_ratio" in printed and "A3 (" not in printed
    verdict = json.loads((out / "sizing.json").read_text())
    assert verdict["A2"]["over"] == ["inertia_ratio"] and verdict["A3"]["over"] == []
    assert main(["simulate", str(REFERENCE_STUDY), "--out", str(tmp_path / "plain"), "--no-plots",
                 "--no-report"]) == 0
    assert "every axis within every limit" in capsys.readouterr().out


def test_a_flywheels_gear_output_torque_and_input_inertia_are_the_closed_forms(tmp_path):
    """A gear that states its input inertia and rated output torques: the disc's torque J_disc a passes the
    lossless gear whole (rms and peak against the ratings), and the gear's input inertia turns with the rotor
    (the motor's peak torque grows by J_gear N a)."""
    gear = {"input_inertia_kg_m2": 1.0e-4, "rated_output_torque_nm": 20.0, "peak_output_torque_nm": 40.0}
    path = tmp_path / "flywheel_gear.toml"
    path.write_text(tomli_w.dumps({
        "robot": {"model": "flywheel"},
        "axes": {"X": {"joint": "shaft", "motor": "msk050b_0600", "drive": "compact_servo_400v",
                       "initial_position_rad": 0.0, "max_velocity_rad_s": V, "max_acceleration_rad_s2": A,
                       "max_jerk_rad_s3": J, "motor_overrides": LOSSLESS["motor_overrides"],
                       "gearbox_overrides": {**LOSSLESS["gearbox_overrides"], **gear}}},
        "simulation": {"start_delay_s": 0.05}, "moves": [{"targets_rad": {"X": 20.0}, "dwell_s": 0.3}]}))
    study = energyopt.load_study(path)
    result = energyopt.simulate(study)
    v = {u.name: u for u in sizing(study, result)[0].limits}
    motor, N = study.axes[0].drivetrain.motor, study.axes[0].drivetrain.gearbox.gear_ratio
    t_j, t_a = A / J, V / A - A / J
    integral_a2 = 2.0 * A * A * (2.0 * t_j / 3.0 + t_a)
    duration = result.time_s[-1]
    assert v["gear_rms_torque"].value == pytest.approx(DISC_KG_M2 * math.sqrt(integral_a2 / duration), rel=0.01)
    assert v["gear_rms_torque"].limit == gear["rated_output_torque_nm"]
    assert v["gear_peak_torque"].value == pytest.approx(DISC_KG_M2 * A, rel=0.03)
    assert v["gear_peak_torque"].limit == gear["peak_output_torque_nm"]
    inertia = DISC_KG_M2 + (motor.rotor_inertia_kg_m2 + gear["input_inertia_kg_m2"]) * N ** 2
    assert v["peak_torque"].value == pytest.approx(inertia * A / N, rel=0.02)
    assert study.axes[0].drivetrain.reflected_inertia_kg_m2 == pytest.approx(inertia - DISC_KG_M2, rel=1e-12)
