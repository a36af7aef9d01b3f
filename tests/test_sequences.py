"""Parallel sequences of a cell: the study format, the periodic steady state, and the sequencing optimiser
(its fast tier against exhaustive search, precedence in closed loop, exact re-simulation, determinism)."""

from __future__ import annotations

import copy
import itertools

import numpy as np
import pytest

import energyopt
from energyopt.report.optimisation import write_result
from conftest import REPO, write_study
from energyopt.cli import main
from energyopt.optimisers.core import cycle_energy, peak_supply_current
from energyopt.optimisers.sequence import OffsetEvaluator, _starts, _with_starts, optimise_sequence
from energyopt.sim.setup import SETTLED_V

CELL = REPO / "studies" / "cell_sequencing" / "study.toml"


def small_cell() -> dict:
    """Three mechanisms in a 1.6 s cycle (800 offsets per sequence on the 2 ms grid, 640 000 combinations:
    the optimiser searches, an exhaustive pass in the test is still affordable)."""
    doc = energyopt.load_study(CELL).document
    doc = copy.deepcopy(doc)
    doc["study"]["name"] = "small_cell"
    doc["simulation"]["cycle_time_s"] = 1.6
    robot, table, turnover = (doc["sequences"][k]["moves"] for k in ("robot", "table", "turnover"))
    robot[0]["dwell_s"] = robot[1]["dwell_s"] = 0.1
    table[0]["dwell_s"] = table[1]["dwell_s"] = 0.1
    turnover[0]["targets_rad"] = {"F": 0.0}              # a quarter turn up to horizontal and back
    turnover[0]["dwell_s"] = turnover[1]["dwell_s"] = 0.1
    return doc


def path_cell() -> dict:
    """The small cell with the robot's lift as a path move through a waypoint (time-optimal as written)."""
    doc = small_cell()
    doc["study"]["name"] = "path_cell"
    lift = doc["sequences"]["robot"]["moves"][0]
    del lift["targets_rad"]
    lift["path"] = {"axes": ["A2", "A3"], "waypoints_rad": [[-0.8727, 1.7453], [-1.15, 1.85], [-1.3963, 1.8326]]}
    lift["timing"] = "time-optimal"
    return doc


@pytest.fixture(scope="module")
def cell():
    study = energyopt.load_study(CELL)
    return study, energyopt.simulate(study)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    path = write_study(tmp_path_factory.mktemp("small_cell"), small_cell())
    study = energyopt.load_study(path)
    return study, optimise_sequence(study, objective="peak-current", seed=0)


def test_the_periodic_steady_cycle_repeats_and_its_books_close(cell):
    study, result = cell
    s = result.summary()
    assert s["faults"] == [] and s["periodic"]["cycles_to_settle"] >= 1
    assert s["duration_s"] == pytest.approx(study.simulation.cycle_time_s)
    bus = result.bus_series[0]
    assert abs(bus.voltage_v[-1] - bus.voltage_v[0]) <= SETTLED_V
    assert abs(s["buses"]["bus"]["books_residual_j"]) <= 1e-6
    # steady: the cycle's grid energy is import - export, the capacitor's change is next to nothing
    assert abs(s["buses"]["bus"]["capacitor_energy_change_j"]) < 0.5
    coils = sum(a.drivetrain.brake.coil_power_w for a in study.axes) / 0.9 * study.simulation.cycle_time_s
    assert cycle_energy(s) == pytest.approx(s["buses"]["bus"]["grid_import_energy_j"]
                                            - s["buses"]["bus"]["grid_export_energy_j"] + coils)
    # every axis ends the cycle where it began it (the cycle repeats)
    assert np.allclose(result.position[-1], result.position[0], atol=1e-3)
    # each drive's energy is the sum of its terms
    for a in s["axes"].values():
        assert a["energy_j"] == pytest.approx(sum(a[k] for k in ("mechanical_energy_j", "copper_loss_j", "iron_loss_j",
                                                                  "friction_loss_j", "gear_loss_j", "inverter_loss_j",
                                                                  "magnetic_energy_change_j")), rel=1e-9, abs=1e-9)


def test_the_fast_tier_agrees_with_the_closed_loop_on_the_baseline(cell):
    study, result = cell
    fast = OffsetEvaluator(study, result, "peak-current")
    _, energy, peak, violation = fast.evaluate(fast.base_starts[None])
    assert violation[0] == 0.0
    assert energy[0] == pytest.approx(cycle_energy(result.summary()), rel=0.01)
    assert peak[0] == pytest.approx(peak_supply_current(result), rel=0.05)


