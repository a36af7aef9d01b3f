"""The drive-train decision (``--vary drivetrain``): the shipped catalogue (one real motor family of six sizes, a
gear in five ratios, two drives; every value sourced, the motors' data-sheet constants consistent with each
other), the optimiser's choice against an exhaustive closed-loop search over the whole catalogue for ``energy``
and ``cost``, the optimum within every limit and re-simulating from its written study, the rotor inertia as a
parameter of the one compiled step, the composition with the trajectory beating both decisions alone, and the
errors of a study or catalogue that cannot be decided."""

from __future__ import annotations

import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
import tomli_w

import energyopt
from conftest import REPO
from energyopt.errors import InputError
from energyopt.model.drivetrain import load_drivetrain_catalogue
from energyopt.optimisers.drivetrain import Train, price, trains
from energyopt.paths import resolve
from energyopt.sim.setup import step_key
from energyopt.sim.sizing import sizing
from exhaustive_drivetrain import all_pairs, run_pairs

DRIVETRAIN_STUDY = REPO / "studies" / "pick_and_place" / "drivetrain.toml"
CATALOGUE = REPO / "robots" / "catalogues" / "drivetrain_400v.toml"


@pytest.fixture(scope="module")
def study():
    return energyopt.load_study(DRIVETRAIN_STUDY)


@pytest.fixture(scope="module")
def exhaustive(study):
    """Every pair of trains of A2 and A3 in closed loop (70 x 70 runs), split over two processes."""
    n = len(trains(study.drivetrain))
    pairs = all_pairs(n)
    halves = [pairs[0::2], pairs[1::2]]
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        rows = [row for part in pool.map(run_pairs, [str(DRIVETRAIN_STUDY)] * 2, halves) for row in part]
    assert len(rows) == n * n
    return rows


def _best(study, rows, objective: str):
    options = trains(study.drivetrain)

    def value(row) -> float:
        i, j, energy, cycle, ok = row
        if not ok:
            return math.inf
        if objective == "energy":
            return energy
        devices = sum(c.motors[t.motor].price_eur + c.gearboxes[t.gearbox].price_eur + c.drives[t.drive].price_eur
                      for t in (options[i], options[j]) for c in [study.drivetrain.catalogue])
        return devices + study.economics.energy_cost(energy, cycle)
    best = min(rows, key=value)
    return {"A2": options[best[0]], "A3": options[best[1]]}, value(best)


def test_the_catalogue_is_one_motor_family_of_six_sizes_five_ratios_and_two_drives_consistent_with_itself():
    catalogue = load_drivetrain_catalogue(CATALOGUE, lambda table, name, kind, base: resolve(table.string(name), kind,
                                                                                          base))
    premo = [m for name, m in catalogue.motors.items() if name.startswith("premo_")]
    assert len(premo) >= 6 and len(catalogue.gearboxes) >= 5 and len(catalogue.drives) >= 2
    assert len({g.gear_ratio for g in catalogue.gearboxes.values()}) >= 5
    for m in premo:                       # the data sheet's own relations: K_T = sqrt(3) K_E / (1000 rpm), T0 = K_T I0
        motor = m.motor
        assert motor.torque_constant_nm_per_a == pytest.approx(
            math.sqrt(3) * motor.voltage_constant_v_per_krpm / (1000 * 2 * math.pi / 60), rel=0.02), m.name
        assert m.brake is not None and m.brake.holding_torque_nm > motor.continuous_torque_nm
    torques = sorted(m.motor.continuous_torque_nm for m in premo)
    assert torques[-1] / torques[0] > 5                      # sizes, not variants of one
    for g in catalogue.gearboxes.values():
        assert g.peak_output_torque_nm >= g.rated_output_torque_nm > 0 and 0 < g.efficiency_backward <= g.efficiency_forward


