"""The optimiser core (issue 21): one registry of decision kinds, one dispatcher that the CLI, the sweep and
planning scripts all call, no import cycle, and optimised studies that travel (a study that ``extends`` a base
in another folder, with data files named by relative paths, run from a third folder).
"""

from __future__ import annotations

import ast
import copy
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import tomli_w

import energyopt
from conftest import REFERENCE_STUDY, REPO, pendulum_document, write_study
from energyopt.cli import main
from energyopt.errors import InputError, SolverError
from energyopt.optimisers.core import cycle_energy
from energyopt.optimisers.registry import KINDS
from energyopt.report.optimisation import write_result

PACKAGE = REPO / "energyopt"


# --------------------------------------------------------------------------- structure
def _module_imports() -> dict[str, set[str]]:
    """Every import between the package's modules, lazy (function-level) ones included."""
    modules = {}
    for file in PACKAGE.rglob("*.py"):
        parts = list(file.relative_to(REPO).with_suffix("").parts)
        package = parts[-1] == "__init__"
        modules[".".join(parts[:-1] if package else parts)] = (file, package)
    edges: dict[str, set[str]] = {name: set() for name in modules}
    for name, (file, package) in modules.items():
        here = name if package else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = here.split(".")[: len(here.split(".")) - node.level + 1] if node.level else []
                target = ".".join(base + ([node.module] if node.module else []))
                found = {f"{target}.{a.name}" for a in node.names} & set(modules)
                edges[name] |= found or ({target} & set(modules))
            elif isinstance(node, ast.Import):
                edges[name] |= {a.name for a in node.names} & set(modules)
        edges[name].discard(name)
    return edges


def _cycle(edges: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(edges[node]):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        state[node] = 2
        path.pop()
        return None

    for start in sorted(edges):
        if start not in state and (found := visit(start)):
            return found
    return None


def test_no_module_imports_one_that_imports_it_back():
    edges = _module_imports()
    assert len(edges) > 30
    assert _cycle(edges) is None, " -> ".join(_cycle(edges))


def test_the_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]


def test_report_imports_only_the_optimiser_core_and_optimisers_write_no_files():
    edges = _module_imports()
    for module in [m for m in edges if m.startswith("energyopt.report")]:
        assert {t for t in edges[module] if t.startswith("energyopt.optimisers")} <= {"energyopt.optimisers.core"}, module
    for module in [m for m in edges if m.startswith("energyopt.optimisers")]:
        assert not {t for t in edges[module] if t.startswith("energyopt.report")}, module


def test_energyopt_optimise_is_the_dispatcher_function_and_the_modules_import():
    code = ("import inspect, energyopt.optimisers.timing as t, energyopt.sweeps as s, energyopt; "
            "print(t.__name__, s.__name__, inspect.isfunction(energyopt.optimise), inspect.isfunction(energyopt.sweep))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.returncode == 0 and out.stdout.split() == ["energyopt.optimisers.timing", "energyopt.sweeps", "True",
                                                          "True"], out.stderr


def test_help_lists_the_atomic_kinds_one_line_each_and_the_rule_they_compose_by(capsys):
    from energyopt.optimisers.registry import atomic_kinds, composition_rule
    assert main(["optimise", "--help"]) == 0
    text = capsys.readouterr().out
    atomic = atomic_kinds()
    assert {k.name for k in atomic} == {"limits", "timing", "trajectory", "sequence", "hardware", "drivetrain", "standby"}
    for entry in atomic:
        assert any(line.split() == [entry.name] + entry.summary.split() for line in text.splitlines()), entry.name
    assert " ".join(f"compositions: {composition_rule()}.".split()) in " ".join(text.split())
    # every composition the registry forms is one the rule says: sequence with one kind, hardware with another
    # kind or composition, standby with any kind or composition
    names = {k.parts for k in KINDS.values()}
    for entry in KINDS.values():
        parts = entry.parts
        if len(parts) > 1:
            assert ("standby" in parts and parts - {"standby"} in names) or (
                "hardware" in parts and "standby" not in parts and parts - {"hardware"} in names) or (
                "drivetrain" in parts and not parts & {"hardware", "standby"} and parts - {"drivetrain"} in names) or (
                "sequence" in parts and len(parts) == 2 and not parts & {"hardware", "standby", "drivetrain"}), \
                entry.name
    assert all(k.parts | {"standby"} in names for k in KINDS.values())


