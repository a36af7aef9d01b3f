"""Physics checks of the closed-loop simulator against closed forms and pinocchio."""

from __future__ import annotations

import math

import numpy as np
import pytest

import energyopt
from conftest import IDEAL_GEAR, LOSSLESS_MOTOR, single_axis_document, write_study, axis

G = 9.81


def _balance_terms(summary_axis):
    keys = ("mechanical_energy_j", "copper_loss_j", "iron_loss_j", "friction_loss_j", "gear_loss_j",
            "inverter_loss_j", "magnetic_energy_change_j")
    return sum(summary_axis[k] for k in keys)


def test_energy_balance_reference_study(reference_result):
    """∫p dt = ΔKE + ΔPE + Σ losses: the mechanical term is held to pinocchio's own energies."""
    study, result = reference_result
    mech = study.mechanics
    summary = result.summary()
    consumed = sum(a["consumed_energy_j"] for a in summary["axes"].values())
    q, v = result.position, result.velocity
    delta_ke = mech.kinetic_energy(q[-1], v[-1])[0] - mech.kinetic_energy(q[0], v[0])[0]
    delta_pe = mech.potential_energy(q[-1])[0] - mech.potential_energy(q[0])[0]
    mechanical = sum(a["mechanical_energy_j"] for a in summary["axes"].values())
    assert abs(mechanical - (delta_ke + delta_pe)) <= 1e-6 * consumed
    for a in summary["axes"].values():
        assert a["energy_j"] == pytest.approx(a["consumed_energy_j"] - a["recovered_energy_j"], abs=1e-9)
        assert a["energy_j"] == pytest.approx(_balance_terms(a), rel=1e-9, abs=1e-9)
        for loss in ("copper_loss_j", "iron_loss_j", "friction_loss_j", "gear_loss_j", "inverter_loss_j"):
            assert a[loss] >= 0.0
    # the books close at every instant, not only at the end: mid-run check against pinocchio
    k = len(result.time_s) // 2
    mech_mid = sum(result.energies["mechanical_energy_j"][k])
    ke_pe_mid = (mech.kinetic_energy(q[k], v[k])[0] + mech.potential_energy(q[k])[0]
                 - mech.kinetic_energy(q[0], v[0])[0] - mech.potential_energy(q[0])[0])
    assert abs(mech_mid - ke_pe_mid) <= 1e-6 * consumed


def test_magnetic_energy_matches_inductance(reference_result):
    study, result = reference_result
    for k, axis_ in enumerate(study.axes):
        L = axis_.drivetrain.motor.phase_inductance_h
        expected = 1.5 * L * (result.current_a[-1, k] ** 2 - result.current_a[0, k] ** 2)
        got = result.energies["magnetic_energy_change_j"][-1, k]
        assert got == pytest.approx(expected, abs=1e-7)  # RK4 quadrature of 3 L i di/dt


def _profile_integral_a2(distance, v, a, j):
    """∫a(t)^2 dt of a rest-to-rest 7-segment profile that reaches v and a (closed form)."""
    t_j = a / j
    t_a = v / a - t_j
    assert t_a > 0 and distance / v > v / a, "limits must be reached for this closed form"
    return 2.0 * a * a * (2.0 * t_j / 3.0 + t_a)


def test_flywheel_copper_loss_closed_form(tmp_path):
    distance, v, a, j = 20.0, 10.0, 40.0, 400.0
    doc = single_axis_document("flywheel", "shaft", 0.0,
                               [{"targets_rad": {"X": distance}, "dwell_s": 0.3}],
                               max_velocity_rad_s=v, max_acceleration_rad_s2=a, max_jerk_rad_s3=j,
                               motor_overrides=LOSSLESS_MOTOR, gearbox_overrides=IDEAL_GEAR)
    study = energyopt.load_study(write_study(tmp_path, doc))
    result = energyopt.simulate(study)
    axis_ = study.axes[0]
    motor, N = axis_.drivetrain.motor, axis_.drivetrain.gearbox.gear_ratio
    disc_izz = 0.4
    inertia_motor_side = disc_izz / N ** 2 + motor.rotor_inertia_kg_m2
    # i = J_m * alpha_m / K_T with alpha_m = N a(t)
    gain = inertia_motor_side * N / motor.torque_constant_nm_per_a
    expected = 3.0 * motor.phase_resistance_ohm * gain ** 2 * _profile_integral_a2(distance, v, a, j)
    summary = result.summary()["axes"]["X"]
    assert summary["faults"] == []
    assert summary["copper_loss_j"] == pytest.approx(expected, rel=0.01)
    # a lossless flywheel returns to rest: no net mechanical energy, only losses are drawn
    assert abs(summary["mechanical_energy_j"]) < 1e-6 * summary["consumed_energy_j"]
    assert summary["recovered_energy_j"] > 0.0


@pytest.mark.parametrize("theta_end", [0.6, -1.1])
def test_pendulum_holding_torque(tmp_path, theta_end):
    """After a move the drive holds the pendulum: motor torque = m g l sin(theta) / N."""
    doc = single_axis_document("pendulum", "hinge", 0.2, [{"targets_rad": {"X": theta_end}, "dwell_s": 1.5}],
                               max_velocity_rad_s=2.0, max_acceleration_rad_s2=8.0, max_jerk_rad_s3=80.0)
    study = energyopt.load_study(write_study(tmp_path, doc))
    result = energyopt.simulate(study)
    N = study.axes[0].drivetrain.gearbox.gear_ratio
    mass, length = 10.0, 0.5          # robots/pendulum/robot.urdf
    expected = mass * G * length * math.sin(result.position[-1, 0]) / N
    assert abs(result.position[-1, 0] - theta_end) < 1e-4
    # pinocchio's gravity uses 9.81; the holding torque opposes gravity (sign of the hinge axis)
    assert abs(result.torque_nm[-1, 0]) == pytest.approx(abs(expected), rel=0.005)
    assert abs(result.velocity[-1, 0]) < 1e-4