@pytest.mark.parametrize("objective", ["energy", "cost"])
def test_the_decision_is_the_exhaustive_closed_loop_searchs_choice(study, exhaustive, objective):
    expected, value = _best(study, exhaustive, objective)
    result = energyopt.optimise(study, vary="drivetrain", objective=objective)
    chosen = {axis: (t["motor"], t["gearbox"], t["drive"]) for axis, t in result.stats["drivetrain"].items()}
    assert chosen == {axis: (t.motor, t.gearbox, t.drive) for axis, t in expected.items()}
    if objective == "energy":
        assert result.optimised.cycle_energy_j == pytest.approx(value, rel=1e-12)
    infeasible = sum(1 for row in exhaustive if not row[4])
    assert 0 < infeasible < len(exhaustive)                  # the limits decide some, not all
    assert result.stats["candidates_evaluated"] < len(exhaustive) / 20    # the screen spares the closed loop


def test_the_optimum_is_within_every_limit_and_re_simulates_from_its_written_study(study, tmp_path):
    result = energyopt.optimise(study, vary="drivetrain")
    written = result.save(tmp_path)
    again = energyopt.simulate(energyopt.load_study(tmp_path / "optimised_study.toml"))
    assert again.cycle_energy_j == pytest.approx(result.optimised.cycle_energy_j, rel=1e-9)
    verdicts = sizing(result.optimised_study, again)
    assert not again.summary()["faults"]
    assert all(u.utilisation <= 1.0 for v in verdicts for u in v.limits)
    assert set(result.stats["sizing"]["baseline"]) == set(result.stats["sizing"]["optimised"]) == {"A2", "A3"}
    doc = result.optimised_document["axes"]
    for axis, t in result.stats["drivetrain"].items():
        catalogue = study.drivetrain.catalogue
        assert doc[axis]["gearbox_overrides"]["gear_ratio"] == catalogue.gearboxes[t["gearbox"]].gear_ratio
        assert doc[axis]["motor"] == catalogue.motors[t["motor"]].written
        assert t["price"] == price(study.drivetrain, Train(t["motor"], t["gearbox"], t["drive"]))
    assert any(p.name == "report.html" for p in written)


def test_studies_that_differ_only_in_their_motors_and_gears_share_one_compiled_step(study):
    from energyopt.optimisers.drivetrain import with_drivetrain
    options = trains(study.drivetrain)
    other = with_drivetrain(study, {"A2": options[0], "A3": options[-1]})
    assert study.mechanics.fingerprint != other.mechanics.fingerprint
    assert step_key(study) == step_key(other)


def test_the_step_with_the_armature_as_a_parameter_is_pinocchios_mass_matrix(study):
    """The compiled step's multibody terms take the reflected rotors as a parameter: M(q) with any armature is
    pinocchio's CRBA of the model with that armature."""
    import casadi as ca
    import pinocchio as pin
    dyn = study.mechanics.symbolic()
    q, v, arm = (ca.SX.sym(s, 2) for s in ("q", "v", "arm"))
    terms = ca.Function("terms", [q, v, arm], list(dyn.terms(q, v, arm)))
    model = pin.Model(study.mechanics.model)
    data = model.createData()
    rng = np.random.default_rng(7)
    for _ in range(3):
        qk, armature = rng.uniform(-1, 1, 2), rng.uniform(0.5, 20.0, 2)
        model.armature[:2] = armature
        M = pin.crba(model, data, study.mechanics.model_coordinates(qk))
        M = np.triu(M) + np.triu(M, 1).T
        assert np.allclose(np.array(terms(qk, np.zeros(2), armature)[0]), M, rtol=1e-10, atol=1e-10)


def test_drive_trains_with_the_trajectory_beat_both_decisions_alone(study):
    result = energyopt.optimise(study, vary="drivetrain,trajectory")
    steps = {row["step"]: row["cycle_energy_j"] for row in result.stats["steps"]}
    chosen = result.optimised.cycle_energy_j
    assert chosen < steps["trajectory alone"] and chosen < steps["drivetrain alone"] < steps["as written"]
    assert result.optimised.duration_s == pytest.approx(result.baseline.duration_s, abs=1e-9)    # same cycle time