def test_an_option_a_kind_does_not_take_is_an_error_naming_it(tmp_path, capsys):
    study = energyopt.load_study(write_study(tmp_path, pendulum_document()))
    with pytest.raises(InputError) as info:
        energyopt.optimise(study, vary="timing", seed=3)
    assert info.value.file == "seed" and 'vary="timing" does not take' in str(info.value)
    with pytest.raises(InputError, match="allowed: limits, timing, trajectory, sequence, limits,sequence"):
        energyopt.optimise(study, vary="speed")
    with pytest.raises(InputError, match="^generations: is 0"):
        energyopt.optimise(study, vary="limits", generations=0)
    path = write_study(tmp_path, pendulum_document(), "cli.toml")
    assert main(["optimise", str(path), "--vary", "timing", "--seed", "3", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "error: --seed: --vary timing does not take this option" in err and "seed=" not in err
    sweep = tmp_path / "sweep.toml"
    sweep.write_text('[sweep]\nstudy = "study.toml"\naction = "optimise"\n[sweep.optimise]\nvary = "sequence"\n'
                     'population = 4\n[[parameters]]\npath = "moves.0.dwell_s"\nvalues = [0.2]\n')
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "sweep.optimise.population" in err and 'vary="sequence" does not take' in err   # the file's own words
    assert main(["optimise", str(tmp_path / "study.toml"), "--vary", "sequence,limits", "--generations", "3",
                 "--out", str(tmp_path / "o")]) == 2
    assert "--generations" in capsys.readouterr().err


# --------------------------------------------------------------------------- studies that travel
def _small_cell() -> dict:
    from test_sequences import small_cell
    return small_cell()


def _path_cell() -> dict:
    from test_sequences import path_cell
    return path_cell()


def _path_study() -> dict:
    return copy.deepcopy(energyopt.load_study(REPO / "studies" / "path_following" / "study.toml").document)


def _two_mechanism_cell() -> dict:
    """The small cell without its robot: the table and the turnover unit on one link, the DC-link hardware a
    decision (no modules: the supplies x resistors of the shipped catalogue)."""
    doc = _small_cell()
    doc["study"]["name"] = "two_mechanism_cell"
    for name in ("A2", "A3"):
        del doc["axes"][name]
    doc["robot"]["locked_configuration"].update(joint_2=-0.8727, joint_3=1.7453)
    del doc["sequences"]["robot"]
    doc["bus"]["axes"] = ["T", "F"]
    doc["sequences"]["table"]["moves"][0].pop("after", None)
    doc["hardware"] = {"catalogue": "dc_link_400v", "max_modules": 0}
    return doc


def _trained(document: dict, axes: list[str] | None = None) -> dict:
    """The study with its drive trains a decision (a catalogue _travelling_study writes beside it)."""
    document["drivetrain"] = {"catalogue": "(written beside the study)"} | ({"axes": axes} if axes else {})
    return document


def _priced_pendulum(name: str) -> dict:
    document = _pendulum(name)
    document["bus"] = {"supply": "diode_rectifier_400v", "chopper": "brake_chopper_33ohm"}
    document["hardware"] = {"catalogue": "dc_link_400v", "max_modules": 1}
    return document


def _pendulum(name: str) -> dict:
    document = pendulum_document(name, dwells=(0.5, 0.5))
    for move in document["moves"]:
        move["min_dwell_s"] = 0.1                      # spare dwell for the moves to use
    return document


#: per kind: the base study's document and the options (small searches)
CASES = {
    "limits": (lambda: _pendulum("travel_limits"), {"seed": 0, "generations": 3, "population": 3}),
    "trajectory": (lambda: _pendulum("travel_trajectory"), {}),
    "timing": (_path_study, {}),
    "sequence": (_small_cell, {"seed": 0}),
    "limits,sequence": (_small_cell, {"seed": 0}),
    "hardware": (_two_mechanism_cell, {}),
    "trajectory,sequence": (_two_mechanism_cell, {"seed": 0}),
    "hardware,sequence": (_two_mechanism_cell, {"seed": 0}),
    "hardware,trajectory,sequence": (_two_mechanism_cell, {"seed": 0}),
    "hardware,limits,sequence": (_two_mechanism_cell, {"seed": 0}),
    "hardware,limits": (lambda: _priced_pendulum("travel_hardware_limits"), {"seed": 0, "generations": 3,
                                                                            "population": 3}),
    "hardware,trajectory": (lambda: _priced_pendulum("travel_hardware_trajectory"), {}),
    "timing,sequence": (_path_cell, {"seed": 0}),
    "hardware,timing,sequence": (lambda: dict(_path_cell(), hardware={"catalogue": "dc_link_400v", "max_modules": 0}),
                                 {"seed": 0}),
    "hardware,timing": (lambda: dict(_path_study(), hardware={"catalogue": "dc_link_400v", "max_modules": 0}), {}),
    "standby": (lambda: _pendulum("travel_standby"), {}),
    "limits,standby": (lambda: _pendulum("travel_limits_standby"), {"seed": 0, "generations": 3, "population": 3}),
    "trajectory,standby": (lambda: _pendulum("travel_trajectory_standby"), {}),
    "hardware,sequence,standby": (_two_mechanism_cell, {"seed": 0}),
    "drivetrain": (lambda: _trained(_pendulum("travel_drivetrain")), {}),
    "drivetrain,trajectory": (lambda: _trained(_pendulum("travel_drivetrain_trajectory")), {}),
    "drivetrain,sequence": (lambda: _trained(_two_mechanism_cell(), ["F"]), {"seed": 0}),
    "hardware,drivetrain": (lambda: _trained(_priced_pendulum("travel_hardware_drivetrain")), {}),
}
#: the drive trains with the other motion kinds run compose.py as drivetrain,trajectory and drivetrain,sequence do,
#: with the motion kind the registry hands it: these stand for them, as the hardware's compositions do
DRIVETRAIN_CASES = {"drivetrain", "drivetrain,trajectory", "drivetrain,sequence", "hardware,drivetrain"}
#: the compositions with standby all run compose_standby.py, which calls the other kind through the registry: three
#: of them (a motion kind searched, one solved, a cell's hardware composition) stand for the other thirteen
STANDBY_CASES = {"limits,standby", "trajectory,standby", "hardware,sequence,standby"}


#: the kinds also run from the command line and a sweep file (the dispatcher they share is the same for every kind;
#: the compositions with hardware differ from hardware,sequence only in the motion kind they call)
FULL_LEGS = {"limits", "trajectory", "timing", "sequence", "limits,sequence", "hardware", "hardware,sequence", "standby",
             "drivetrain"}


def _travelling_study(tmp_path: Path, document: dict) -> Path:
    """base/<base>.toml names its motor and drive by relative paths into base/data/; variant/variant.toml
    extends it from another folder; the caller works from a third folder."""
    base, variant = tmp_path / "base", tmp_path / "variant"
    (base / "data").mkdir(parents=True)
    variant.mkdir()
    for name in ("msk050b_0600", "compact_servo_400v"):
        shutil.copy(REPO / "robots" / "drives" / f"{name}.toml", base / "data" / f"my_{name}.toml")
    document = copy.deepcopy(document)
    for axis in document["axes"].values():
        axis["motor"], axis["drive"] = "data/my_msk050b_0600.toml", "data/my_compact_servo_400v.toml"
    if "hardware" in document:                     # a catalogue by a relative path too: two supplies, one resistor
        (base / "data" / "my_catalogue.toml").write_text(
            '[brake_resistors.r33]\nchopper = "brake_chopper_33ohm"\nprice_eur = { value = 180.0, source = "test" }\n'
            '[supplies.diode]\nsupply = "diode_rectifier_400v"\nprice_eur = { value = 900.0, source = "test" }\n'
            '[supplies.compact]\nsupply = "compact_converter_400v"\nprice_eur = { value = 250.0, source = "test" }\n')
        document["hardware"]["catalogue"] = "data/my_catalogue.toml"
    if "drivetrain" in document:                   # the study's own motor and drive by relative paths, a shipped pair
        gears = "".join(f'[gearboxes.g{r}]\ngear_ratio = {{ value = {r}.0, source = "test" }}\n'
                        'efficiency_forward = { value = 0.9, source = "test" }\n'
                        'efficiency_backward = { value = 0.9, source = "test" }\n'
                        'rated_output_torque_nm = { value = 500.0, source = "test" }\n'
                        'peak_output_torque_nm = { value = 1000.0, source = "test" }\n'
                        'price_eur = { value = 500.0, source = "test" }\n' for r in (50, 80))
        (base / "data" / "my_drivetrain.toml").write_text(
            '[motors.mine]\nmotor = "my_msk050b_0600.toml"\nprice_eur = { value = 1300.0, source = "test" }\n'
            '[motors.premo]\nmotor = "premo_2d_320v"\nprice_eur = { value = 1050.0, source = "test" }\n' + gears +
            '[drives.mine]\ndrive = "my_compact_servo_400v.toml"\nprice_eur = { value = 1100.0, source = "test" }\n'
            '[drives.small]\ndrive = "compact_servo_400v_5a"\nprice_eur = { value = 850.0, source = "test" }\n')
        document["drivetrain"]["catalogue"] = "data/my_drivetrain.toml"
    (base / "base.toml").write_text(tomli_w.dumps(document))
    study = variant / "variant.toml"
    study.write_text('extends = "../base/base.toml"\n[study]\nname = "variant"\n')
    return study


@pytest.mark.parametrize("vary", [k for k in KINDS if (not k.endswith(",standby") or k in STANDBY_CASES)
                                  and ("drivetrain" not in k or k in DRIVETRAIN_CASES)])
def test_every_kind_writes_an_optimum_of_an_extends_study_elsewhere_that_re_simulates_exactly(vary, tmp_path,
                                                                                             monkeypatch):
    """... and the library, the command line and a sweep file reach the kind with the same options."""
    make, options = CASES[vary]
    study_path = _travelling_study(tmp_path, make())
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    study = energyopt.load_study(Path("..") / study_path.relative_to(tmp_path))
    result = energyopt.optimise(study, vary=vary, **options)
    write_result(result, tmp_path / "out", html=False)
    again = energyopt.simulate(energyopt.load_study(tmp_path / "out" / "optimised_study.toml"))
    assert cycle_energy(again.summary()) == pytest.approx(cycle_energy(result.optimised.summary()), rel=1e-12)
    if vary not in FULL_LEGS:                   # the command line and the sweep reach every kind the same way
        return
    # the same kind with the same options from the command line gives the same optimum
    flags = {"seed": "--seed", "generations": "--generations", "population": "--population"}
    args = [a for k, v in options.items() for a in (flags[k], str(v))]
    assert main(["optimise", str(study_path), "--vary", vary, *args, "--no-report", "--quiet",
                 "--out", str(tmp_path / "cli")]) == 0
    written = json.loads((tmp_path / "cli" / "optimisation.json").read_text())
    assert written["optimised"]["cycle_energy_j"] == pytest.approx(cycle_energy(result.optimised.summary()), rel=1e-12)
    # ... and so does a sweep file's [sweep.optimise] with the same options (one case: the study as it is)
    import pyarrow.parquet as pq
    sweep = tmp_path / "sweep.toml"
    lines = "".join(f"{k} = {v}\n" for k, v in options.items())
    sweep.write_text(f'[sweep]\nstudy = "variant/variant.toml"\naction = "optimise"\n[sweep.optimise]\nvary = "{vary}"\n'
                     f'{lines}[[parameters]]\npath = "simulation.start_delay_s"\n'
                     f'values = [{study.simulation.start_delay_s!r}]\n')
    if vary == "limits":                         # the sweep's own smaller defaults are not what the others ran
        assert "generations" in options and "population" in options
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "sweep_out"), "--workers", "1", "--quiet",
                 "--no-report"]) == 0
    row, = pq.read_table(tmp_path / "sweep_out" / "results.parquet").to_pylist()
    assert row["status"] == "ok", row["message"]
    assert row["cycle_energy_j"] == pytest.approx(cycle_energy(result.optimised.summary()), rel=1e-12)