def test_precedence_holds_in_the_closed_loop_optimum(small):
    """The table swivels only after the robot has lifted the part: between the lift's start and the swivel's
    start the closed-loop A2 reaches the lift's target and stands, in the baseline and in the optimum."""
    study, result = small
    robot, table = study.sequences[0], study.sequences[1]
    lift, swivel = robot.moves[0], table.moves[0]
    a2 = study.axis_names.index("A2")
    target = study.moves[lift].targets["A2"]
    for r in (result.baseline, result.optimised):
        assert r.summary()["faults"] == []
        steps = len(r.time_s) - 1
        i0 = int(round(r.move_starts_s[lift] / r.step_s))
        i1 = int(round(r.move_starts_s[swivel] / r.step_s))
        window = np.arange(i0, i1 if i1 >= i0 else i1 + steps) % steps      # the same cycle, unwrapped
        reached = np.abs(r.position[window, a2] - target) < 2e-3
        assert reached.any() and np.min(np.abs(r.velocity[window[reached], a2])) < 0.02
    assert result.stats["sequence"]["offsets_s"] != result.stats["sequence"]["baseline_offsets_s"]


def test_the_optimiser_is_within_1_percent_of_an_exhaustive_search_on_the_bus_grid(small):
    """Every combination of the two free offsets on the 2 ms grid through the fast tier, the best ten
    re-simulated in closed loop: the optimiser's closed-loop optimum is within 1 % of the best of them."""
    study, result = small
    baseline = result.baseline
    fast = OffsetEvaluator(study, baseline, "peak-current")
    G = fast.grid_points
    grid = np.array(list(itertools.product(range(G), repeat=2)), dtype=float) * fast.bus
    scores = fast.evaluate(_starts(fast.base_starts, grid, study.simulation.cycle_time_s))[0]
    best = [_starts(fast.base_starts, grid[r:r + 1], study.simulation.cycle_time_s)[0]
            for r in np.argsort(scores)[:10]]
    exhaustive = min(peak_supply_current(energyopt.simulate(_with_starts(study, list(b)))) for b in best)
    found = peak_supply_current(result.optimised)
    assert found <= 1.01 * exhaustive
    assert found < 0.8 * peak_supply_current(baseline)


def test_the_written_optimum_re_simulates_exactly(small, tmp_path):
    study, result = small
    write_result(result, tmp_path)
    again = energyopt.simulate(energyopt.load_study(tmp_path / "optimised_study.toml"))
    assert peak_supply_current(again) == pytest.approx(peak_supply_current(result.optimised), rel=1e-12)
    assert cycle_energy(again.summary()) == pytest.approx(cycle_energy(result.optimised.summary()), rel=1e-12)
    assert (tmp_path / "sequence.png").stat().st_size > 10_000


def test_the_search_is_deterministic_for_a_seed(small):
    study, result = small
    again = optimise_sequence(study, objective="peak-current", seed=0)
    assert again.stats["sequence"]["offsets_s"] == result.stats["sequence"]["offsets_s"]


def test_a_free_order_is_searched_within_its_moves_only(tmp_path):
    """The table gets a third move and may run its first two in either order: the optimum's order permutes
    only those two, keeps the precedence with its move, and the written study reproduces it exactly."""
    doc = small_cell()
    table = doc["sequences"]["table"]
    swivel, back = table["moves"]
    half = {"name": "half", "targets_rad": {"T": 0.7854}, "dwell_s": 0.05}
    swivel["dwell_s"] = back["dwell_s"] = 0.05
    table["moves"] = [swivel, half, back]
    table["free_order"] = ["swivel", "half"]
    doc["simulation"]["cycle_time_s"] = 1.8
    study = energyopt.load_study(write_study(tmp_path, doc))
    result = optimise_sequence(study, objective="peak-current", seed=0)
    assert result.stats["orders_evaluated"] == 2
    order = result.stats["sequence"]["order"]["table"]
    assert sorted(order[:2]) == ["half", "swivel"] and order[2] == "back"
    assert all(c["order"]["robot"] == ["lift", "lower"] for c in result.stats["candidates"].values())
    assert {tuple(c["order"]["table"]) for c in result.stats["candidates"].values()} == {
        ("swivel", "half", "back"), ("half", "swivel", "back")}                # both orders reached the closed loop
    write_result(result, tmp_path / "out")
    again = energyopt.simulate(energyopt.load_study(tmp_path / "out" / "optimised_study.toml"))
    assert peak_supply_current(again) == pytest.approx(peak_supply_current(result.optimised), rel=1e-12)
    import tomllib
    written = tomllib.loads((tmp_path / "out" / "optimised_study.toml").read_text())
    assert [m["name"] for m in written["sequences"]["table"]["moves"]] == order


def _bad(doc_change):
    doc = small_cell()
    doc_change(doc)
    return doc