def test_a_study_without_a_drivetrain_table_or_with_a_bad_catalogue_is_refused(tmp_path):
    with pytest.raises(InputError) as err:
        energyopt.optimise(energyopt.load_study(REPO / "studies" / "pick_and_place" / "study.toml"), vary="drivetrain")
    assert err.value.field == "drivetrain"
    bad = CATALOGUE.read_text().replace('peak_output_torque_nm = { value = 330.0', 'peak_output_torque_nm = { value = 33.0')
    (tmp_path / "bad.toml").write_text(bad)
    study_file = tmp_path / "study.toml"
    study_file.write_text(tomli_w.dumps({"extends": str(DRIVETRAIN_STUDY), "drivetrain": {"catalogue": "bad.toml"}}))
    with pytest.raises(InputError) as err:
        energyopt.load_study(study_file)
    assert err.value.field.endswith("gearboxes.strain_wave_50.peak_output_torque_nm") and "rated" in err.value.problem
    study_file.write_text(tomli_w.dumps({"extends": str(DRIVETRAIN_STUDY),
                                         "drivetrain": {"catalogue": "drivetrain_400v", "axes": ["A9"]}}))
    with pytest.raises(InputError) as err:
        energyopt.load_study(study_file)
    assert err.value.field == "drivetrain.axes" and "A2" in err.value.problem


def test_the_peak_current_objective_trades_energy_for_a_lower_peak_within_every_limit(study):
    by_energy = energyopt.optimise(study, vary="drivetrain")
    by_peak = energyopt.optimise(study, vary="drivetrain", objective="peak-current")
    assert by_peak.optimised.peak_supply_current_a <= by_energy.optimised.peak_supply_current_a + 1e-12
    assert by_peak.optimised.cycle_energy_j >= by_energy.optimised.cycle_energy_j - 1e-9
    over = [name for v in by_peak.stats["sizing"]["optimised"].values() for name in v["over"]]
    assert not over and not by_peak.optimised.summary()["faults"]


def test_the_cost_optimum_beats_a_sizing_tools_cheapest_fit_over_the_machines_life(study):
    """The practitioner's alternative, a quasi-static sizing tool's pick (per axis the cheapest train its check
    passes), run in closed loop beside the decision: within its limits, cheaper to buy, dearer over the life."""
    from energyopt.optimisers.core import life_cost
    result = energyopt.optimise(study, vary="drivetrain", objective="cost")
    rule = result.stats["sizing_tool_rule"]
    assert rule["within_limits"] and set(rule["drivetrain"]) == {"A2", "A3"}
    optimum = result.stats["cost"]["optimised"]
    assert rule["price"] <= optimum["hardware"]                    # the cheapest fit is the cheapest to buy
    over_life = life_cost(study, rule["cycle_energy_j"], result.cycle_time_s, rule["price"])["total"]
    assert optimum["total"] <= over_life


def test_a_catalogue_too_small_for_the_motion_is_refused_naming_the_limits_it_went_over(tmp_path, capsys):
    from energyopt.cli import main
    (tmp_path / "tiny.toml").write_text(
        '[motors.small]\nmotor = "premo_1c_320v"\nprice_eur = { value = 780.0, source = "test" }\n'
        '[gearboxes.g50]\ngear_ratio = { value = 50.0, source = "test" }\n'
        'efficiency_forward = { value = 0.87, source = "test" }\nefficiency_backward = { value = 0.82, source = "test" }\n'
        'rated_output_torque_nm = { value = 140.0, source = "test" }\npeak_output_torque_nm = { value = 330.0, source = "test" }\n'
        'price_eur = { value = 1450.0, source = "test" }\n'
        '[drives.d5]\ndrive = "compact_servo_400v_5a"\nprice_eur = { value = 850.0, source = "test" }\n')
    study = tmp_path / "study.toml"
    study.write_text(tomli_w.dumps({"extends": str(DRIVETRAIN_STUDY), "drivetrain": {"catalogue": "tiny.toml"}}))
    assert main(["optimise", str(study), "--vary", "drivetrain", "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "drivetrain.catalogue: no train of the catalogue runs the study's motion within every limit" in err
    assert "most often: refused, axes.A2.initial_position_rad: holding this position needs" in err
    assert "Traceback" not in err and not (tmp_path / "out").exists()