# --------------------------------------------------------------------------- solver failures
def test_a_trajectory_that_does_not_converge_keeps_its_uniform_stretch_and_the_run_goes_on(tmp_path, monkeypatch):
    """ipopt stopped after 3 iterations: no move converges, each keeps the drive's profile stretched into its
    budget, the run reports the status per move and its optimum re-simulates; a SolverError only when nothing
    valid is left."""
    from energyopt.optimisers import trajectory_problem
    real = trajectory_problem.MAX_ITERATIONS
    monkeypatch.setattr(trajectory_problem, "MAX_ITERATIONS", 3)
    study = energyopt.load_study(write_study(tmp_path, _pendulum("not_converging")))
    result = energyopt.optimise(study, vary="trajectory")
    moves = result.stats["trajectory"]
    assert [m["kept"] for m in moves] == ["uniform stretch", "uniform stretch"]
    assert all("Maximum_Iterations_Exceeded" in m["status"] for m in moves)
    assert result.stats["chosen"] in ("uniform", "baseline") and "trajectory" not in result.stats["candidates"]
    write_result(result, tmp_path / "out", html=False)
    again = energyopt.simulate(energyopt.load_study(tmp_path / "out" / "optimised_study.toml"))
    assert cycle_energy(again.summary()) == pytest.approx(cycle_energy(result.optimised.summary()), rel=1e-12)
    monkeypatch.setattr(trajectory_problem, "MAX_ITERATIONS", real)
    assert energyopt.optimise(study, vary="trajectory").stats["chosen"] == "trajectory"


