"""The library door (issue 31): a planning script loads, changes, runs, compares, optimises and saves studies
with Python names, typed results and errors in its own words. The figures are held against independent
arithmetic on the result's own time series and books (the closed forms of docs/cli.md), not values captured once.
"""

from __future__ import annotations

import ast
import copy
import dataclasses
import math
import pickle
import pydoc
import subprocess
import sys

import numpy as np
import pytest

import energyopt
from conftest import REPO, pendulum_document, write_study
from energyopt.cli import FLAGS, main


@pytest.fixture(scope="module")
def pendulum(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pendulum")
    return energyopt.load_study(write_study(folder, pendulum_document("pendulum_lib")))


# --------------------------------------------------------------------------- a study is a value
def test_a_study_cannot_be_changed_in_place(pendulum):
    with pytest.raises(TypeError, match="read-only"):
        pendulum.moves[0].max_velocity["P"] = 1e4                    # the axis limit is 2 rad/s
    with pytest.raises(TypeError, match="read-only"):
        pendulum.document["moves"][0]["dwell_s"] = 5.0
    with pytest.raises(dataclasses.FrozenInstanceError, match="with_changes"):
        pendulum.moves = ()
    with pytest.raises(AttributeError, match="with_changes"):
        del pendulum.name
    with pytest.raises(ValueError, match="Move.dwell_s"):
        dataclasses.replace(pendulum.moves[0], dwell_s=-1.0)
    with pytest.raises(ValueError, match="Move.max_velocity"):
        dataclasses.replace(pendulum.moves[0], max_velocity={"P": math.nan})
    plain = copy.deepcopy(pendulum.document)                         # the way to a mutable copy
    plain["moves"][0]["dwell_s"] = 5.0
    assert type(plain) is dict and pendulum.document["moves"][0]["dwell_s"] == 0.2


def test_with_changes_gives_a_new_validated_study_and_leaves_the_old_one(pendulum):
    changed = pendulum.with_changes({"moves.0.dwell_s": 0.5, "axes.P.max_velocity_rad_s": 1.5})
    assert changed.moves[0].dwell_s == 0.5 and changed.axes[0].max_velocity == 1.5
    assert pendulum.moves[0].dwell_s == 0.2 and changed != pendulum
    # the same checks and words as the file and --set, the field by its dotted path, the parameter named
    with pytest.raises(energyopt.ArgumentError) as info:
        pendulum.with_changes({"moves.0.dwell_s": -1})
    assert info.value.parameter == "changes" and info.value.field == "moves.0.dwell_s" and ">= 0" in str(info.value)
    with pytest.raises(energyopt.ArgumentError, match="index '7' is not in 0..1"):
        pendulum.with_changes({"moves.7.dwell_s": 1.0})
    with pytest.raises(energyopt.InputError, match="max_velocity_rad_s"):
        pendulum.with_changes({"moves.0.max_velocity_rad_s.P": 1e4})
    with pytest.raises(TypeError, match="mapping"):
        pendulum.with_changes(["moves.0.dwell_s=0.3"])


def test_a_saved_study_loads_to_an_equal_study_from_another_folder(pendulum, tmp_path):
    changed = pendulum.with_changes({"moves.1.dwell_s": 0.25})
    path = changed.save(tmp_path / "elsewhere" / "variant.toml")
    assert not (tmp_path / "elsewhere" / ".variant.toml.part").exists()
    code = ("import energyopt, sys; s = energyopt.load_study(sys.argv[1]); "
            "print(s.moves[1].dwell_s, energyopt.simulate(s).cycle_energy_j.hex())")
    out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, cwd=tmp_path,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    dwell, energy = out.stdout.split()
    assert float(dwell) == 0.25 and float.fromhex(energy) == energyopt.simulate(changed).cycle_energy_j
    again = energyopt.load_study(path)
    assert again == changed and hash(again) == hash(changed) and again.to_dict() == changed.to_dict()
    assert energyopt.study_from_dict(changed.to_dict()) == changed
    assert pickle.loads(pickle.dumps(changed)) == changed
    with pytest.raises(energyopt.ArgumentError, match=".toml"):
        changed.save(tmp_path / "variant.txt")


def test_a_study_built_in_code_is_checked_like_a_file(tmp_path):
    document = pendulum_document("built")
    study = energyopt.study_from_dict(document)
    assert study.name == "built" and "built in code" in repr(study)
    bad = copy.deepcopy(document)
    bad["moves"][0]["targets_rad"]["P"] = 99.0
    with pytest.raises(energyopt.InputError, match=r"<document>: moves\[0\].targets_rad.P: is 99 rad"):
        energyopt.study_from_dict(bad)
    relative = copy.deepcopy(document)
    relative["robot"]["model"] = "robot/robot.urdf"          # a path: relative to base_dir
    with pytest.raises(energyopt.InputError, match="does not exist"):
        energyopt.study_from_dict(relative, base_dir=tmp_path)
    import shutil
    shutil.copytree(REPO / "robots" / "pendulum", tmp_path / "robot")
    assert energyopt.study_from_dict(relative, base_dir=tmp_path).axes[0].name == "P"
    with pytest.raises(TypeError):
        energyopt.study_from_dict("study.toml")


def test_shipped_studies_load_by_name_from_any_folder(tmp_path):
    names = energyopt.shipped_studies()
    assert {"pick_and_place", "kr10_six_axis", "cell_sequencing", "dc_bus_sharing/separate"} <= set(names)
    code = "import energyopt; s = energyopt.load_study('pick_and_place'); print(s.name, len(repr(s)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr
    name, length = out.stdout.split()
    assert name == "pick_and_place" and int(length) < 300
    with pytest.raises(energyopt.InputError, match="pick_and_place"):
        energyopt.load_study("pick_and_plac")        # the message lists the shipped names


def test_wrong_types_are_type_errors_that_say_what_to_pass(pendulum):
    with pytest.raises(TypeError, match="list of 'KEY=VALUE' strings"):
        energyopt.load_study(pendulum.path, overrides="moves.0.dwell_s=0.3")
    with pytest.raises(TypeError, match="load_study"):
        energyopt.simulate(str(pendulum.path))
    with pytest.raises(TypeError, match="max_cycle_time_s"):
        energyopt.optimise(pendulum, max_cycle_time=2.0)
    with pytest.raises(TypeError, match="Study"):
        energyopt.optimise(str(pendulum.path))


# --------------------------------------------------------------------------- results you can read
def test_result_figures_are_the_books_of_its_time_series(pendulum):
    result = energyopt.simulate(pendulum)
    summary = result.summary()
    bus = summary["buses"]["bus"]
    # a single run: what the grid gave less what the capacitor still holds, and the brake coil from the mains
    # (docs/cli.md, docs/standby.md)
    coil = pendulum.axes[0].drivetrain.brake.coil_power_w / pendulum.axes[0].drivetrain.control.supply_efficiency
    assert result.cycle_energy_j == pytest.approx(bus["grid_import_energy_j"] - bus["grid_export_energy_j"]
                                                  - bus["capacitor_energy_change_j"] + coil * result.duration_s,
                                                  rel=1e-12)
    link = result.bus_series[0]
    assert result.buses["bus"].capacitor_energy_change_j == pytest.approx(
        0.5 * link.capacitance_f * (link.voltage_v[-1] ** 2 - link.voltage_v[0] ** 2), rel=1e-12)
    assert result.peak_supply_current_a == float(np.max(np.abs(link.supply_current_a)))
    axis = result.axes["P"]
    assert axis.energy_j == pytest.approx(axis.consumed_energy_j - axis.recovered_energy_j, rel=1e-12)
    assert axis.peak_current_a == float(np.max(np.abs(result.current_a[:, 0])))
    assert axis.energy_j == result.axis_summary("P")["energy_j"] == result.axis_summary(0)["energy_j"]
    assert result.ok and result.faults == () and axis.faults == ()
    with pytest.raises(KeyError, match="axes: P"):
        result.axis_summary("A2")
    with pytest.raises(TypeError, match="read-only"):
        result.axes["P"] = axis


def test_the_dataframe_has_time_as_index_and_a_unit_in_every_column(pendulum):
    result = energyopt.simulate(pendulum)
    frame = result.to_dataframe()
    assert frame.index.name == "time_s" and np.array_equal(frame.index.to_numpy(), result.time_s)
    units = ("_rad", "_rad_s", "_nm", "_a", "_w", "_j", "_v")
    assert all(c.endswith(units) or c.endswith(".drive_state") for c in frame.columns), list(frame.columns)
    assert np.array_equal(frame["P.velocity_rad_s"].to_numpy(), result.velocity[:, 0])
    # the energy column is the integral of the power column (rectangle rule on the step's mean power)
    energy = np.concatenate([[0.0], np.cumsum(frame["P.power_w"].to_numpy()[1:] * result.step_s)])
    assert energy == pytest.approx(frame["P.energy_j"].to_numpy(), abs=1e-9)


def test_results_compare_and_show_themselves(pendulum):
    one, two = energyopt.simulate(pendulum), energyopt.simulate(pendulum)
    other = energyopt.simulate(pendulum.with_changes({"moves.0.dwell_s": 0.3}))
    assert one == two and not (one == other) and one != other and one != "a result"
    text = repr(one)
    assert len(text) < 200 and f"{one.cycle_energy_j:.2f} J" in text and "ok" in text
    html = one._repr_html_()
    assert "<table>" in html and f"{one.cycle_energy_j:.2f} J" in html and "P" in html


# --------------------------------------------------------------------------- optimise, sweep
def test_optimise_returns_a_typed_result_whose_study_re_simulates_exactly(pendulum, tmp_path):
    best = energyopt.optimise(pendulum, vary="limits", objective="energy", seed=0, generations=4, population=4)
    assert isinstance(best.optimised_study, energyopt.Study)
    again = energyopt.simulate(best.optimised_study)
    assert again.cycle_energy_j == best.optimised.cycle_energy_j
    s = best.savings
    assert s.energy_j == pytest.approx(best.baseline.cycle_energy_j - best.optimised.cycle_energy_j, rel=1e-12)
    assert s.energy_percent == pytest.approx(100 * s.energy_j / best.baseline.cycle_energy_j, rel=1e-12)
    assert best.decision.kind == "limits" and best.decision.limits == best.limits
    files = {p.name for p in best.save(tmp_path / "opt", html=False)}
    assert {"optimisation.json", "optimised_study.toml", "motion_blocks.csv", "report.md"} <= files
    reloaded = energyopt.load_study(tmp_path / "opt" / "optimised_study.toml")
    assert energyopt.simulate(reloaded).cycle_energy_j == again.cycle_energy_j
    assert "limits" in repr(best) and len(repr(best)) < 300


def test_a_streamed_optimum_is_a_study_whose_setpoint_files_exist(tmp_path):
    document = pendulum_document("streamed", dwells=(0.5, 0.5))
    for move in document["moves"]:
        move["min_dwell_s"] = 0.1                      # spare dwell for the trajectories to use
    study = energyopt.load_study(write_study(tmp_path, document))
    best = energyopt.optimise(study, vary="trajectory")
    chosen = best.optimised_study
    assert any(m.streamed for m in chosen.moves) and best.decision.reshaped_moves
    assert energyopt.simulate(chosen).cycle_energy_j == best.optimised.cycle_energy_j


def test_a_sweep_built_in_code_returns_one_row_per_case(pendulum, tmp_path):
    spec = {"sweep": {"study": pendulum, "action": "simulate"},
            "parameters": [{"path": "moves.0.dwell_s", "values": [0.1, 0.3]}]}
    rows = energyopt.sweep(spec, out=tmp_path / "sweep")
    assert list(rows["parameter.moves.0.dwell_s"]) == [0.1, 0.3] and list(rows["status"]) == ["ok", "ok"]
    for dwell, energy in zip(rows["parameter.moves.0.dwell_s"], rows["cycle_energy_j"]):
        assert energy == pytest.approx(energyopt.simulate(pendulum.with_changes({"moves.0.dwell_s": dwell}))
                                       .cycle_energy_j, rel=1e-12)
    assert len(energyopt.sweep(spec)) == 2                        # no folder: a temporary one
    with pytest.raises(energyopt.ArgumentError, match="^workers: "):
        energyopt.sweep(spec, workers=0)
    with pytest.raises(TypeError):
        energyopt.sweep(42)


# --------------------------------------------------------------------------- errors speak the caller's language
def _parameters_named_by_the_library() -> set[str]:
    """The first argument of every ArgumentError(...) raised in the package (its parameter names)."""
    names = set()
    for file in (REPO / "energyopt").rglob("*.py"):
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "ArgumentError" and node.args \
                    and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
                names.add(node.args[0].value)
    return names


def test_every_parameter_the_cli_can_reach_has_its_flag_in_one_table():
    library_only = {"path", "document", "changes"} | {n for n in _parameters_named_by_the_library() if "." in n}
    reached = _parameters_named_by_the_library() - library_only
    assert reached and reached <= set(FLAGS), sorted(reached - set(FLAGS))


def test_no_message_outside_the_cli_names_a_flag():
    """A library call's error says max_cycle_time_s, not --max-cycle-time (the CLI spells it, FLAGS)."""
    for file in (REPO / "energyopt").rglob("*.py"):
        if "cli" in file.relative_to(REPO / "energyopt").parts[:1]:       # the command line speaks in flags
            continue
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.Raise) and node.exc is not None:
                for text in (n.value for n in ast.walk(node.exc) if isinstance(n, ast.Constant)
                             and isinstance(n.value, str)):
                    for flag in FLAGS.values():
                        assert f"{flag} " not in text and not text.startswith(flag), (file.name, text)


