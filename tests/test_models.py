"""Model pieces held to independent implementations: pinocchio, ruckig, closed forms."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from ruckig import InputParameter, Ruckig, Trajectory

import energyopt
from conftest import REPO, single_axis_document, write_study
from energyopt.motion.interpolator import Move, _sample_profile, plan
from energyopt.model.losses import NUMPY, derived_parameters, gear_input_torque, gear_transmission, inverter_loss, smooth_sign
from energyopt.model.mechanics import Mechanics, Payload, load_urdf
from energyopt.model.symbolic_dynamics import SymbolicDynamics

KR10 = REPO / "robots" / "kr10_r1100_2" / "robot.urdf"


@pytest.mark.parametrize("actuated", [["joint_2", "joint_3"], [f"joint_{k}" for k in range(1, 7)]])
def test_symbolic_dynamics_matches_pinocchio(actuated):
    full = load_urdf(KR10)
    armature = {j: 0.1 * (k + 1) for k, j in enumerate(actuated)}
    mech = Mechanics(full, actuated, {"joint_5": 0.4} if "joint_5" not in actuated else {}, armature,
                     Payload("tool0", 7.0, (0.01, 0.0, 0.1), (0.03, 0.02, 0.01)), "test")
    aba, terms = SymbolicDynamics(mech.model).functions()
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, mech.n)
        v = rng.uniform(-2, 2, mech.n)
        tau = rng.uniform(-50, 50, mech.n)
        expected = pin.aba(mech.model, mech.data, q, v, tau)
        np.testing.assert_allclose(np.array(aba(q, v, tau)).ravel(), expected, rtol=1e-9, atol=1e-9)
        M, b = terms(q, v)
        np.testing.assert_allclose(np.array(M), mech.mass_matrix(q), atol=1e-10)
        np.testing.assert_allclose(np.array(b).ravel(), pin.rnea(mech.model, mech.data, q, v, np.zeros(mech.n)),
                                   atol=1e-9)


def test_locked_joints_and_payload_change_gravity():
    full = load_urdf(KR10)
    q = np.array([-1.0, 1.5])
    bare = Mechanics(full, ["joint_2", "joint_3"], {}, {}, None, "t")
    loaded = Mechanics(full, ["joint_2", "joint_3"], {}, {}, Payload("tool0", 10.0), "t")
    # 10 kg more at the flange needs more holding torque on both axes
    assert np.all(np.abs(loaded.gravity_torque(q)) > np.abs(bare.gravity_torque(q)))
    # the payload's share of joint 3's gravity torque is ((r_tool - r_joint) x m g) . axis (statics)
    model = bare.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    tool = data.oMf[model.getFrameId("tool0")].translation
    joint = data.oMi[model.getJointId("joint_3")]
    axis_world = joint.rotation @ np.array([0.0, 0.0, 1.0])
    moment = np.cross(tool - joint.translation, np.array([0.0, 0.0, -10.0 * 9.81])) @ axis_world
    extra = loaded.gravity_torque(q)[1] - bare.gravity_torque(q)[1]
    assert extra == pytest.approx(-moment, rel=1e-9)  # holding torque opposes the load's moment


def test_interpolator_sampling_matches_ruckig():
    inp = InputParameter(2)
    inp.current_position = [0.0, 1.0]
    inp.target_position = [1.2, -0.3]
    inp.max_velocity = [1.5, 2.0]
    inp.max_acceleration = [4.0, 5.0]
    inp.max_jerk = [40.0, 30.0]
    traj = Trajectory(2)
    Ruckig(2).calculate(inp, traj)
    t = np.linspace(0, traj.duration, 777)
    for dof in range(2):
        p, v, a = _sample_profile(traj.profiles[0][dof], t)
        ref = np.array([[x[dof] for x in traj.at_time(tk)] for tk in t])
        np.testing.assert_allclose(p, ref[:, 0], atol=1e-12)
        np.testing.assert_allclose(v, ref[:, 1], atol=1e-12)
        np.testing.assert_allclose(a, ref[:, 2], atol=1e-9)


def test_moves_start_on_bus_cycles_and_wait_for_target_reached():
    move = Move({"a": 0.5}, {"a": 1.0}, {"a": 3.0}, {"a": 30.0}, dwell_s=0.0131)
    ref = plan(["a"], np.zeros(1), [move, Move({"a": 0.0}, {"a": 1.0}, {"a": 3.0}, {"a": 30.0})],
               start_delay_s=0.0105, bus_cycle_s=0.004, sample_s=0.0005)
    starts = np.array(ref.move_starts_s)
    assert np.allclose(starts / 0.004, np.round(starts / 0.004))
    assert starts[0] == pytest.approx(0.012)
    # the second command follows the first move's end, read at a bus cycle, plus the dwell
    assert starts[1] >= ref.move_ends_s[0] + 0.0131 - 1e-12
    assert starts[1] - (ref.move_ends_s[0] + 0.0131) < 2 * 0.004


def test_inverter_loss_matches_sinusoidal_average():
    """The rotation-averaged formula equals the time average of instantaneous device losses."""
    p = {"igbt_v0": 0.9, "igbt_r": 0.06, "diode_v0": 0.8, "diode_r": 0.045, "switching_frequency_hz": 0.0,
         "switching_energy_j": 0.0, "switching_reference_current_a": 15.0, "switching_reference_voltage_v": 600.0,
         "switching_voltage_exponent": 1.3, "standby_power_w": 0.0}
    p.update(derived_parameters(p))
    i_rms, u_q, u_dc = 6.0, 150.0, 540.0
    analytic = inverter_loss(NUMPY, np.array(i_rms), np.array(u_q), np.array(0.0), u_dc, 1.0, p)
    # instantaneous leg model: duty d = (1 + m sin) / 2 of the upper switch; the device in the
    # current's forward direction conducts with duty d (transistor) or 1 - d (diode)
    theta = np.linspace(0, 2 * np.pi, 200001)[:-1]
    i_hat, m = np.sqrt(2) * i_rms, np.sqrt(2) * u_q / (u_dc / 2)
    total = 0.0
    for shift in (0.0, 2 * np.pi / 3, 4 * np.pi / 3):
        i = i_hat * np.sin(theta - shift)
        d = 0.5 * (1 + m * np.sin(theta - shift))
        duty_t = np.where(i > 0, d, 1 - d)
        ai = np.abs(i)
        total += np.mean(duty_t * (0.9 * ai + 0.06 * ai ** 2) + (1 - duty_t) * (0.8 * ai + 0.045 * ai ** 2))
    assert float(analytic) == pytest.approx(total, rel=1e-4)


def test_fault_following_error_stops_axis(tmp_path):
    doc = single_axis_document("pendulum", "hinge", 0.0, [{"targets_rad": {"X": 1.0}, "dwell_s": 1.0}],
                               max_velocity_rad_s=3.0, max_acceleration_rad_s2=30.0, max_jerk_rad_s3=3000.0,
                               controller_overrides={"following_error_limit_rad": 1e-5})
    result = energyopt.simulate(energyopt.load_study(write_study(tmp_path, doc)))
    faults = result.summary()["axes"]["X"]["faults"]
    assert len(faults) == 1 and faults[0]["cause"] == "following_error"
    t_fault = faults[0]["time_s"]
    assert 0.05 <= t_fault < 0.2
    # error reaction: braking ramp to standstill, the axis stays in the fault state
    assert result.drive_state[-1, 0] == 3
    assert abs(result.velocity[-1, 0]) < 1e-3
    assert abs(result.position[-1, 0] - 1.0) > 0.2


def test_fault_i2t_overload(tmp_path):
    doc = single_axis_document("pendulum", "hinge", 1.2, [], inverter_overrides={"overload_time_constant_s": 0.05,
                                                                                 "continuous_current_a": 0.2})
    doc["simulation"]["min_duration_s"] = 1.0
    result = energyopt.simulate(energyopt.load_study(write_study(tmp_path, doc)))
    faults = result.summary()["axes"]["X"]["faults"]
    assert [f["cause"] for f in faults] == ["overload_i2t"]
    # holding current i0 = m g l sin(q)/(N K_T): (i0/0.2)^2 (1 - e^(-t/tau)) crosses 1 at a known time
    i0 = 10 * 9.81 * 0.5 * np.sin(1.2) / 50 / 0.7939
    expected = -0.05 * np.log(1 - (0.2 / i0) ** 2)
    assert faults[0]["time_s"] == pytest.approx(expected, abs=0.0015)


def test_user_model_misses_inverter_losses_most_at_high_torque_low_speed(tmp_path):
    """Seed finding: drive model minus user model (ω τ + I²R) is the inverter loss, whose share is largest
    when the motor works hard at low speed."""
    def share(load_kg, v):
        doc = single_axis_document("pendulum", "hinge", -0.3, [{"targets_rad": {"X": 0.3}, "dwell_s": 0.05}],
                                   max_velocity_rad_s=v, max_acceleration_rad_s2=10.0, max_jerk_rad_s3=100.0,
                                   gearbox_overrides={"gear_ratio": 50.0})
        doc["robot"]["payload"] = {"frame": "tip", "mass_kg": load_kg}
        s = energyopt.simulate(energyopt.load_study(write_study(tmp_path, doc, f"s{load_kg}_{v}.toml"))).summary()
        a = s["axes"]["X"]
        assert a["energy_j"] - a["user_model_energy_j"] == pytest.approx(
            a["inverter_loss_j"] + a["magnetic_energy_change_j"], rel=1e-9)
        return (a["energy_j"] - a["user_model_energy_j"]) / a["energy_j"]
    assert share(30.0, 0.3) > share(0.0, 2.0)


def test_fast_tier_gear_inversion_inverts_the_gear_model():
    """The fast tier's inverse gear gives back exactly the shaft torque the closed loop's gear model used."""
    rng = np.random.default_rng(4)
    p = {"gear_ratio": np.full(1000, -120.0), "efficiency_forward": 0.83, "efficiency_backward": 0.78,
         "joint_coulomb_nm": 1.5, "joint_viscous_nm_s": 0.7}
    p.update(derived_parameters(p))
    shaft = rng.uniform(-9, 9, 1000)
    speed = rng.uniform(-2, 2, 1000) * (rng.random(1000) > 0.1)   # some exactly at standstill
    sign = smooth_sign(NUMPY, speed * 120.0)
    transmitted, gear_loss, friction = gear_transmission(NUMPY, shaft, speed, sign, p)
    joint = transmitted - gear_loss - friction
    np.testing.assert_allclose(gear_input_torque(NUMPY, joint, speed, sign, p), p["gear_ratio"] * shaft, rtol=1e-12,
                               atol=1e-9)


def test_enable_sequence_disabled_ready_operational(tmp_path):
    """Disabled drives hold nothing (brakes do, no current); on enable the torque pre-control takes the load
    without the arm sagging; the first start trigger makes them operational."""
    doc = single_axis_document("pendulum", "hinge", 0.8, [{"targets_rad": {"X": 0.2}, "dwell_s": 0.2}],
                               max_velocity_rad_s=2.0, max_acceleration_rad_s2=8.0, max_jerk_rad_s3=80.0)
    doc["simulation"].update(enable_time_s=0.03, start_delay_s=0.1)
    result = energyopt.simulate(energyopt.load_study(write_study(tmp_path, doc)))
    t, state = result.time_s, result.drive_state[:, 0]
    before = t < 0.03 - 1e-9
    assert np.all(state[before] == 0) and np.all(result.current_a[before, 0] == 0.0)
    assert np.all(result.position[before, 0] == 0.8)
    ready = (t > 0.035) & (t < 0.1)
    assert np.all(state[ready] == 1)
    assert np.max(np.abs(result.position[ready, 0] - 0.8)) < 1e-4
    holding = 10 * 9.81 * 0.5 * np.sin(0.8) / 50
    assert abs(result.torque_nm[np.argmax(t > 0.09), 0]) == pytest.approx(holding, rel=1e-3)
    assert state[-1] == 2
    # the energy books still close against pinocchio with the braked phase
    mech = energyopt.load_study(write_study(tmp_path, doc)).mechanics
    delta = mech.potential_energy(result.position[-1])[0] - mech.potential_energy(result.position[0])[0]
    assert result.summary()["axes"]["X"]["mechanical_energy_j"] == pytest.approx(delta, abs=1e-6)


def test_enable_after_the_first_command_is_rejected(tmp_path, capsys):
    from energyopt.cli import main
    doc = single_axis_document("pendulum", "hinge", 0.0, [{"targets_rad": {"X": 0.2}}])
    doc["simulation"].update(enable_time_s=0.2, start_delay_s=0.1)
    assert main(["simulate", str(write_study(tmp_path, doc))]) == 2
    assert "enable_time_s" in capsys.readouterr().err


def test_compiled_by_key_skips_the_build_only_for_the_same_key(tmp_path, monkeypatch):
    """A library compiled for a key is loaded without building the expression; another key builds anew."""
    import casadi as ca
    from energyopt.sim import compile
    monkeypatch.setenv("ENERGYOPT_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("ENERGYOPT_NO_COMPILE", raising=False)
    builds = []

    def build(scale):
        def make():
            builds.append(scale)
            x = ca.SX.sym("x")
            return ca.Function("energyopt_keytest", [x], [scale * x * x])
        return make

    first = compile.compiled_by_key("energyopt_keytest", "k1", build(2.0))
    again = compile.compiled_by_key("energyopt_keytest", "k1", build(2.0))
    other = compile.compiled_by_key("energyopt_keytest", "k2", build(3.0))
    assert builds == [2.0, 3.0]
    assert float(first(1.5)) == float(again(1.5)) == 4.5 and float(other(1.5)) == 6.75


def test_model_fingerprint_sees_an_unaligned_axis(tmp_path):
    """Two robots that differ only in the direction of an unaligned joint axis get different compiled steps."""
    import shutil
    prints = []
    for k, axis_xyz in enumerate(("0 0.6 0.8", "0 0.8 0.6")):
        folder = tmp_path / f"r{k}"
        shutil.copytree(REPO / "robots" / "pendulum", folder)
        urdf = folder / "robot.urdf"
        urdf.write_text(urdf.read_text().replace('<axis xyz="0 1 0"/>', f'<axis xyz="{axis_xyz}"/>'))
        doc = single_axis_document(str(urdf), "hinge", 0.0, [])
        prints.append(energyopt.load_study(write_study(folder, doc)).mechanics.fingerprint)
    assert prints[0] != prints[1]
