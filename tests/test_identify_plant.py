"""energyopt identify on logs written the way a plant's logger writes them (issue 37): rows every 4 ms, positions
quantised by an encoder, noise on the current, a noisy reported velocity, a current-sensor offset, and all of
them together; from a machine that differs from its study in ways that partly cancel in the uncalibrated
energy. The judge is independent of the fit: the calibrated study simulated in closed loop on a held-out motion
with other speeds, against the machine simulated on it. Also: the filter's velocity noise against a known
noise, the guard that refuses a calibration worse than the study, what the log cannot separate."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
import tomli_w

from conftest import REFERENCE_STUDY
import energyopt
from energyopt.cli import main
from energyopt.errors import ArgumentError
from energyopt.identify import calibrated_document, identify
from energyopt.identify.logs import read_column_map, read_log
from energyopt.identify.model import trains
from energyopt.study import extended, portable_document, study_from_document

#: the machine: Coulomb friction x 1.5, viscous x 0.7, a 4.5 kg payload where the study has 5 kg (the lighter
#: payload and the higher friction partly cancel: the study is 0.5 % and 4 % off on the held-out motion)
COULOMB, VISCOUS, PAYLOAD_KG = 1.5, 0.7, 4.5
#: the held-out motion: other speeds than the study's (2 rad/s, 8 rad/s^2, 80 rad/s^3)
SLOW = {f"axes.{a}.{key}": value for a in ("A2", "A3") for key, value in
        (("max_velocity_rad_s", 1.0), ("max_acceleration_rad_s2", 3.0), ("max_jerk_rad_s3", 30.0))}
COUNTS_PER_TURN = 2 ** 20
#: the motor's continuous current (3.0 N m over 0.7939 N m/A, robots/drives/msk050b_0600.toml)
RATED_A = 3.0 / 0.7939
REALISMS = {
    "simulator values, 2 ms": {},
    "rows every 4 ms": {"every": 4},
    "positions quantised": {"counts": COUNTS_PER_TURN},
    "current noise 0.02 A": {"current_noise_a": 0.02},
    "reported velocity noise 0.002 rad/s": {"velocity_noise": 0.002},
    "current offset 0.4 % of rated": {"offset_a": 0.004 * RATED_A},
    "all together": {"every": 4, "counts": COUNTS_PER_TURN, "current_noise_a": 0.02, "velocity_noise": 0.002,
                     "offset_a": 0.004 * RATED_A},
}


def machine_overrides(study) -> dict:
    out = {"robot.payload.mass_kg": PAYLOAD_KG}
    for a in study.axes:
        for table, data in (("motor_overrides", a.drivetrain.motor), ("gearbox_overrides", a.drivetrain.gearbox)):
            out[f"axes.{a.name}.{table}.coulomb_friction_nm"] = COULOMB * data.coulomb_friction_nm
            out[f"axes.{a.name}.{table}.viscous_friction_nm_s_per_rad"] = VISCOUS * data.viscous_friction_nm_s_per_rad
    return out


def plant_log(path, result, *, every=2, counts=None, current_noise_a=0.0, velocity_noise=0.0, offset_a=0.0,
              seed=1):
    """A simulated run as a plant's logger would write it: a row every ``every`` 1 ms steps; the position as an
    encoder of ``counts`` a turn reports it (rounded to whole counts); the reported velocity and the current with
    white noise; the current sensor reading ``offset_a`` too high."""
    rng = np.random.default_rng(seed)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s"] + [f"{a}.{f}" for a in result.axis_names
                                 for f in ("position_rad", "velocity_rad_s", "current_a")])
        for k in range(0, len(result.time_s), every):
            row = [result.time_s[k]]
            for j in range(len(result.axis_names)):
                q = result.position[k, j]
                if counts:
                    q = round(q / (2 * math.pi) * counts) * 2 * math.pi / counts
                row += [q, result.velocity[k, j] + velocity_noise * rng.standard_normal(),
                        result.current_a[k, j] + current_noise_a * rng.standard_normal() + offset_a]
            w.writerow(row)
    return path


def axis_energies(study) -> dict:
    return {a: v["energy_j"] for a, v in energyopt.simulate(study).summary()["axes"].items()}


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    """The study, the machine's runs (a designed excitation to fit on, the slower motion to hold out) and the
    held-out motion's axis energies: the machine's and the uncalibrated study's (closed loop)."""
    from energyopt.identify.excitation import design_excitation
    folder = tmp_path_factory.mktemp("plant")
    study = energyopt.load_study(REFERENCE_STUDY)
    machine = energyopt.load_study(REFERENCE_STUDY, machine_overrides(study))
    excitation = design_excitation(study, ("friction", "payload"), seed=1, candidates=100, rounds=100)
    fit_run = energyopt.simulate(study_from_document(
        extended(portable_document(machine), {"moves": excitation.document["moves"]}), machine.path))
    slow_machine = energyopt.load_study(REFERENCE_STUDY, {**machine_overrides(study), **SLOW})
    held_run = energyopt.simulate(slow_machine)
    truth = {a: v["energy_j"] for a, v in held_run.summary()["axes"].items()}
    uncalibrated = axis_energies(energyopt.load_study(REFERENCE_STUDY, SLOW))
    return study, folder, fit_run, held_run, truth, uncalibrated