def test_solver_error_names_kind_move_solver_and_status_and_exits_1(tmp_path, capsys, monkeypatch):
    from energyopt.errors import SolverError
    from energyopt.optimisers import trajectory
    path = write_study(tmp_path, _pendulum("no_valid"))

    def nothing_valid(*args, **kwargs):
        raise SolverError("trajectory", None, "closed loop", "every candidate faulted or overran the cycle", "check")
    monkeypatch.setattr(trajectory, "optimise_trajectory", nothing_valid)
    monkeypatch.setitem(KINDS, "trajectory", KINDS["trajectory"].__class__(
        "trajectory", nothing_valid, KINDS["trajectory"].options, KINDS["trajectory"].summary))
    assert main(["optimise", str(path), "--vary", "trajectory", "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("energyopt: error: --vary trajectory: the problem: closed loop failed") and \
        "Traceback" not in "".join(err)
    assert not (tmp_path / "out").exists()


#: the rooms' levels (docs/architecture.md): a module imports only from its own level or below; the shared
#: utilities (errors, frozen, paths, caches, progress, stopping, _version) sit under all of them
LEVELS = {"model": 0, "motion": 1, "study": 2, "sim": 3, "optimisers": 4, "report": 5, "online": 6, "sweeps": 6,
          "fmu": 6,
          "identify": 7, "validation": 7, "cli": 8}
UTILITIES = {"errors", "frozen", "paths", "caches", "progress", "stopping", "_version"}


def test_every_room_of_the_package_has_a_level():
    rooms = {module.split(".")[1] for module in _module_imports() if module.count(".") >= 1}
    assert rooms - {"__main__"} <= set(LEVELS) | UTILITIES, sorted(rooms - set(LEVELS) - UTILITIES)


def test_layers_import_only_downwards_and_no_private_names_cross_modules():
    """data files -> model -> motion -> study -> sim -> optimisers -> report -> online / sweeps -> identify /
    validation -> cli (docs/architecture.md); utilities below everything."""
    edges = _module_imports()

    def layer(module: str) -> int | None:
        part = module.split(".")[1] if module.count(".") >= 1 else None
        return -1 if part in UTILITIES else LEVELS.get(part)
    for module, targets in edges.items():
        here = layer(module)
        for target in targets:
            there = layer(target)
            assert here is None or there is None or there <= here, f"{module} imports {target}"
            if here == -1:
                assert there == -1 or there is None, f"the utility {module} imports {target}"
    for file in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level and node.module:
                private = [a.name for a in node.names if a.name.startswith("_") and a.name != "__version__"]
                assert not private, f"{file.relative_to(REPO)} imports {private} from {node.module}"


def test_trajectory_problems_solved_side_by_side_give_the_numbers_of_one_at_a_time(tmp_path, monkeypatch):
    from energyopt.optimisers import trajectory
    study = energyopt.load_study(write_study(tmp_path, _pendulum("side_by_side")))
    monkeypatch.setattr(trajectory, "WORKERS", 1)
    alone = energyopt.optimise(study, vary="trajectory")
    monkeypatch.setattr(trajectory, "WORKERS", 2)
    pooled = energyopt.optimise(study, vary="trajectory")
    assert [m["predicted_energy_j"] for m in pooled.stats["trajectory"]] == \
        [m["predicted_energy_j"] for m in alone.stats["trajectory"]]
    assert cycle_energy(pooled.optimised.summary()) == cycle_energy(alone.optimised.summary())


def test_solver_error_survives_a_process_boundary():
    import pickle

    from energyopt.errors import SolverError
    error = pickle.loads(pickle.dumps(SolverError("trajectory", 3, "ipopt", "Maximum_Iterations_Exceeded", "try")))
    assert (error.kind, error.move, error.status) == ("trajectory", 3, "Maximum_Iterations_Exceeded")
    assert str(error).startswith('vary="trajectory": move 3: ipopt failed')
    from energyopt.cli import FLAGS
    assert error.spelled(FLAGS).startswith("--vary trajectory: move 3: ipopt failed")


def test_input_error_survives_a_process_boundary():
    import pickle
    error = pickle.loads(pickle.dumps(InputError("study.toml", "moves[0]", "has 0.1 s; allowed: at least 0.2 s")))
    assert (error.file, error.field) == ("study.toml", "moves[0]") and str(error).endswith("at least 0.2 s")


def test_sigterm_ends_a_trajectory_optimisation_and_its_pool(tmp_path):
    """A batch scheduler's cancel while --vary trajectory solves its moves side by side: exit 143 within
    seconds, 'stopped by SIGTERM', nothing written, and the pool's workers (forked copies of the process, read
    from /proc) gone."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    def forked_children(pid: int) -> list[int]:
        mine = Path(f"/proc/{pid}/cmdline").read_bytes()
        out = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid and \
                        (stat.parent / "cmdline").read_bytes() == mine:
                    out.append(int(stat.parent.name))
            except (OSError, ValueError):
                continue
        return out

    def alive(pid: int) -> bool:
        try:
            return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
        except OSError:
            return False
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-m", "energyopt", "optimise", str(REPO / "studies" / "kr10_six_axis" /
                             "study.toml"), "--vary", "trajectory", "--quiet", "--out", str(tmp_path / "out")],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline, workers = time.time() + 120, []
    while time.time() < deadline and len(workers) < 2 and proc.poll() is None:
        workers = forked_children(proc.pid)
        time.sleep(0.05)
    assert len(workers) >= 2, "the pool never started"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 143 and "stopped by SIGTERM" in err and "Traceback" not in err, err
    deadline = time.time() + 5
    while time.time() < deadline and any(alive(pid) for pid in workers):
        time.sleep(0.05)
    assert not any(alive(pid) for pid in workers)
    assert not (tmp_path / "out").exists()


#: the kinds whose closed loop picks among candidates (core.select_closed_loop)
SELECTING = ["limits", "trajectory", "timing", "sequence", "limits,sequence", "trajectory,sequence", "timing,sequence"]


@pytest.mark.parametrize("vary", SELECTING)
def test_when_nothing_survives_the_closed_loop_every_kind_says_so_with_one_solver_error(tmp_path, vary):
    """A following-error window no motion fits (0.1 urad): every closed-loop run trips its drives, so no candidate
    survives, and each kind ends in a SolverError naming the closed loop (never a bare min() of nothing)."""
    document, options = CASES[vary]
    document = copy.deepcopy(document())
    for axis in document["axes"].values():
        axis.setdefault("controller_overrides", {})["following_error_limit_rad"] = 1e-7
    study = energyopt.load_study(write_study(tmp_path, document))
    assert energyopt.simulate(study).faults                        # the study itself trips
    with pytest.raises(SolverError) as info:
        energyopt.optimise(study, vary=vary, **options)
    assert info.value.solver == "closed loop" and set(info.value.kind.split(",")) <= set(vary.split(","))
    assert "none of" in str(info.value) and "without a fault" in str(info.value)


def test_package_faces_only_re_export():
    """Every package's __init__.py is a face: its docstring, imports and __all__, no logic."""
    for face in PACKAGE.rglob("__init__.py"):
        for node in ast.parse(face.read_text()).body:
            allowed = isinstance(node, (ast.Import, ast.ImportFrom)) or (
                isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)) or (
                isinstance(node, ast.Assign) and [t.id for t in node.targets if isinstance(t, ast.Name)] == ["__all__"])
            assert allowed, f"{face.relative_to(REPO)}:{node.lineno} is logic in a package face"


def test_no_module_over_500_lines_and_no_function_over_60():
    """One room, one concern, readable in a sitting: modules of at most 500 lines, functions of at most 60 (the
    generated C of the lane-parallel step excepted: it is a template, not code to read)."""
    generated = {"energyopt/sim/lanes.py:step_runner_source"}
    big, long = [], []
    for file in PACKAGE.rglob("*.py"):
        text = file.read_text()
        if len(text.splitlines()) > 500:
            big.append(f"{file.relative_to(REPO)} ({len(text.splitlines())})")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno + 1 > 60:
                name = f"{file.relative_to(REPO)}:{node.name}"
                if name not in generated:
                    long.append(f"{name} ({node.end_lineno - node.lineno + 1})")
    assert not big and not long, (big, long)


def test_a_new_kind_is_its_module_and_one_registry_entry(tmp_path, capsys, monkeypatch):
    """docs/architecture.md: a kind's own module (tests/example_kind.py) and one entry in the registry, and the
    dispatcher, the command line, its --help and the report know it."""
    import example_kind
    from energyopt.optimisers.registry import Kind
    monkeypatch.setitem(KINDS, "example", Kind("example", example_kind.optimise_example, ("weight", "progress"),
                                               "each move's axes synchronised or each at its own pace", example_kind.REPORT))
    study = energyopt.load_study(REFERENCE_STUDY)
    result = energyopt.optimise(study, vary="example")
    assert result.decision.kind == "example" and result.report.title == "Synchronisation choice"
    assert result.optimised.duration_s == result.baseline.duration_s          # the same cycle, as every kind
    assert energyopt.simulate(result.optimised_study).cycle_energy_j == result.optimised.cycle_energy_j
    with pytest.raises(InputError, match="seed"):
        energyopt.optimise(study, vary="example", seed=1)        # an option it does not take, named
    assert main(["optimise", str(study.path), "--vary", "example", "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert (tmp_path / "out" / "report.md").read_text().startswith("# Synchronisation choice: pick_and_place")
    capsys.readouterr()
    assert main(["optimise", "--help"]) == 0
    assert "each move's axes synchronised or each at its own pace" in " ".join(capsys.readouterr().out.split())