def test_a_library_error_and_the_same_error_on_the_command_line(pendulum, tmp_path, capsys):
    with pytest.raises(energyopt.ArgumentError) as info:
        energyopt.optimise(pendulum, vary="limits", max_cycle_time_s=0.01)
    assert str(info.value).startswith("max_cycle_time_s: ") and "--" not in str(info.value)
    with pytest.raises(energyopt.ArgumentError) as info:
        energyopt.load_study(pendulum.path, overrides=["moves.0.dwell_s=-1"])
    assert str(info.value).startswith("overrides: moves.0.dwell_s: ")
    assert main(["simulate", str(pendulum.path), "--set", "moves.0.dwell_s=-1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "error: --set: moves.0.dwell_s: is -1" in err and "(from --set moves.0.dwell_s=-1)" in err
    assert main(["optimise", str(pendulum.path), "--max-cycle-time", "0.01", "--out", str(tmp_path / "o")]) == 2
    assert "error: --max-cycle-time: " in capsys.readouterr().err


# --------------------------------------------------------------------------- the documented face
def test_help_shows_the_planning_functions_with_their_options():
    text = pydoc.render_doc(energyopt, renderer=pydoc.plaintext)
    for name in ("optimise(study", "sweep(spec", "load_study(path", "simulate(study", "study_from_dict(document",
                 "shipped_studies()"):
        assert name in text, name
    doc = energyopt.optimise.__doc__
    from energyopt.optimisers.registry import KINDS
    for kind, entry in KINDS.items():
        assert f"``{kind}``" in doc and entry.summary in doc
    assert "max_cycle_time_s" in doc and "[s]" in doc