def _errors(energies: dict, truth: dict) -> dict:
    return {a: 100.0 * (energies[a] - truth[a]) / abs(truth[a]) for a in truth}


@pytest.mark.parametrize("realism", list(REALISMS))
def test_a_plant_log_calibrates_the_study_to_within_one_percent_and_never_worse(plant, realism):
    """Each realism, and all together: fitted on the machine's log of a designed excitation, the calibrated study
    simulated on the held-out slower motion is within 1 % of the machine per axis, and nearer than the study."""
    study, folder, fit_run, held_run, truth, uncalibrated = plant
    tag = realism.split()[0] + str(len(realism))
    fit_log = read_log(plant_log(folder / f"fit_{tag}.csv", fit_run, seed=1, **REALISMS[realism]), study)
    held_log = read_log(plant_log(folder / f"held_{tag}.csv", held_run, seed=2, **REALISMS[realism]), study)
    ident = identify(study, [fit_log], [held_log], ("friction", "payload"))
    assert not ident.guard.worse, ident.guard.message()
    path = folder / f"calibrated_{tag}.toml"
    path.write_text(tomli_w.dumps(calibrated_document(ident)))
    calibrated = _errors(axis_energies(energyopt.load_study(path, SLOW)), truth)
    before = _errors(uncalibrated, truth)
    for axis in truth:
        assert abs(calibrated[axis]) < 1.0, (realism, axis, calibrated, before)
        assert abs(calibrated[axis]) < abs(before[axis]), (realism, axis, calibrated, before)
    offset = REALISMS[realism].get("offset_a", 0.0)
    for k, axis in enumerate(study.axis_names):         # the offset: found, within 3 standard errors
        assert abs(ident.fit.current_offset_a[k] - offset) < 3 * ident.fit.current_offset_std_a[k] + 1e-4, axis


def test_the_derived_velocity_and_its_noise_level_match_a_known_signal():
    """signals.derive on positions with white noise of a known level: the velocity is the analytic derivative
    (within the noise), and the noise level it states is the measured spread of its error (within 15 %)."""
    from types import SimpleNamespace
    from energyopt.identify.signals import derive
    study = energyopt.load_study(REFERENCE_STUDY)
    t = np.arange(0.0, 6.0, 0.002)
    omega = 2 * math.pi * 0.7
    truth_q = np.column_stack([0.3 * np.sin(omega * t), 0.2 * np.cos(omega * t)])
    truth_v = np.column_stack([0.3 * omega * np.cos(omega * t), -0.2 * omega * np.sin(omega * t)])
    rng = np.random.default_rng(0)
    sigma = 2e-5
    log = SimpleNamespace(step_s=0.002, position_rad=truth_q + sigma * rng.standard_normal(truth_q.shape),
                          current_a=np.zeros_like(truth_q), velocity_rad_s=np.full_like(truth_q, np.nan))
    g = derive(study, log)
    inner = slice(g.edge, len(t) - g.edge)
    error = (g.velocity_rad_s - truth_v)[inner]
    for k in range(2):
        assert np.std(error[:, k]) == pytest.approx(g.velocity_noise_rad_s[k], rel=0.15)
        assert np.max(np.abs(error[:, k])) < 6 * g.velocity_noise_rad_s[k]
    assert g.sign_band_rad_s == pytest.approx(3 * g.velocity_noise_rad_s)


