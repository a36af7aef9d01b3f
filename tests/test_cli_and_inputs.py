"""Bad input gives one clear message and exit status 2; a good run round-trips through the files."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest
import tomli_w

from conftest import REFERENCE_STUDY, REPO, pendulum_document, write_study
from energyopt.cli import main


def _pendulum_doc():
    return pendulum_document()


def _run(args, capsys):
    status = main(args)
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_cli_round_trip(tmp_path, capsys):
    study = write_study(tmp_path, _pendulum_doc())
    out = tmp_path / "out"
    status, stdout, _ = _run(["simulate", str(study), "--out", str(out)], capsys)
    assert status == 0
    summary = json.loads((out / "summary.json").read_text())
    for name in ("summary.json", "timeseries.csv", "overview.png", "current_power.png"):
        assert (out / name).stat().st_size > 0
    with (out / "timeseries.csv").open() as fh:
        rows = list(csv.reader(fh))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    for col in ("time_s", "P.position_command_rad", "P.position_rad", "P.velocity_rad_s", "P.torque_nm", "P.current_a",
                "P.power_w", "P.energy_j"):
        assert col in header
    t = data[:, header.index("time_s")]
    assert summary["duration_s"] == pytest.approx(t[-1])
    assert summary["step_s"] == pytest.approx(t[1] - t[0])
    axis_ = summary["axes"]["P"]
    # the power column integrates (step means, rectangle rule) to the energy column and summary
    power = data[:, header.index("P.power_w")]
    assert np.sum(power[1:]) * summary["step_s"] == pytest.approx(axis_["energy_j"], rel=1e-6)
    assert data[-1, header.index("P.energy_j")] == pytest.approx(axis_["energy_j"], rel=1e-9)
    assert summary["total_energy_j"] == pytest.approx(axis_["energy_j"])
    for key in ("energy_j", "user_model_energy_j", "peak_current_a", "rms_current_a", "peak_torque_nm",
                "max_following_error", "faults", "consumed_energy_j", "recovered_energy_j", "mechanical_energy_j",
                "copper_loss_j", "iron_loss_j", "friction_loss_j", "inverter_loss_j", "gear_loss_j"):
        assert key in axis_
    # the peak current reported equals the column's maximum
    assert axis_["peak_current_a"] == pytest.approx(np.max(np.abs(data[:, header.index("P.current_a")])), rel=1e-6)
    assert "total energy" in stdout


def test_cli_set_overrides(tmp_path, capsys):
    study = write_study(tmp_path, _pendulum_doc())
    out = tmp_path / "out"
    status, _, _ = _run(["simulate", str(study), "--out", str(out), "--no-plots", "--set", "simulation.step_s=0.002",
                         "--set", "moves.0.targets_rad.P=0.8"], capsys)
    assert status == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["step_s"] == pytest.approx(0.002)


BAD_CASES = {
    "missing_key": (lambda d: d["axes"]["P"].pop("joint"), "axes.P.joint", "missing"),
    "unknown_key": (lambda d: d["simulation"].update(stepsize=0.001), "simulation.stepsize", "unknown field"),
    "wrong_type": (lambda d: d["simulation"].update(step_s="fast"), "simulation.step_s", "must be a number"),
    "nan": (lambda d: d["simulation"].update(step_s=math.nan), "simulation.step_s", "allowed"),
    "negative": (lambda d: d["moves"][0].update(dwell_s=-1.0), "moves[0].dwell_s", ">= 0"),
    "out_of_range": (lambda d: d["simulation"].update(substeps=1000), "simulation.substeps", "<= 64"),
    "unknown_axis": (lambda d: d["moves"][0]["targets_rad"].update(Q=0.1), "moves[0].targets_rad.Q", "unknown axis"),
    "unknown_joint": (lambda d: d["axes"]["P"].update(joint="knee"), "axes.P.joint", "no such joint"),
    "target_outside_limits": (lambda d: d["moves"][0]["targets_rad"].update(P=4.0), "moves[0].targets_rad.P",
                              "joint limits"),
    "unknown_robot": (lambda d: d["robot"].update(model="nonexistent"), "robot.model", "does not exist"),
    "bus_cycle_not_multiple": (lambda d: d["simulation"].update(bus_cycle_s=0.0025), "simulation.bus_cycle_s",
                               "multiple"),
    "bad_motor_override": (lambda d: d["axes"]["P"].update(motor_overrides={"pole_pairs": 0}),
                           "axes.P.motor_overrides.pole_pairs", ">= 1"),
    "velocity_above_motor": (lambda d: d["axes"]["P"].update(max_velocity_rad_s=100.0), "axes.P.max_velocity_rad_s",
                             "<="),
    "step_not_a_multiple_of_the_drive_cycle": (lambda d: d["simulation"].update(step_s=0.0002), "simulation.step_s",
                                               "control_cycle_s"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_study_input(tmp_path, capsys, case):
    mutate, field, phrase = BAD_CASES[case]
    doc = _pendulum_doc()
    mutate(doc)
    study = write_study(tmp_path, doc)
    out = tmp_path / "out"
    status, stdout, stderr = _run(["simulate", str(study), "--out", str(out)], capsys)
    assert status == 2
    assert str(study) in stderr and field in stderr and phrase in stderr
    assert "Traceback" not in stderr and stdout == ""
    assert not out.exists()


def test_unparsable_and_missing_files(tmp_path, capsys):
    broken = tmp_path / "broken.toml"
    broken.write_text("[robot\nmodel = ")
    status, _, stderr = _run(["simulate", str(broken)], capsys)
    assert status == 2 and "not valid TOML" in stderr and str(broken) in stderr
    status, _, stderr = _run(["simulate", str(tmp_path / "absent.toml")], capsys)
    assert status == 2 and "file not found" in stderr


def test_bad_urdf_and_drive_file(tmp_path, capsys):
    urdf = tmp_path / "bad.urdf"
    urdf.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'><parent link='a'/>")
    doc = _pendulum_doc()
    doc["robot"]["model"] = "bad.urdf"
    status, _, stderr = _run(["simulate", str(write_study(tmp_path, doc))], capsys)
    assert status == 2 and "bad.urdf" in stderr and "not a valid URDF" in stderr

    motor_doc = {"motor": {"torque_constant_nm_per_a": {"value": 0.8, "source": "x"}}}
    motor_path = tmp_path / "motor.toml"
    motor_path.write_text(tomli_w.dumps(motor_doc))
    doc = _pendulum_doc()
    doc["axes"]["P"]["motor"] = "motor.toml"
    status, _, stderr = _run(["simulate", str(write_study(tmp_path, doc, "s2.toml"))], capsys)
    assert status == 2 and str(motor_path) in stderr and "missing required field" in stderr

    motor_doc = {"motor": {"continuous_torque_nm": 3.0}}
    motor_path.write_text(tomli_w.dumps(motor_doc))
    status, _, stderr = _run(["simulate", str(write_study(tmp_path, doc, "s3.toml"))], capsys)
    assert status == 2 and "source" in stderr and "motor.continuous_torque_nm" in stderr


def test_cli_subprocess_exit_status_and_no_traceback(tmp_path):
    doc = _pendulum_doc()
    doc["moves"][0]["targets_rad"]["P"] = "up"
    study = write_study(tmp_path, doc)
    proc = subprocess.run([sys.executable, "-m", "energyopt", "simulate", str(study), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "moves[0].targets_rad.P" in proc.stderr
    assert not (tmp_path / "o").exists()


def test_unwritable_output_is_a_clear_error(tmp_path, capsys):
    study = write_study(tmp_path, _pendulum_doc())
    blocker = tmp_path / "taken"
    blocker.write_text("a file where the output folder should go")
    status, stdout, stderr = _run(["simulate", str(study), "--out", str(blocker), "--no-plots"], capsys)
    assert status == 2 and "cannot write the output" in stderr and "Traceback" not in stderr


def test_controller_cycle_comes_from_the_drive(tmp_path):
    import energyopt
    doc = _pendulum_doc()
    doc["simulation"]["step_s"] = 0.0005
    study = energyopt.load_study(write_study(tmp_path, doc))
    cycle = study.axes[0].drivetrain.controller.control_cycle_s
    assert study.simulation.substeps == 4 and study.simulation.substep_s == pytest.approx(cycle)


def test_reference_study_file_is_valid():
    import energyopt
    study = energyopt.load_study(REFERENCE_STUDY)
    assert [a.joint for a in study.axes] == ["joint_2", "joint_3"]
    assert study.simulation.step_s == 0.001 and study.simulation.bus_cycle_s == 0.002
