"""Limit optimiser and fast tier: agreement with the closed loop, grid-search optimum, honest reporting."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

import energyopt
from conftest import REFERENCE_STUDY, single_axis_document, write_study
from energyopt.cli import main
from energyopt.sim.fast import FastEvaluator, reference_with, study_limits
from energyopt.optimisers.core import cycle_energy, peak_supply_current
from energyopt.optimisers.limits import SearchSpace, _Problem, optimise


def test_fast_tier_agrees_with_closed_loop(reference_result):
    """Reference study: fast-tier energy within 2 % of the closed-loop simulator, per axis and for the grid."""
    study, result = reference_result
    summary = result.summary()
    evaluator = FastEvaluator(study)
    fast = evaluator.evaluate([reference_with(study, study_limits(study), evaluator.sample_s)])
    for k, name in enumerate(study.axis_names):
        assert fast.axis_energy_j[0, k] == pytest.approx(summary["axes"][name]["energy_j"], rel=0.02)
        assert fast.peak_current_a[0, k] == pytest.approx(summary["axes"][name]["peak_current_a"], rel=0.02)
    assert fast.cycle_energy_j[0] == pytest.approx(cycle_energy(summary), rel=0.02)
    assert fast.grid_import_j[0] == pytest.approx(summary["buses"]["bus"]["grid_import_energy_j"], rel=0.02)
    # the two inverse-dynamics backends (compiled symbolic RNEA, pinocchio.rnea) give the same torques
    ref = reference_with(study, study_limits(study), evaluator.sample_s)
    a = evaluator.inverse_dynamics(ref.position, ref.velocity, ref.acceleration)
    b = FastEvaluator(study, backend="pinocchio").inverse_dynamics(ref.position, ref.velocity, ref.acceleration)
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)


def _small_study(tmp_path):
    doc = single_axis_document("pendulum", "hinge", 0.0, [{"targets_rad": {"X": 1.2}, "dwell_s": 0.6}],
                               max_velocity_rad_s=4.0, max_acceleration_rad_s2=20.0, max_jerk_rad_s3=400.0)
    doc["bus"] = {"supply": "diode_rectifier_400v"}
    return energyopt.load_study(write_study(tmp_path, doc))


def test_optimum_matches_dense_grid_search(tmp_path):
    study = _small_study(tmp_path)
    result = optimise(study, objective="energy", seed=3, generations=30, population=10)
    space = SearchSpace(study)
    assert space.dim == 3
    evaluator = FastEvaluator(study)
    base = result.baseline.summary()
    problem = _Problem(study, space, evaluator, result.cycle_time_s, "energy", 0.0,
                       (cycle_energy(base), peak_supply_current(result.baseline)))
    axis = np.linspace(0.0, 1.0, 17)
    grid = np.array(list(itertools.product(axis, axis, axis))).T
    scores = np.concatenate([problem(grid[:, k:k + 500]) for k in range(0, grid.shape[1], 500)])
    best_grid = scores.min()
    assert best_grid < 1.0                            # the grid finds a saving too
    optimum = problem(space.encode(result.limits)[:, None])[0]
    assert optimum <= best_grid * 1.01
    # closed loop: the reported optimum is what the closed loop gives, and it saves energy
    assert cycle_energy(result.optimised.summary()) < cycle_energy(base)
    assert result.savings.energy_j == pytest.approx(cycle_energy(base) - cycle_energy(result.optimised.summary()))


def test_cycle_time_holds_in_closed_loop(tmp_path):
    study = _small_study(tmp_path)
    own = energyopt.simulate(study).duration_s - study.simulation.start_delay_s
    shorter = 0.8 * own
    result = optimise(study, objective="peak-current", max_cycle_time_s=shorter, seed=1, generations=8)
    assert result.optimised.duration_s <= study.simulation.start_delay_s + shorter + study.simulation.step_s + 1e-9
    assert result.optimised.summary()["faults"] == []


def test_unreachable_cycle_time_is_a_clear_error(tmp_path, capsys):
    study_path = write_study(tmp_path, _small_study(tmp_path).document, "small.toml")
    status = main(["optimise", str(study_path), "--max-cycle-time", "0.05", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert status == 2 and "cannot be met" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_reference_study_optimum_resimulates_to_the_reported_numbers(tmp_path, capsys):
    out = tmp_path / "opt"
    status = main(["optimise", str(REFERENCE_STUDY), "--out", str(out), "--generations", "8", "--population", "5"])
    assert status == 0
    report = json.loads((out / "optimisation.json").read_text())
    for key in ("baseline", "optimised", "limits", "savings", "cycle_time_s", "solver"):
        assert key in report
    baseline, optimised = report["baseline"], report["optimised"]
    # savings are computed from the two closed-loop runs, whatever they are
    assert report["savings"]["energy_j"] == pytest.approx(baseline["cycle_energy_j"] - optimised["cycle_energy_j"])
    assert report["savings"]["energy_j"] >= 0.0
    # the written study runs unchanged and reproduces the reported closed-loop numbers exactly
    status = main(["simulate", str(out / "optimised_study.toml"), "--out", str(tmp_path / "sim"), "--no-plots"])
    assert status == 0
    again = json.loads((tmp_path / "sim" / "summary.json").read_text())
    assert again["total_energy_j"] == pytest.approx(optimised["total_energy_j"], rel=1e-12)
    assert again["buses"]["bus"]["grid_import_energy_j"] == pytest.approx(optimised["buses"]["bus"]["grid_import_energy_j"], rel=1e-12)
    assert again["duration_s"] == pytest.approx(baseline["duration_s"])   # same cycle time
    for name in ("report.md", "before_after.png"):
        assert (out / name).stat().st_size > 0


def test_library_call_is_deterministic(tmp_path):
    study = _small_study(tmp_path)
    first = energyopt.optimise(study, objective="weighted", weight=0.5, seed=7, generations=4, population=5)
    second = energyopt.optimise(study, objective="weighted", weight=0.5, seed=7, generations=4, population=5)
    assert first.to_dict()["limits"] == second.to_dict()["limits"]
    assert first.to_dict()["optimised"]["total_energy_j"] == second.to_dict()["optimised"]["total_energy_j"]


def test_bad_optimiser_arguments_exit_2(tmp_path, capsys):
    path = write_study(tmp_path, _small_study(tmp_path).document, "small.toml")
    assert main(["optimise", str(path), "--weight", "-1", "--objective", "weighted"]) == 2
    assert "weight" in capsys.readouterr().err
    assert main(["optimise", str(path), "--generations", "0"]) == 2
    assert main(["optimise", str(path), "--objective", "cheapest"]) == 2