def test_the_logs_velocity_is_used_only_where_the_column_map_names_it(plant, tmp_path):
    """A drive's noisy reported velocity: ignored by default (a log without the column is accepted too), used
    where the column map names it, and then the fit's Coulomb friction suffers (errors in variables); the
    guard's held-out part is judged on the positions' velocity either way."""
    study, folder, fit_run, held_run, truth, uncalibrated = plant
    path = plant_log(tmp_path / "noisy_velocity.csv", fit_run, velocity_noise=0.01)
    default = read_log(path, study)
    assert default.velocity_source == "positions"
    mapping = tmp_path / "columns.toml"
    mapping.write_text("[columns]\n" + "".join(f'"{a}.velocity_rad_s" = {{ column = "{a}.velocity_rad_s" }}\n'
                                               for a in study.axis_names))
    mapped = read_log(path, study, read_column_map(mapping))
    assert mapped.velocity_source == "log"
    machine = {a.name: t for a, t in zip(energyopt.load_study(REFERENCE_STUDY, machine_overrides(study)).axes,
                                        trains(energyopt.load_study(REFERENCE_STUDY, machine_overrides(study))))}
    coulomb = {}
    for tag, log in (("positions", default), ("log", mapped)):
        d = identify(study, [log], [], ("friction", "payload")).to_dict()
        assert {d["signals"][name]["velocity_source"] for name in d["logs"]} == {tag}
        # the held-out part is judged on the velocity from its positions, whatever the fit used
        assert {d["signals"][name]["velocity_source"] for name in d["hold_out"]} == {"positions"}
        coulomb[tag] = max(abs(v["coulomb_nm"] / machine[a].coulomb_total_nm - 1) for a, v in d["friction"].items())
    assert coulomb["positions"] < 0.03 < coulomb["log"]
    # a log without any velocity column
    rows = list(csv.reader(open(path)))
    keep = [k for k, name in enumerate(rows[0]) if not name.endswith("velocity_rad_s")]
    bare = tmp_path / "bare.csv"
    with open(bare, "w", newline="") as fh:
        csv.writer(fh).writerows([[r[k] for k in keep] for r in rows])
    assert np.all(np.isnan(read_log(bare, study).velocity_rad_s))


@pytest.fixture(scope="module")
def single_speed(plant):
    """The machine logged on the study's path at one slow speed (0.2 rad/s; the fit's log), and at the study's
    own speeds (held out), 0.01 A noise."""
    study, folder, fit_run, held_run, truth, uncalibrated = plant
    crawl = {f"axes.{a}.{key}": value for a in ("A2", "A3") for key, value in
             (("max_velocity_rad_s", 0.2), ("max_acceleration_rad_s2", 2.0), ("max_jerk_rad_s3", 40.0))}
    slow = energyopt.simulate(energyopt.load_study(REFERENCE_STUDY, {**machine_overrides(study), **crawl}))
    fast = energyopt.simulate(energyopt.load_study(REFERENCE_STUDY, machine_overrides(study)))
    return (plant_log(folder / "crawl.csv", slow, current_noise_a=0.01, seed=3),
            plant_log(folder / "fast.csv", fast, current_noise_a=0.01, seed=4))


def test_a_calibration_that_predicts_the_held_out_log_worse_is_refused_and_nothing_is_written(
        plant, single_speed, tmp_path, capsys):
    """Fitted on a log at one slow speed, judged on the study's own fast motion: the friction found at 0.2 rad/s
    extrapolates worse than the study's. identify refuses (exit 2), the message has the comparison, nothing is
    written; the library refuses the document the same way; --force writes it."""
    study = plant[0]
    crawl, fast = single_speed
    out = tmp_path / "out"
    assert main(["identify", str(REFERENCE_STUDY), "--log", str(crawl), "--hold-out", str(fast),
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--hold-out" in err and "worse" in err and "before" in err and "after" in err and "--force" in err
    assert "Traceback" not in err and not out.exists()
    ident = identify(study, [read_log(crawl, study)], [read_log(fast, study)], ("friction", "payload"))
    worse = [r for r in ident.guard.rows if r.worse]
    assert worse and all(abs(r.after) > abs(r.before) for r in worse)
    with pytest.raises(ArgumentError, match="force"):
        calibrated_document(ident)
    assert main(["identify", str(REFERENCE_STUDY), "--log", str(crawl), "--hold-out", str(fast),
                 "--out", str(out), "--force", "--no-report"]) == 0
    d = json.loads((out / "identification.json").read_text())
    assert d["guard"]["worse"] is True and d["guard"]["judged"] is True


def test_what_a_single_speed_cannot_separate_is_stated_and_the_studys_split_kept(plant, single_speed):
    """At one speed the Coulomb and viscous columns are (nearly) parallel: each axis keeps the study's split
    (the calibrated friction's ratio is the study's), identification.json says so and points at
    --design-excitation."""
    study = plant[0]
    crawl, _ = single_speed
    ident = identify(study, [read_log(crawl, study)], [], ("friction", "payload"))
    d = ident.to_dict()
    statements = {tuple(s["parameters"]): s for s in d["identifiability"]}
    for k, (axis, train) in enumerate(zip(study.axis_names, trains(study))):
        statement = statements[(f"{axis}.coulomb_friction", f"{axis}.viscous_friction")]
        assert statement["separable"] is False and "design-excitation" in statement["advice"]
        f = d["friction"][axis]
        assert f["coulomb_nm"] / f["viscous_nm_s_per_rad"] == pytest.approx(
            train.coulomb_total_nm / train.viscous_total_nm_s, rel=1e-9)