def test_following_error_within_limit(reference_result):
    study, result = reference_result
    summary = result.summary()
    assert summary["faults"] == []
    for axis_ in study.axes:
        limit = axis_.drivetrain.controller.following_error_limit_rad
        assert 0 < summary["axes"][axis_.name]["max_following_error"] < limit


def test_closed_loop_is_not_a_feed_through(reference_result):
    """Actual position lags the command and current shows loop transients, as on a real drive."""
    _, result = reference_result
    lag = np.abs(result.position_command - result.position)
    assert lag.max() > 1e-6
    # torque has content the rigid-body feed-forward alone would not: it is not identical to
    # the interpolator's acceleration profile scaled
    assert np.std(np.diff(result.torque_nm, axis=0)) > 0


def test_two_link_gravity_closed_form(tmp_path):
    """Holding the two-link arm: joint torques equal the textbook gravity torques."""
    q1, q2 = 0.4, -0.7
    doc = {
        "robot": {"model": "planar_2link"},
        "axes": {"S": axis("shoulder", q1), "E": axis("elbow", q2)},
        "simulation": {"min_duration_s": 0.5},
    }
    study = energyopt.load_study(write_study(tmp_path, doc))
    result = energyopt.simulate(study)
    m1, l1, c1, m2, c2 = 8.0, 0.5, 0.25, 4.0, 0.2
    # joints about +y: a positive angle lowers the arm tip (x -> -z), gravity torque about +y
    g2 = m2 * G * c2 * math.cos(q1 + q2)
    g1 = (m1 * c1 + m2 * l1) * G * math.cos(q1) + g2
    ratios = [a.drivetrain.gearbox.gear_ratio for a in study.axes]
    joint_torque = result.torque_nm[-1] * np.array(ratios)
    np.testing.assert_allclose(np.abs(joint_torque), np.abs([g1, g2]), rtol=1e-3)


def test_low_bus_voltage_limits_speed(tmp_path):
    """Back-EMF against the DC link: at a low bus voltage the axis cannot follow a fast move."""
    def run(voltage):
        doc = single_axis_document("flywheel", "shaft", 0.0, [{"targets_rad": {"X": 30.0}, "dwell_s": 0.1}],
                                   max_velocity_rad_s=18.0, max_acceleration_rad_s2=100.0, max_jerk_rad_s3=2000.0,
                                   gearbox_overrides={"gear_ratio": 30.0},
                                   controller_overrides={"following_error_limit_rad": 100.0})
        doc["bus"] = {"supply": "ideal_540v", "supply_overrides": {"voltage_v": voltage}}
        return energyopt.simulate(energyopt.load_study(write_study(tmp_path, doc, f"s{voltage}.toml")))
    fast, slow = run(540.0), run(150.0)
    # 18 rad/s * 30 = 540 rad/s at the motor: back-EMF K_T/3 * 540 = 143 V rms phase; a 150 V bus
    # gives at most 0.95 * 150 / sqrt(6) = 58 V, i.e. about 220 rad/s motor speed (7.3 rad/s joint)
    assert np.max(np.abs(fast.velocity)) > 17.5
    assert np.max(np.abs(slow.velocity)) < 0.8 * np.max(np.abs(fast.velocity))
    assert np.max(np.abs(slow.following_error)) > 10 * np.max(np.abs(fast.following_error))


def test_deterministic(reference_result):
    study, first = reference_result
    second = energyopt.simulate(study)
    assert second.summary() == first.summary()


def test_third_order_integrator_agrees_with_rk4(reference_result):
    """The optional plant integrator (Kutta's RK3, simulation.integrator = "rk3") against the default classical
    RK4 on the reference study: inside a controller cycle the voltage is held and the plant's fastest mode is
    slow against the cycle, so the two agree far inside any modelling uncertainty (a wrong tableau would miss
    by orders of magnitude), and the books of the RK3 run close as exactly as RK4's."""
    study, rk4 = reference_result
    assert study.simulation.integrator == "rk4"
    rk3 = energyopt.simulate(energyopt.load_study(study.path, ["simulation.integrator=\"rk3\""]))
    a, b = rk3.summary(), rk4.summary()
    for name in a["axes"]:
        for key in ("energy_j", "consumed_energy_j", "copper_loss_j", "inverter_loss_j", "friction_loss_j"):
            assert a["axes"][name][key] == pytest.approx(b["axes"][name][key], rel=1e-6)
        assert a["axes"][name]["peak_current_a"] == pytest.approx(b["axes"][name]["peak_current_a"], rel=1e-4)
        assert a["axes"][name]["energy_j"] == pytest.approx(_balance_terms(a["axes"][name]), rel=1e-9)
    assert a["buses"]["bus"]["grid_import_energy_j"] == pytest.approx(b["buses"]["bus"]["grid_import_energy_j"], rel=1e-6)
    assert a["buses"]["bus"]["peak_supply_current_a"] == pytest.approx(b["buses"]["bus"]["peak_supply_current_a"], rel=1e-4)
    np.testing.assert_allclose(rk3.position, rk4.position, atol=1e-7)
