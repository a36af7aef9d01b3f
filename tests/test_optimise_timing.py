"""optimise --vary timing: the energy-optimal timing of path moves at the cycle time, decided in closed loop."""

from __future__ import annotations

import copy

import json

import pytest
import tomli_w

import energyopt
from conftest import REFERENCE_STUDY, REPO
from energyopt.cli import main
from energyopt.optimisers.core import cycle_energy

PATH_STUDY = REPO / "studies" / "path_following" / "study.toml"


@pytest.fixture(scope="module")
def optimum(tmp_path_factory):
    out = tmp_path_factory.mktemp("timing") / "out"
    assert main(["optimise", str(PATH_STUDY), "--vary", "timing", "--max-cycle-time", "3.05", "--out", str(out)]) == 0
    return out, json.loads((out / "optimisation.json").read_text())


def test_timing_optimum_re_simulates_exactly_and_its_streams_reproduce_it(optimum, tmp_path):
    out, result = optimum
    assert result["vary"] == "timing" and result["cycle_time_s"] == pytest.approx(3.05)
    again = energyopt.simulate(energyopt.load_study(out / "optimised_study.toml"))
    assert cycle_energy(again.summary()) == pytest.approx(result["optimised"]["cycle_energy_j"], rel=1e-12)
    # the written setpoints, streamed as they are (CSP), give the same closed loop: they are the deployable result
    document = copy.deepcopy(energyopt.load_study(out / "optimised_study.toml").document)   # a plain, mutable copy
    move = document["moves"][0]
    document["moves"][0] = {"setpoints": str(out / "move_0_setpoints.csv"), "dwell_s": move["dwell_s"]}
    (tmp_path / "streamed.toml").write_text(tomli_w.dumps(document))
    streamed = energyopt.simulate(energyopt.load_study(tmp_path / "streamed.toml"))
    assert cycle_energy(streamed.summary()) == pytest.approx(result["optimised"]["cycle_energy_j"], rel=1e-9)


def test_the_closed_loop_chooses_the_cheapest_candidate(optimum):
    _, result = optimum
    candidates = result["solver"]["candidates"]
    chosen = result["solver"]["chosen"]
    assert set(candidates) == {"baseline", "uniform", "energy-optimal"}
    assert candidates[chosen]["cycle_energy_j"] == min(c["cycle_energy_j"] for c in candidates.values())
    assert result["optimised"]["cycle_energy_j"] == pytest.approx(candidates[chosen]["cycle_energy_j"])
    # with the spare time given to the path, the energy-optimal timing beats the uniform stretch into it
    assert candidates["energy-optimal"]["cycle_energy_j"] < candidates["uniform"]["cycle_energy_j"]
    assert result["optimised"]["duration_s"] <= 0.1 + 3.05 + 1e-3 + 1e-9   # one step of rounding, as the optimiser allows


@pytest.mark.parametrize("args, phrase", [
    ([str(REFERENCE_STUDY), "--vary", "timing"], "has none"),
    ([str(PATH_STUDY), "--vary", "timing", "--objective", "peak-current"], "allowed: energy"),
    ([str(PATH_STUDY), "--vary", "timing", "--pareto"], "--vary timing does not take this option"),
    ([str(PATH_STUDY), "--vary", "timing", "--max-cycle-time", "1.0"], "does not shorten a cycle"),
    ([str(PATH_STUDY)], "--vary timing"),
])
def test_timing_optimiser_input_errors(tmp_path, capsys, args, phrase):
    assert main(["optimise", *args, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert phrase in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