@pytest.mark.parametrize("change, phrase", [
    (lambda d: d["sequences"]["table"]["moves"][0].update(after="conveyor.0"), "no sequence 'conveyor'"),
    (lambda d: d["sequences"]["table"]["moves"][0].update(after="robot.place"), "has no move 'place'"),
    (lambda d: d["sequences"]["robot"]["moves"][0].update(after="table.back"), "wait for each other in a cycle"),
    (lambda d: d["sequences"]["table"].update(axes=["T", "A2"]), "already in sequence robot"),
    (lambda d: d["sequences"]["table"].update(offset_s=1.6), "offset_s"),
    (lambda d: d["sequences"]["table"]["moves"][1].update(targets_rad={"T": 0.5}), "return every axis to its start"),
    (lambda d: d.update(moves=[{"targets_rad": {"A2": -1.0}}]), "either one move list"),
    (lambda d: d["simulation"].pop("cycle_time_s"), "cycle_time_s: missing"),
    (lambda d: d["sequences"]["table"]["moves"][0].update(targets_rad={"F": 0.0}), "not in this sequence"),
    (lambda d: d["simulation"].update(cycle_time_s=1.0), "at most simulation.cycle_time_s"),
    (lambda d: d["sequences"]["table"]["moves"][0].update(after_delay_s=-1.0), "after_delay_s"),
    (lambda d: d["sequences"]["table"].update(free_order=["swivel", "spin"]), "free_order"),
    (lambda d: d["sequences"]["robot"].update(free_order=["lift"]), "two or more distinct names"),
    (lambda d: (d["sequences"]["robot"]["moves"][0].pop("name"), d["sequences"]["robot"]["moves"][1].pop("name"),
                d["sequences"]["robot"].update(free_order=["0", "1"]),
                d["sequences"]["table"]["moves"][0].update(after="robot.0")), "not digits only"),
    (lambda d: (d["sequences"]["robot"].update(free_order=["lift", "lower"]),
                d["sequences"]["table"]["moves"][0].update(after="robot.0")), "by name, not by index"),
])
def test_bad_sequences_are_clear_errors(tmp_path, capsys, change, phrase):
    path = write_study(tmp_path, _bad(change))
    assert main(["simulate", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert phrase in err and "Traceback" not in err and err.strip().splitlines()[-1].startswith("energyopt: error:")
    assert not (tmp_path / "out").exists()


def test_the_limit_optimiser_works_on_a_periodic_steady_cycle(tmp_path):
    """The reference study run periodically at its own cycle (1.944 s): the optimum costs less steady-cycle
    energy than the baseline, keeps the cycle and re-simulates exactly from its file."""
    from energyopt.optimisers.limits import optimise
    study = energyopt.load_study(REPO / "studies" / "pick_and_place" / "study.toml", ["simulation.cycle_time_s=1.944"])
    result = optimise(study, generations=10)
    base, opt = result.baseline.summary(), result.optimised.summary()
    assert "periodic" in base and "periodic" in opt and opt["faults"] == []
    assert opt["duration_s"] == pytest.approx(1.944)
    assert cycle_energy(opt) < cycle_energy(base)
    write_result(result, tmp_path)
    again = energyopt.simulate(energyopt.load_study(tmp_path / "optimised_study.toml"))
    assert cycle_energy(again.summary()) == pytest.approx(cycle_energy(opt), rel=1e-12)


def test_vary_sequence_needs_sequences_and_the_other_optimisers_refuse_a_cell(tmp_path, capsys):
    reference = REPO / "studies" / "pick_and_place" / "study.toml"
    assert main(["optimise", str(reference), "--vary", "sequence", "--out", str(tmp_path / "a")]) == 2
    assert "two or more [sequences" in capsys.readouterr().err
    assert main(["optimise", str(CELL), "--vary", "limits", "--out", str(tmp_path / "b")]) == 2
    assert "--vary sequence" in capsys.readouterr().err
    assert main(["optimise", str(CELL), "--vary", "trajectory", "--out", str(tmp_path / "b")]) == 2
    assert "runs periodically" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_limits_and_sequence_jointly_beat_the_sequence_alone_and_re_simulate_exactly(tmp_path):
    """--vary limits,sequence on the shipped cell (2.8 s cycle with slack): slower sequences where they fit,
    offsets searched again; the steady cycle costs less than with the offsets alone, and the written study
    (the chosen speeds as its moves' limits) reproduces it."""
    from energyopt.optimisers.sequence import optimise_limits_and_sequence
    study = energyopt.load_study(CELL)
    joint = optimise_limits_and_sequence(study, objective="energy")
    alone = optimise_sequence(study, objective="energy")
    assert joint.optimised.summary()["faults"] == []
    assert cycle_energy(joint.optimised.summary()) < cycle_energy(alone.optimised.summary())
    assert any(k < 1.0 for k in joint.stats["speed_factors"].values())
    write_result(joint, tmp_path)
    again = energyopt.simulate(energyopt.load_study(tmp_path / "optimised_study.toml"))
    assert cycle_energy(again.summary()) == pytest.approx(cycle_energy(joint.optimised.summary()), rel=1e-12)
