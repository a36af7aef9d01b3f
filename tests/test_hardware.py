"""The DC-link hardware decision (--vary hardware), the cost objective and the cell compositions, against
exhaustive closed-loop search written here, hand arithmetic and exact re-simulation of the written optimum."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from conftest import REPO, write_study
from energyopt import optimise
from energyopt.cli import main
from energyopt.sim.simulate import simulate
from energyopt.study import load_study

CELL = REPO / "studies" / "cell_sequencing" / "study.toml"
CELL_AXES = ["A2", "A3", "T", "F"]
#: the small catalogue of these tests: name -> (data file, price)
SUPPLIES = {"diode": ("diode_rectifier_400v", 900.0), "compact": ("compact_converter_400v", 250.0)}
RESISTORS = {"r100": ("brake_chopper_100ohm", 60.0), "r33": ("brake_chopper_33ohm", 180.0)}
MODULES = {"c05": (0.5e-3, 200.0), "c2": (2.0e-3, 550.0)}


def _sourced(value):
    return {"value": value, "source": "test value"}


def _catalogue(tmp_path, **changes) -> str:
    doc = {"capacitor_modules": {n: {"capacitance_f": _sourced(c), "price_eur": _sourced(p)} for n, (c, p) in MODULES.items()},
           "brake_resistors": {n: {"chopper": f, "price_eur": _sourced(p)} for n, (f, p) in RESISTORS.items()},
           "supplies": {n: {"supply": f, "price_eur": _sourced(p)} for n, (f, p) in SUPPLIES.items()}}
    for dotted, value in changes.items():
        table = doc
        *head, last = dotted.split(".")
        for part in head:
            table = table[part]
        if value is None:
            del table[last]
        else:
            table[last] = value
    return str(write_study(tmp_path, doc, "catalogue.toml"))


def _cell(tmp_path, max_modules=2, economics=None, **catalogue_changes):
    doc = {"extends": str(CELL), "study": {"name": "cell_hardware"},
           "hardware": {"catalogue": _catalogue(tmp_path, **catalogue_changes), "max_modules": max_modules}}
    if economics:
        doc["economics"] = economics
    return write_study(tmp_path, doc, "cell_hardware.toml")


def _exhaustive(tmp_path, economics):
    """Every combination of the small catalogue as its own study (the [bus] table written here, not by the
    optimiser), simulated in closed loop and priced by hand: (cost, energy, choice) per combination."""
    rows = []
    sets = [c for n in range(3) for c in itertools.combinations_with_replacement(sorted(MODULES), n)]
    for s, r, m in itertools.product(SUPPLIES, RESISTORS, sets):
        doc = {"extends": str(CELL), "bus": {"axes": CELL_AXES, "supply": SUPPLIES[s][0], "chopper": RESISTORS[r][0],
                                             "extra_capacitance_f": sum(MODULES[x][0] for x in m)}}
        result = simulate(load_study(write_study(tmp_path, doc, "combination.toml")))
        summary = result.summary()
        bus = summary["buses"]["bus"]
        energy = bus["grid_import_energy_j"] - bus["grid_export_energy_j"]      # a periodic steady cycle
        energy += 4 * 12.0 / 0.9 * 2.8            # the four brake coils (12 W, 24 V supply at 90 %) over the cycle
        cycles = 3600.0 / 2.8 * economics["operating_hours_per_year"] * economics["years"]
        price = SUPPLIES[s][1] + RESISTORS[r][1] + sum(MODULES[x][1] for x in m)
        rows.append((price + energy / 3.6e6 * economics["energy_price_per_kwh"] * cycles, energy, (s, r, m)))
    return rows


def test_hardware_choice_is_the_exhaustive_optimum_and_the_cost_is_the_hand_calculation(tmp_path):
    economics = {"energy_price_per_kwh": 0.30, "operating_hours_per_year": 5000.0, "years": 7.0}
    study = load_study(_cell(tmp_path, economics=economics))
    result = optimise(study, vary="hardware", objective="cost")
    rows = _exhaustive(tmp_path, economics)
    assert len(rows) == 2 * 2 * 6
    best_cost, best_energy, (s, r, m) = min(rows)
    chosen = result.stats["hardware"]["bus"]
    assert (chosen["supply"], chosen["brake_resistor"], tuple(chosen["capacitor_modules"])) == (s, r, m)
    cost = result.stats["cost"]["optimised"]
    assert cost["total"] == pytest.approx(best_cost, rel=1e-9)
    # the split, by hand: hardware price of the choice + energy over 3600 / 2.8 * 5000 * 7 cycles at 0.30 /kWh
    assert cost["hardware"] == pytest.approx(SUPPLIES[s][1] + RESISTORS[r][1] + sum(MODULES[x][1] for x in m))
    assert cost["energy"] == pytest.approx(best_energy / 3.6e6 * 0.30 * 3600 / 2.8 * 5000 * 7, rel=1e-9)
    # the study as written: the diode module with the 33 ohm resistor, no module
    base = result.stats["cost"]["baseline"]
    assert base["hardware"] == pytest.approx(900.0 + 180.0)
    assert base["total"] == pytest.approx(next(c for c, e, k in rows if k == ("diode", "r33", ())), rel=1e-9)
    # the energy objective picks the least energy of the same runs
    by_energy = optimise(study, vary="hardware", objective="energy")
    assert by_energy.stats["hardware"]["bus"]["supply"] == min(rows, key=lambda x: x[1])[2][0]
    assert by_energy.to_dict()["optimised"]["cycle_energy_j"] == pytest.approx(min(e for _, e, _ in rows), rel=1e-9)


def _score(result, norm):
    d = result.to_dict()["optimised"]
    return d["cycle_energy_j"] / norm


def test_hardware_with_sequence_is_never_worse_than_either_alone_and_re_simulates_exactly(tmp_path):
    doc = {"extends": str(_two_mechanism_cell(tmp_path)), "hardware": {"catalogue": _catalogue(tmp_path), "max_modules": 1}}
    study = load_study(write_study(tmp_path, doc, "two_mechanisms_priced.toml"))
    composed = optimise(study, vary="hardware,sequence", objective="weighted", pareto=True)
    alone = [optimise(study, vary=k, objective="weighted") for k in ("sequence", "hardware")]
    e0 = composed.to_dict()["baseline"]["cycle_energy_j"]
    i0 = composed.to_dict()["baseline"]["peak_supply_current_a"]

    def weighted(r):
        d = r.to_dict()["optimised"]
        return d["cycle_energy_j"] / e0 + d["peak_supply_current_a"] / i0
    assert weighted(composed) <= min(weighted(r) for r in alone) + 1e-9
    steps = {s["step"]: s for s in composed.stats["steps"]}
    assert {"as written", "sequence alone", "hardware alone", "chosen"} <= set(steps)
    # the written optimum is a study that runs to the same numbers
    from energyopt.report.optimisation import write_result
    out = tmp_path / "out"
    write_result(composed, out, html=True)
    again = simulate(load_study(out / "optimised_study.toml"))
    assert again.summary()["buses"]["bus"]["grid_import_energy_j"] == pytest.approx(
        composed.optimised.summary()["buses"]["bus"]["grid_import_energy_j"], rel=1e-12)
    # the Pareto set: no point dominates another in (energy, current, price)
    front = np.array([[p["cycle_energy_j"], p["peak_supply_current_a"], p["hardware_price"]] for p in composed.pareto])
    assert len(front) >= 2
    for a, b in itertools.permutations(front, 2):
        assert not (np.all(a <= b) and np.any(a < b))
    assert "Pareto set" in (out / "report.html").read_text()


def _two_mechanism_cell(tmp_path):
    """The cell without its robot (its joints locked): the table swivels once the turnover unit has flipped."""
    from test_sequences import small_cell
    doc = small_cell()
    for name in ("A2", "A3"):
        del doc["axes"][name]
    doc["robot"]["locked_configuration"].update(joint_2=-0.8727, joint_3=1.7453)
    del doc["sequences"]["robot"]
    doc["bus"]["axes"] = ["T", "F"]
    doc["sequences"]["table"]["moves"][0]["after"] = "turnover.flip"
    return write_study(tmp_path, doc, "two_mechanisms.toml")


def test_trajectory_sequence_keeps_precedence_and_cycle_and_re_simulates_exactly(tmp_path):
    study = load_study(_two_mechanism_cell(tmp_path))
    result = optimise(study, vary="trajectory,sequence", objective="energy")
    motions = result.stats["motions"]
    d = result.to_dict()
    # never worse than the sequencing of the study's own motion (a candidate), nor than the uniform stretch
    assert d["optimised"]["cycle_energy_j"] <= motions["study's motion"]["cycle_energy_j"] + 1e-9
    assert d["optimised"]["cycle_energy_j"] <= motions["uniform stretch"]["cycle_energy_j"] + 1e-9
    assert result.stats["chosen_motion"] == "trajectories"
    from energyopt.report.optimisation import write_result
    out = tmp_path / "out"
    write_result(result, out, html=False)
    written = load_study(out / "optimised_study.toml")
    assert written.simulation.cycle_time_s == study.simulation.cycle_time_s
    assert any(m.streamed for m in written.moves)
    again = simulate(written)
    assert again.summary()["buses"]["bus"]["grid_import_energy_j"] == pytest.approx(
        result.optimised.summary()["buses"]["bus"]["grid_import_energy_j"], rel=1e-12)
    # precedence: the table swivels only once the turnover unit's flip has ended (in the re-simulated run)
    names = {(seq.name, n): k for seq in written.sequences for k, n in zip(seq.moves, seq.names)}
    assert again.move_starts_s[names[("table", "swivel")]] >= again.move_ends_s[names[("turnover", "flip")]] - 1e-9


def test_timing_sequence_times_the_path_moves_of_a_cell_and_re_simulates_exactly(tmp_path):
    from test_sequences import path_cell
    study = load_study(write_study(tmp_path, path_cell(), "path_cell.toml"))
    result = optimise(study, vary="timing,sequence", objective="energy")
    motions = result.stats["motions"]
    energy = result.to_dict()["optimised"]["cycle_energy_j"]
    assert energy <= min(m["cycle_energy_j"] for m in motions.values() if "cycle_energy_j" in m) + 1e-9
    assert energy < motions["study's timing"]["cycle_energy_j"]
    from energyopt.report.optimisation import write_result
    write_result(result, tmp_path / "out", html=False)
    lift = result.optimised_document["sequences"]["robot"]["moves"][0]
    assert "path" in lift and lift["timing"] == result.stats["chosen_motion"]
    again = simulate(load_study(tmp_path / "out" / "optimised_study.toml"))
    assert again.summary()["buses"]["bus"]["grid_import_energy_j"] == pytest.approx(
        result.optimised.summary()["buses"]["bus"]["grid_import_energy_j"], rel=1e-12)


@pytest.mark.parametrize("change, field", [
    ({"capacitor_modules.c05.price_eur": _sourced(-1.0)}, "capacitor_modules.c05.price_eur"),
    ({"capacitor_modules.c05.capacitance_f": 0.5e-3}, "capacitor_modules.c05.capacitance_f"),
    ({"capacitor_modules.c2.capacitance_f": _sourced(0.0)}, "capacitor_modules.c2.capacitance_f"),
    ({"brake_resistors.r33.chopper": "no_such_chopper"}, "brake_resistors.r33.chopper"),
    ({"supplies.diode.price_eur": _sourced(float("nan"))}, "supplies.diode.price_eur"),
    ({"supplies.compact.colour": "red"}, "supplies.compact.colour"),
    ({"supplies": None}, "supplies"),
])
def test_a_catalogue_with_a_bad_value_is_exit_2_naming_file_and_field(tmp_path, capsys, change, field):
    path = _cell(tmp_path, **change)
    out = tmp_path / "out"
    status = main(["optimise", str(path), "--vary", "hardware", "--objective", "cost", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert status == 2
    assert "catalogue.toml" in err and field in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("hardware, field", [
    ({"modules": {"bus": ["c9"]}}, "hardware.modules.bus"),
    ({"modules": {"bus": ["c05"]}}, "hardware.modules.bus"),          # 0.5 mF fitted, extra_capacitance_f is 0
    ({"modules": {"belt": []}}, "hardware.modules.belt"),
    ({"links": ["belt"]}, "hardware.links"),
    ({"max_modules": 99}, "hardware.max_modules"),
])
def test_a_bad_hardware_table_is_exit_2_naming_the_field(tmp_path, capsys, hardware, field):
    doc = {"extends": str(CELL), "hardware": {"catalogue": _catalogue(tmp_path), **hardware}}
    path = write_study(tmp_path, doc, "bad.toml")
    status = main(["simulate", str(path), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert status == 2 and field in err and "bad.toml" in err


def test_a_study_without_hardware_is_told_how_to_add_it(tmp_path, capsys):
    status = main(["optimise", str(CELL), "--vary", "hardware", "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert status == 2 and "[hardware]" in err and not (tmp_path / "o").exists()


def test_cost_objective_of_a_motion_kind_is_its_energy_optimum_priced(tmp_path):
    study = load_study(_cell(tmp_path, economics={"years": 5.0, "energy_price_per_kwh": 0.25}))
    result = optimise(study, vary="sequence", objective="cost")
    assert result.objective == "cost"
    base, opt = result.stats["cost"]["baseline"], result.stats["cost"]["optimised"]
    assert base["hardware"] == opt["hardware"] == pytest.approx(900.0 + 180.0)
    e = result.to_dict()["optimised"]["cycle_energy_j"]
    assert opt["energy"] == pytest.approx(e / 3.6e6 * 0.25 * 3600 / 2.8 * 4000 * 5, rel=1e-12)
    assert math.isclose(opt["total"], opt["hardware"] + opt["energy"])
    json.dumps(result.to_dict())
