"""energyopt identify against machines whose parameters are known: the simulator run on a study whose friction
and payload were changed (smooth, exact physics: known answers), and the emulator with injected deviations
(frames sampled like a fieldbus); bad logs; the consistency constraint against unconstrained least squares."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from conftest import REFERENCE_STUDY
import energyopt
from energyopt.cli import main
from energyopt.identify import identify
from energyopt.identify.fit import fit
from energyopt.identify.logs import read_log
from energyopt.identify.model import dynamic_parameters, pseudo_inertia, samples, trains

FRICTION = 1.5
PAYLOAD_KG = 7.0                  # the study's 5 kg + 2 kg


@pytest.fixture(scope="module")
def study():
    return energyopt.load_study(REFERENCE_STUDY)


def machine_study(study, **extra):
    """The study with every axis' friction x 1.5 (motor and gear, Coulomb and viscous) and a 7 kg payload."""
    return energyopt.load_study(REFERENCE_STUDY, {**_machine_overrides(study), **extra})


def write_log(path, result, noise_a: float, seed: int, every: int = 2):
    """A simulated run as a log in the replay format's columns, one row per bus cycle (every 2nd 1 ms step)."""
    rng = np.random.default_rng(seed)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s"] + [f"{a}.{f}" for a in result.axis_names
                                 for f in ("position_rad", "velocity_rad_s", "current_a")])
        for k in range(0, len(result.time_s), every):
            w.writerow([result.time_s[k]] + [x for j in range(len(result.axis_names)) for x in (
                result.position[k, j], result.velocity[k, j], result.current_a[k, j] + noise_a * rng.standard_normal())])
    return path


@pytest.fixture(scope="module")
def simulated_machine(study, tmp_path_factory):
    folder = tmp_path_factory.mktemp("machine")
    machine = machine_study(study)
    fit_run = energyopt.simulate(machine)
    held = energyopt.simulate(machine_study(study, **{"moves.0.dwell_s": 0.3, "moves.1.dwell_s": 0.2}))
    return machine, folder, fit_run, held


@pytest.mark.parametrize("noise_a", [0.0, 0.01])
def test_friction_and_payload_of_a_simulated_machine_are_found_and_predict_a_held_out_run(
        study, simulated_machine, noise_a):
    machine, folder, fit_run, held = simulated_machine
    logs = [read_log(write_log(folder / f"fit_{noise_a}.csv", fit_run, noise_a, 1), study)]
    hold = [read_log(write_log(folder / f"hold_{noise_a}.csv", held, noise_a, 2), study)]
    ident = identify(study, logs, hold, ("friction", "payload"))
    d = ident.to_dict()
    truth = {a.name: t for a, t in zip(machine.axes, trains(machine))}
    # the payload's mass, and each axis' Coulomb friction (the larger share of the friction here)
    assert d["payload"]["mass_kg"] == pytest.approx(PAYLOAD_KG, rel=0.02)
    for axis, value in d["friction"].items():
        assert value["coulomb_nm"] == pytest.approx(truth[axis].coulomb_total_nm, rel=0.06), axis
    assert d["friction"]["A2"]["viscous_nm_s_per_rad"] == pytest.approx(truth["A2"].viscous_total_nm_s, rel=0.06)
    # the held-out run: the calibrated study's energy per axis within 1 % (it was 16-28 % off before)
    for axis, after in d["residuals"]["after"][str(hold[0].path)].items():
        before = d["residuals"]["before"][str(hold[0].path)][axis]
        assert abs(after["energy_error_percent"]) < 1.0, (axis, after)
        assert abs(before["energy_error_percent"]) > 10.0
        assert after["rms_error_a"] < 0.02 + noise_a


def test_the_cli_writes_a_calibrated_study_that_loads_and_simulates_like_the_machine(
        study, simulated_machine, tmp_path, capsys):
    machine, folder, fit_run, held = simulated_machine
    log = write_log(tmp_path / "fit.csv", fit_run, 0.01, 3)
    out = tmp_path / "out"
    assert main(["identify", str(REFERENCE_STUDY), "--log", str(log), "--what", "friction,payload",
                 "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == {"identification.json", "calibrated_study.toml", "report.html"}
    calibrated = energyopt.load_study(out / "calibrated_study.toml")
    # simulated (the whole closed loop, not the fit's equation): each axis' energy near the machine's
    e_machine = {a: v["energy_j"] for a, v in energyopt.simulate(machine).summary()["axes"].items()}
    e_study = {a: v["energy_j"] for a, v in energyopt.simulate(study).summary()["axes"].items()}
    e_calibrated = {a: v["energy_j"] for a, v in energyopt.simulate(calibrated).summary()["axes"].items()}
    for axis in e_machine:
        assert abs(e_calibrated[axis] - e_machine[axis]) < 0.25 * abs(e_study[axis] - e_machine[axis]), axis
    json.loads((out / "identification.json").read_text())


#: the emulated machine's links heavier than the URDF's (kg added to the body each joint moves)
LINK_MASS_KG = {"joint_2": 2.0, "joint_3": 1.0}


def _emulated_log(study, path, cycles: int, seed: int):
    inject = [{"axis": a, "friction": FRICTION, "from_s": 0.0} for a in study.axis_names] + [
        {"payload_kg": PAYLOAD_KG, "from_s": 0.0}] + [
        {"joint": j, "link_mass_kg": kg, "from_s": 0.0} for j, kg in LINK_MASS_KG.items()]
    return _emulated_csv(study, inject, path, cycles, seed)


def _emulated_csv(machine, inject, path, cycles: int, seed: int):
    """emulate's machine running the study ``machine`` with the deviations ``inject``, 0.01 A current noise,
    written as its replay file (CSV)."""
    from energyopt.online import emulated_frames, replay_rows, write_replay
    write_replay(path, replay_rows(emulated_frames(machine, inject=inject, noise_a=0.01, seed=seed, cycles=cycles),
                                   machine))
    return path


def test_the_emulated_machine_is_calibrated_from_three_cycles_to_within_one_percent(study, tmp_path):
    """emulate's machine (friction x 1.5 on every axis, payload + 2 kg, the links 2 kg and 1 kg heavier, 0.01 A
    noise), logged as the twin logs it: three cycles fit, a fourth with other noise held out."""
    fit_log = read_log(_emulated_log(study, tmp_path / "fit.csv", 3, 1), study)
    hold_log = read_log(_emulated_log(study, tmp_path / "hold.csv", 1, 2), study)
    d = identify(study, [fit_log], [hold_log], ("friction", "payload", "inertia")).to_dict()
    for axis, after in d["residuals"]["after"][str(hold_log.path)].items():
        assert abs(after["energy_error_percent"]) < 1.0, (axis, after)
        assert abs(d["residuals"]["before"][str(hold_log.path)][axis]["energy_error_percent"]) > 10.0


def test_a_links_mass_injected_in_the_emulator_weighs_on_its_joints_as_pinocchio_says():
    """emulate's JOINT:mass=KG: holding still at the start, each axis' current rises by the change of its gravity
    torque (pinocchio, on the study's reduced model with the mass added at the link's centre of mass) over its
    gear ratio and torque constant, once the position loop has settled (a second of standstill)."""
    import pinocchio as pin
    from energyopt.online import decode, emulated_frames
    study = energyopt.load_study(REFERENCE_STUDY, {"simulation.start_delay_s": 1.0})
    plain = emulated_frames(study)
    heavier = emulated_frames(study, inject=[{"joint": "joint_2", "link_mass_kg": 2.0, "from_s": 0.0}])
    k = int(0.9 / study.simulation.bus_cycle_s)                                         # at rest, settled
    before, after = (decode(f[k], len(study.axes), len(study.buses)) for f in (plain, heavier))
    model = study.mechanics.model.copy()
    q = np.array([a.initial_position for a in study.axes])
    g0 = pin.computeGeneralizedGravity(model, model.createData(), q).copy()
    jid = model.getJointId("joint_2")
    model.inertias[jid] = model.inertias[jid] + pin.Inertia(2.0, model.inertias[jid].lever, np.zeros((3, 3)))
    g1 = pin.computeGeneralizedGravity(model, model.createData(), q)
    for j, axis in enumerate(study.axes):
        per_amp = axis.drivetrain.gearbox.gear_ratio * axis.drivetrain.motor.torque_constant_nm_per_a
        assert after.measured[j, 2] - before.measured[j, 2] == pytest.approx((g1[j] - g0[j]) / per_amp, rel=1e-3,
                                                                               abs=1e-6)


def test_the_consistent_fit_keeps_a_body_a_body_where_least_squares_does_not(study, simulated_machine, tmp_path):
    """Every body identified from a short, noisy log: unconstrained least squares gives some body a pseudo-inertia
    with a negative eigenvalue (no mass distribution has it); the semidefinite program does not, and the
    calibrated study loads (the loader's inertia checks)."""
    machine, folder, fit_run, held = simulated_machine
    log = read_log(write_log(tmp_path / "short.csv", fit_run, 0.05, 4, every=4), study)
    s = samples(study, log)
    result = fit([s], trains(study), dynamic_parameters(study), [0, 1], True)
    eig_free = [np.min(np.linalg.eigvalsh(pseudo_inertia(result.unconstrained_pi[10 * b:10 * b + 10]))) for b in (0, 1)]
    eig_fit = [np.min(np.linalg.eigvalsh(pseudo_inertia(result.pi[10 * b:10 * b + 10]))) for b in (0, 1)]
    assert min(eig_free) < -1e-3
    assert min(eig_fit) > -1e-6 * max(abs(result.pi[0]), 1.0)


def _bad(tmp_path, good: str, change) -> str:
    rows = list(csv.reader(open(good)))
    rows = change(rows)
    path = tmp_path / "bad.csv"
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    return str(path)


@pytest.mark.parametrize("change, expected", [
    (lambda rows: [[c for k, c in enumerate(r) if k != 3] for r in rows], "A2.current_a"),
    (lambda rows: rows[:1] + [r if i != 40 else r[:1] + ["nan"] + r[2:] for i, r in enumerate(rows[1:])],
     "row 42: A2.position_rad"),
    (lambda rows: rows[:1] + rows[1:30] + rows[29:], "row 31: time_s"),
    (lambda rows: rows[:50], "too short"),
])
def test_a_bad_log_is_exit_2_naming_what_is_missing(simulated_machine, tmp_path, capsys, change, expected):
    machine, folder, fit_run, held = simulated_machine
    good = write_log(tmp_path / "good.csv", fit_run, 0.0, 1)
    path = _bad(tmp_path, good, change)
    out = tmp_path / "out"
    assert main(["identify", str(REFERENCE_STUDY), "--log", path, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err and not out.exists()


def test_another_loggers_columns_are_mapped_by_a_column_file(study, simulated_machine, tmp_path):
    machine, folder, fit_run, held = simulated_machine
    good = write_log(tmp_path / "good.csv", fit_run, 0.0, 1)
    rows = list(csv.reader(open(good)))
    rows[0] = ["t_ms"] + [f"c{k}" for k in range(1, len(rows[0]))]
    for r in rows[1:]:
        r[0] = repr(float(r[0]) * 1000.0)
    path = tmp_path / "trace.csv"
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    fields = ["time_s"] + [f"{a}.{f}" for a in study.axis_names for f in ("position_rad", "velocity_rad_s", "current_a")]
    mapping = tmp_path / "columns.toml"
    mapping.write_text("[columns]\n" + "".join(
        f'"{f}" = {{ column = "{c}", scale = {0.001 if f == "time_s" else 1.0} }}\n' for f, c in zip(fields, rows[0])))
    from energyopt.identify.logs import read_column_map
    mapped = read_log(path, study, read_column_map(mapping))
    plain = read_log(good, study)
    assert np.allclose(mapped.time_s, plain.time_s) and np.array_equal(mapped.current_a, plain.current_a)


def test_what_names_only_what_can_be_identified(capsys, tmp_path):
    assert main(["identify", str(REFERENCE_STUDY), "--log", "x.csv", "--what", "friction,mass"]) == 2
    err = capsys.readouterr().err
    assert "--what" in err and "losses" in err and "Traceback" not in err
    assert main(["identify", str(REFERENCE_STUDY), "--design-excitation", "--what", "losses",
                 "--out", str(tmp_path / "x")]) == 2
    assert "--what" in capsys.readouterr().err and not (tmp_path / "x").exists()


RESISTANCE = 1.5
#: the reference study's moves slower (another motion than the fitted one, for the held-out log)
SLOWER = {f"axes.{a}.{k}": v for a in ("A2", "A3") for k, v in (("max_velocity_rad_s", 1.0),
                                                                 ("max_acceleration_rad_s2", 3.0))}


def _resistance_log(path, cycles: int, seed: int, overrides=None):
    """emulate's machine with every winding's resistance x 1.5 (hot windings), logged with its DC link's
    voltage and supply current, on the reference study's motion (or ``overrides`` of it)."""
    machine = energyopt.load_study(REFERENCE_STUDY, overrides or {})
    inject = [{"axis": a, "resistance": RESISTANCE, "from_s": 0.0} for a in machine.axis_names]
    return _emulated_csv(machine, inject, path, cycles, seed)


def test_the_dc_side_losses_of_an_emulated_machine_are_found_and_predict_another_motion(study, tmp_path, capsys):
    """--what losses: the windings' resistance (x 1.5 in the machine) and the link's standby (the data files'
    14 W) from three cycles; a slower motion held out, its DC energy from the twin of the calibrated study."""
    fit_log = _resistance_log(tmp_path / "fit.csv", 3, 1)
    held = _resistance_log(tmp_path / "slow.csv", 1, 2, SLOWER)
    out = tmp_path / "out"
    assert main(["identify", str(REFERENCE_STUDY), "--log", str(fit_log), "--hold-out", str(held),
                 "--what", "losses", "--out", str(out)]) == 0
    d = json.loads((out / "identification.json").read_text())["losses"]
    standby = sum(a.drivetrain.inverter.standby_power_w for a in study.axes) + study.buses[0].supply.standby_power_w
    for a in study.axes:
        assert d["copper_factor"][a.name] == pytest.approx(RESISTANCE, rel=0.08), a.name
        assert d["resistance_line_to_line_ohm"][a.name] == pytest.approx(
            d["copper_factor"][a.name] * a.drivetrain.motor.resistance_line_to_line_ohm, rel=1e-12)
    assert d["standby_w"]["bus"] == pytest.approx(standby, abs=1.0)
    energies = json.loads((out / "identification.json").read_text())["link_energies"][str(held)]["bus"]
    assert abs(energies["before_error_percent"]) > 5.0 and abs(energies["after_error_percent"]) < 0.5
    calibrated = energyopt.load_study(out / "calibrated_study.toml")
    for a, b in zip(calibrated.axes, study.axes):
        assert a.drivetrain.motor.resistance_line_to_line_ohm == pytest.approx(
            d["copper_factor"][a.name] * b.drivetrain.motor.resistance_line_to_line_ohm)
    assert "copper factor" in capsys.readouterr().out


def test_losses_need_the_links_dc_side(simulated_machine, tmp_path, capsys):
    machine, folder, fit_run, held = simulated_machine
    log = write_log(tmp_path / "no_links.csv", fit_run, 0.0, 1)
    assert main(["identify", str(REFERENCE_STUDY), "--log", str(log), "--what", "losses",
                 "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "bus.voltage_v" in err and "missing" in err and not (tmp_path / "out").exists()


def test_a_designed_excitation_conditions_the_fit_and_separates_the_friction(study, tmp_path):
    """--design-excitation (a small search here): a lower condition number than the study's own moves, a study
    that runs, and from its log the viscous friction of A3, which the study's own motion leaves 30 % off, within
    5 %."""
    from energyopt.identify.excitation import design_excitation
    import tomli_w
    e = design_excitation(study, ("friction", "payload"), seed=0, candidates=40, rounds=40)
    assert e.condition_number < 0.5 * e.study_condition_number
    path = tmp_path / "excitation.toml"
    path.write_text(tomli_w.dumps(e.document))
    excitation = energyopt.load_study(path)
    machine = energyopt.load_study(path, {key: value for key, value in _machine_overrides(study).items()})
    log = read_log(write_log(tmp_path / "exc.csv", energyopt.simulate(machine), 0.01, 1), excitation)
    d = identify(excitation, [log], [], ("friction", "payload")).to_dict()
    truth = {a.name: t for a, t in zip(machine.axes, trains(machine))}
    assert d["friction"]["A3"]["viscous_nm_s_per_rad"] == pytest.approx(truth["A3"].viscous_total_nm_s, rel=0.05)
    assert d["payload"]["mass_kg"] == pytest.approx(PAYLOAD_KG, rel=0.01)


def _machine_overrides(study) -> dict:
    overrides = {"robot.payload.mass_kg": PAYLOAD_KG}
    for a in study.axes:
        m, g = a.drivetrain.motor, a.drivetrain.gearbox
        for table, data in (("motor_overrides", m), ("gearbox_overrides", g)):
            overrides[f"axes.{a.name}.{table}.coulomb_friction_nm"] = FRICTION * data.coulomb_friction_nm
            overrides[f"axes.{a.name}.{table}.viscous_friction_nm_s_per_rad"] = FRICTION * data.viscous_friction_nm_s_per_rad
    return overrides
