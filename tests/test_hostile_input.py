"""Hostile input, one test per defect class of issue 15: each class is closed at its root.

1. a URDF is checked as data before pinocchio sees it;
2. sizes that follow from input are bounded before anything is allocated, the planner is linear in moves;
3. extreme but type-valid values never reach a library unchecked;
4. a measured-data file that is not one is a clear error;
5. messages say the user's words (the file and field they wrote), outputs stay inside the output folder.

Every case: exit status 2, one line on stderr naming file and field, no traceback, nothing written.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import REFERENCE_STUDY, REPO, pendulum_document, write_study
from energyopt.motion import interpolator
from energyopt.cli import main

KR10 = REPO / "robots" / "kr10_r1100_2"


def _pendulum_doc():
    return pendulum_document("pendulum_hostile", dwells=(0.1, 0.05))


def _rejects(args, capsys, out: Path, *phrases: str) -> str:
    """Run the CLI; assert the promise for bad input and that the message holds every phrase."""
    status = main([*args, "--out", str(out)])
    captured = capsys.readouterr()
    errors = [line for line in captured.err.splitlines() if line.startswith("energyopt: error:")]
    assert status == 2, captured.err
    assert len(errors) == 1 and errors[0] == captured.err.splitlines()[-1], captured.err
    assert "Traceback" not in captured.err and captured.out == ""
    for phrase in phrases:
        assert phrase in errors[0], errors[0]
    assert not out.exists()
    return errors[0]


# --------------------------------------------------------------------------- 1. URDF as data
def _kr10_copy(tmp_path: Path, edit) -> Path:
    folder = tmp_path / "robot"
    shutil.copytree(KR10, folder)
    urdf = folder / "robot.urdf"
    text = urdf.read_text()
    edited = edit(text)
    assert edited != text, "the mutation must change the file"
    urdf.write_text(edited)
    return urdf


def _joint_2(text: str) -> str:
    return re.search(r'<joint name="joint_2".*?</joint>', text, re.S).group(0)


def _reverse_limits(text: str) -> str:
    j2 = _joint_2(text)
    m = re.search(r'lower="([^"]+)" upper="([^"]+)"', j2)
    return text.replace(j2, j2.replace(m.group(0), f'lower="{m.group(2)}" upper="{m.group(1)}"'))


def _zero_axis(text: str) -> str:
    j2 = _joint_2(text)
    return text.replace(j2, re.sub(r'<axis xyz="[^"]+"', '<axis xyz="0 0 0"', j2))


MASS = '<mass value="1.78369E1" />'
IXX = 'ixx="0.8751595055066256"'
URDF_CASES = {
    "mass_nan": (lambda t: t.replace(MASS, '<mass value="nan" />'), "link 'link_2': mass value", "finite"),
    "mass_text": (lambda t: t.replace(MASS, '<mass value="abc" />'), "link 'link_2': mass value", "finite"),
    "mass_empty": (lambda t: t.replace(MASS, '<mass value="" />'), "link 'link_2': mass value", "finite"),
    "mass_underscore": (lambda t: t.replace(MASS, '<mass value="1_7" />'), "link 'link_2': mass value", "decimal"),
    "mass_negative": (lambda t: t.replace(MASS, '<mass value="-3" />'), "link 'link_2': mass value", "> 0"),
    "inertia_inf": (lambda t: t.replace(IXX, 'ixx="inf"'), "link 'link_2': inertia ixx", "finite"),
    "inertia_negative": (lambda t: t.replace(IXX, 'ixx="-1"'), "link 'link_2': inertia", "semi-definite"),
    "inertia_indefinite": (lambda t: t.replace(IXX + ' ixy="0.0"', IXX + ' ixy="10"'), "link 'link_2': inertia",
                           "semi-definite"),
    "zero_axis": (_zero_axis, "joint 'joint_2': axis xyz", "non-zero"),
    # joint_2 hung below link_3, whose joint hangs below link_2: a loop the root does not reach
    "loop": (lambda t: t.replace(_joint_2(t), _joint_2(t).replace('<parent link="link_1"', '<parent link="link_3"')),
             "joint 'joint_2'", "closes a kinematic loop"),
    # found by the fuzz campaign: a joint whose child is its own parent link
    "self_loop": (lambda t: t.replace(_joint_2(t), _joint_2(t).replace('<parent link="link_1"', '<parent link="link_2"')),
                  "joint 'joint_2'", "its parent and child are one link"),
}


@pytest.mark.parametrize("case", sorted(URDF_CASES))
def test_urdf_checked_as_data(tmp_path, capsys, case):
    edit, field, phrase = URDF_CASES[case]
    urdf = _kr10_copy(tmp_path, edit)
    _rejects(["simulate", str(REFERENCE_STUDY), "--set", f"robot.model={urdf}"], capsys, tmp_path / "out",
             str(urdf), field, phrase)


def test_urdf_inertia_breaking_the_triangle_inequality_warns_or_is_refused_when_strict(tmp_path, capsys):
    """Published CAD exports break I1 + I2 >= I3: accepted with one warning naming the link and the margin when
    the link moves with a driven joint; ``robot.strict_inertia = true`` refuses it (issue 23)."""
    urdf = _kr10_copy(tmp_path, lambda t: t.replace(IXX, 'ixx="5.0"'))
    _rejects(["simulate", str(REFERENCE_STUDY), "--set", f"robot.model={urdf}", "--set", "robot.strict_inertia=true"],
             capsys, tmp_path / "out", str(urdf), "link 'link_2': inertia", "triangle", "joint_2")
    assert main(["simulate", str(REFERENCE_STUDY), "--set", f"robot.model={urdf}", "--no-plots", "--no-report",
                 "--out", str(tmp_path / "ok")]) == 0
    warned = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(warned) == 1 and "link 'link_2'" in warned[0] and "79.8 %" in warned[0], warned


def test_urdf_check_accepts_every_shipped_robot():
    from energyopt.model.urdf import check_urdf
    for urdf in sorted((REPO / "robots").glob("*/robot.urdf")):
        info = check_urdf(urdf)
        assert info.joints, urdf


# --------------------------------------------------------------------------- 2. bounds before work
@pytest.mark.parametrize("override, field", [
    ("simulation.min_duration_s=3600", "simulation.min_duration_s"),
    ("moves.0.dwell_s=3600", "moves[0].dwell_s"),
])
def test_long_runs_rejected_before_allocation(tmp_path, capsys, monkeypatch, override, field):
    # the planner must not allocate: any np.arange of the run's length would be the allocation
    allocated = []
    real_arange = np.arange
    monkeypatch.setattr(interpolator.np, "arange", lambda *a, **k: allocated.append(a) or real_arange(*a, **k))
    _rejects(["simulate", str(REFERENCE_STUDY), "--no-plots", "--set", override], capsys, tmp_path / "out",
             field, "allowed: at most")
    assert allocated == []


def test_a_cells_cycle_is_bounded_before_its_reference_is_built(tmp_path):
    """A cell whose cycle time is an hour: refused for its length, naming simulation.cycle_time_s and the
    longest cycle allowed, in a process whose peak memory stays far below what the cycle would take (4 GB)."""
    import subprocess
    import sys
    script = ("import resource, sys\nfrom energyopt.cli import main\n"
              f"rc = main(['simulate', {str(REPO / 'studies' / 'cell_sequencing' / 'study.toml')!r}, '--no-plots', "
              f"'--set', 'simulation.cycle_time_s=3600', '--out', {str(tmp_path / 'out')!r}])\n"
              "print('maxrss_kb', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)\n"
              "sys.exit(rc)\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    error = [line for line in done.stderr.splitlines() if line.startswith("energyopt: error:")]
    assert len(error) == 1 and "simulation.cycle_time_s" in error[0] and "allowed: at most" in error[0]
    assert "Traceback" not in done.stderr and not (tmp_path / "out").exists()
    longest = float(re.search(r"at most ([0-9.e+]+) s", error[0]).group(1))
    assert 2.8 < longest < 3600.0               # the shipped 2.8 s cycle is inside the bound
    peak_mib = int(done.stderr.split("maxrss_kb")[1].split()[0]) / 1024
    assert peak_mib < 1024, peak_mib


@pytest.mark.parametrize("args, phrase", [
    (["--set", "simulation.step_s=1e-9", "--set", "simulation.substeps=1"], "simulation.step_s"),
    (["--set", "simulation.step_s=5e-324"], "simulation.step_s"),
    (["--set", "simulation.substeps=1"], "controller cycle"),          # 1 ms current loop: unstable
])
def test_time_grid_bounded(tmp_path, capsys, args, phrase):
    _rejects(["simulate", str(REFERENCE_STUDY), "--no-plots", *args], capsys, tmp_path / "out", phrase)


def test_planner_samples_each_instant_once(monkeypatch):
    """Linear in moves: each move is sampled over its own span, so the profile evaluations add up to
    exactly one per sample and moving axis (the quadratic planner sampled every move to the run's end)."""
    evaluated = []
    real = interpolator._sample_profile
    monkeypatch.setattr(interpolator, "_sample_profile", lambda p, t: evaluated.append(len(t)) or real(p, t))
    moves = [interpolator.Move(targets={"a": 0.1 * (k % 2)}, max_velocity={"a": 1.0}, max_acceleration={"a": 10.0},
                               max_jerk={"a": 100.0}, dwell_s=0.01) for k in range(300)]
    ref = interpolator.plan(["a", "b"], np.zeros(2), moves, start_delay_s=0.01, bus_cycle_s=0.002, sample_s=0.001)
    first = int(np.searchsorted(ref.t, ref.move_starts_s[0] - 1e-12))
    assert sum(evaluated) == len(ref.t) - first
    # and the held axis 'b' stays at rest, axis 'a' ends where the last move sent it
    assert np.all(ref.position[:, 1] == 0.0) and ref.position[-1, 0] == pytest.approx(0.1 * (299 % 2))


def test_optimiser_sizes_bounded(tmp_path, capsys):
    study = str(REFERENCE_STUDY)
    _rejects(["optimise", study, "--max-cycle-time", "1e9"], capsys, tmp_path / "o1", "--max-cycle-time", "<= 3600")
    _rejects(["optimise", study, "--population", "100000"], capsys, tmp_path / "o2", "--population")
    _rejects(["optimise", study, "--generations", "0"], capsys, tmp_path / "o3", "--generations")


# --------------------------------------------------------------------------- 3. extreme values behind validation
HUGE = "1" * 401
EXTREME_SETS = {
    "huge_integer": ("simulation.start_delay_s=" + HUGE, "simulation.start_delay_s", "401 digits"),
    "huge_integer_in_list": ("robot.gravity_m_s2=[0, 0, " + HUGE + "]", "robot.gravity_m_s2.2", "401 digits"),
    "velocity_tiny": ("moves.0.max_velocity_rad_s.A2=1e-300", "max_velocity_rad_s.A2", ">= 0.001"),
    "velocity_denormal": ("moves.0.max_velocity_rad_s.A2=5e-324", "max_velocity_rad_s.A2", ">= 0.001"),
    "jerk_huge": ("moves.0.max_jerk_rad_s3.A2=1e300", "max_jerk_rad_s3.A2", "<= 1e+08"),
    "jerk_tiny": ("moves.0.max_jerk_rad_s3.A2=1e-6", "max_jerk_rad_s3.A2", ">= 0.001"),
    "deep_array": ("moves.0.dwell_s=" + "[" * 1000 + "]" * 1000, "moves.0.dwell_s", "nested too deeply"),
    "long_key": (".".join(["a"] * 3000) + "=1", "--set", "at most 32"),
    "superscript_index": ("moves.\u00b2.dwell_s=1", "moves.\u00b2", "index"),
    "arabic_index": ("moves.\u0661.dwell_s=1", "moves.\u0661", "index"),
    "pole_pairs_huge": ("axes.A2.motor_overrides.pole_pairs=" + HUGE, "pole_pairs", "<= 100"),
}


@pytest.mark.parametrize("case", sorted(EXTREME_SETS))
def test_extreme_values_are_clear_errors(tmp_path, capsys, case):
    override, field, phrase = EXTREME_SETS[case]
    _rejects(["simulate", str(REFERENCE_STUDY), "--no-plots", "--set", override], capsys, tmp_path / "out", field,
             phrase)


def test_slow_but_valid_limits_still_plan(tmp_path):
    """A limit just inside the documented range is simulated, not rejected: the bounds are where ruckig
    stops working or the move would take longer than allowed, not tighter."""
    import energyopt
    doc = _pendulum_doc()
    doc["moves"] = [{"targets_rad": {"P": 0.002}, "max_velocity_rad_s": {"P": 0.001}, "max_acceleration_rad_s2": {"P": 0.01},
                     "max_jerk_rad_s3": {"P": 0.1}}]
    result = energyopt.simulate(energyopt.load_study(write_study(tmp_path, doc)))
    assert result.summary()["faults"] == [] and result.position[-1, 0] == pytest.approx(0.002, abs=1e-5)


def test_deep_toml_file_and_options(tmp_path, capsys):
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 3000 + "]" * 3000 + "\n")
    _rejects(["simulate", str(deep)], capsys, tmp_path / "o1", str(deep), "nested too deeply")
    tables = tmp_path / "tables.toml"
    tables.write_text("[" + ".".join(["t"] * 3000) + "]\n")
    _rejects(["simulate", str(tables)], capsys, tmp_path / "o2", str(tables), "nested too deeply")
    _rejects(["optimise", str(REFERENCE_STUDY), "--max-cycle-time", "inf"], capsys, tmp_path / "o3", "--max-cycle-time")
    _rejects(["optimise", str(REFERENCE_STUDY), "--max-cycle-time", "nan"], capsys, tmp_path / "o4", "--max-cycle-time")
    _rejects(["optimise", str(REFERENCE_STUDY), "--seed", "-1"], capsys, tmp_path / "o5", "--seed")
    _rejects(["optimise", str(REFERENCE_STUDY), "--weight", "nan"], capsys, tmp_path / "o6", "--weight")


# --------------------------------------------------------------------------- 4. measured data
def test_measured_file_that_is_not_one(tmp_path, capsys):
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq
    rand = tmp_path / "random.parquet"
    rand.write_bytes(np.random.default_rng(0).bytes(4096))
    empty = tmp_path / "empty.parquet"
    empty.write_bytes(b"")
    other = tmp_path / "other.parquet"
    pq.write_table(pa.table({"a": [1.0, 2.0, 3.0]}), other)
    for path, phrase in ((rand, "not a readable parquet file"), (empty, "not a readable parquet file"),
                         (other, "column 'sample' is missing")):
        _rejects(["validate", "--measured", str(path)], capsys, tmp_path / "out", "--measured", str(path), phrase)


# --------------------------------------------------------------------------- 5. the user's words
def test_messages_name_the_users_file_and_field(tmp_path, capsys):
    # a file name too long for the file system: the field that names it, not "cannot write the output"
    _rejects(["simulate", str(REFERENCE_STUDY), "--set", "axes.A2.motor=" + "m" * 300], capsys, tmp_path / "o1",
             "axes.A2.motor", "cannot be a file name")
    # a missing data file names the study field that points to it
    doc = _pendulum_doc()
    doc["axes"]["P"]["drive"] = "no_such_drive"
    study = write_study(tmp_path, doc)
    _rejects(["simulate", str(study)], capsys, tmp_path / "o2", str(study), "axes.P.drive", "does not exist")
    # an error in the base of an extends chain names the base, where the user wrote it
    (tmp_path / "base").mkdir()
    base_doc = _pendulum_doc()
    base_doc["moves"][1]["dwell_s"] = -1.0
    base = write_study(tmp_path / "base", base_doc, "base.toml")
    variant = tmp_path / "variant.toml"
    variant.write_text('extends = "base/base.toml"\n[study]\nname = "variant"\n')
    _rejects(["simulate", str(variant)], capsys, tmp_path / "o3", str(base), "moves[1].dwell_s")
    # a --set value is reported as --set, with the key the user typed
    study = write_study(tmp_path, _pendulum_doc(), "good.toml")
    _rejects(["simulate", str(study), "--set", "moves.0.dwell_s=-2"], capsys, tmp_path / "o4", "--set",
             "moves.0.dwell_s", ">= 0")
    # a --set value with a newline is not cut short silently
    _rejects(["simulate", str(REFERENCE_STUDY), "--set", "moves.0.dwell_s=0.5\nmoves.1.dwell_s=9"], capsys,
             tmp_path / "o5", "one line")


def test_extends_resolves_data_files_beside_the_file_that_names_them(tmp_path):
    import energyopt
    (tmp_path / "base").mkdir()
    shutil.copy(REPO / "robots" / "drives" / "msk050b_0600.toml", tmp_path / "base" / "motor.toml")
    doc = _pendulum_doc()
    doc["axes"]["P"]["motor"] = "motor.toml"          # relative to base/, where it is written
    write_study(tmp_path / "base", doc, "base.toml")
    variant = tmp_path / "variant.toml"
    variant.write_text('extends = "base/base.toml"\n[study]\nname = "variant"\n')
    study = energyopt.load_study(variant)
    assert study.name == "variant" and study.axes[0].drivetrain.motor.torque_constant_nm_per_a > 0


def test_study_name_cannot_escape_the_output_folder(tmp_path, monkeypatch, capsys):
    doc = _pendulum_doc()
    doc["study"]["name"] = "../../escaped"
    study = write_study(tmp_path, doc)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    assert main(["simulate", str(study), "--no-plots"]) == 0
    capsys.readouterr()
    assert (work / "out" / "escaped" / "summary.json").is_file()
    assert not (tmp_path / "escaped").exists() and not (work / "escaped").exists()


def test_gearbox_entries_of_undriven_joints_are_checked(tmp_path, capsys):
    folder = tmp_path / "robot"
    shutil.copytree(KR10, folder)
    gear = folder / "gearboxes.toml"
    text = gear.read_text()
    start = text.index("[joint_5]")
    end = text.index("[joint_6]") if "[joint_6]" in text else len(text)
    section = text[start:end]
    bad = re.sub(r"efficiency_forward = \{ value = [^,]+", "efficiency_forward = { value = 7.0", section)
    assert bad != section
    gear.write_text(text[:start] + bad + text[end:])
    _rejects(["simulate", str(REFERENCE_STUDY), "--set", f"robot.model={folder / 'robot.urdf'}"], capsys,
             tmp_path / "out", str(gear), "[joint_5]", "efficiency_forward", "<= 1")


def test_axis_and_bus_names_are_identifiers(tmp_path, capsys):
    doc = _pendulum_doc()
    doc["axes"] = {"../P": doc["axes"]["P"]}
    doc["moves"] = [{"targets_rad": {"../P": 0.1}}]
    _rejects(["simulate", str(write_study(tmp_path, doc))], capsys, tmp_path / "out", "axes.../P", "axis name")


GEOMETRY_CASES = {
    "box_size": ('<visual><geometry><box size="1 abc 1"/></geometry></visual>', "visual box: size"),
    "color": ('<visual><geometry><sphere radius="0.1"/></geometry><material name="m"><color rgba="1 0 0"/>'
              '</material></visual>', "visual color: rgba"),
    "collision_origin": ('<collision><origin xyz="0 nan 0"/><geometry><sphere radius="0.1"/></geometry></collision>',
                         "collision: origin xyz"),
    "color_range": ('<visual><geometry><sphere radius="0.1"/></geometry><material name="m">'
                    '<color rgba="0.7 9223372036854775808 0.7 1"/></material></visual>', "from 0 to 1"),
}


@pytest.mark.parametrize("case", sorted(GEOMETRY_CASES))
def test_urdf_geometry_is_never_judged_and_never_reaches_urdfdom(tmp_path, capfd, case):
    """Visual and collision numbers do not change the dynamics: a bad one neither refuses the robot nor makes
    urdfdom print (it never sees them), and the run is the unchanged robot's to the last bit."""
    element, _ = GEOMETRY_CASES[case]
    urdf = _kr10_copy(tmp_path, lambda t: t.replace('<link name="tool0" />', f'<link name="tool0">{element}</link>', 1))
    import energyopt
    odd = energyopt.simulate(energyopt.load_study(REFERENCE_STUDY, [f"robot.model={urdf}"]))
    printed = capfd.readouterr()
    assert "rror" not in printed.err + printed.out
    assert odd.cycle_energy_j == energyopt.simulate(energyopt.load_study(REFERENCE_STUDY)).cycle_energy_j


def test_urdf_limits_written_lower_above_upper_are_no_limit_with_a_warning(tmp_path):
    import warnings

    import energyopt
    urdf = _kr10_copy(tmp_path, _reverse_limits)
    with pytest.warns(RuntimeWarning, match="joint 'joint_2': limit lower = .* is above upper .* no position limit"):
        study = energyopt.load_study(REFERENCE_STUDY, [f"robot.model={urdf}"])
    k = study.mechanics.joint_names.index("joint_2")
    assert study.mechanics.lower_limits[k] == -np.inf and study.mechanics.upper_limits[k] == np.inf
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert energyopt.simulate(study).ok


@pytest.mark.parametrize("files, accepted", [(16, True), (17, False)])
def test_extends_chain_of_at_most_16_files(tmp_path, capsys, files, accepted):
    """docs/study-format.md: chains of up to 16 files (the study and its bases); one more is an error."""
    base = tmp_path / "f0.toml"
    base.write_text(f'extends = "{REFERENCE_STUDY}"\n')
    for k in range(1, files - 1):
        (tmp_path / f"f{k}.toml").write_text(f'extends = "f{k - 1}.toml"\n')
    top = tmp_path / f"f{files - 2}.toml"
    if accepted:
        import energyopt
        assert energyopt.load_study(top).name == "pick_and_place"
    else:
        _rejects(["simulate", str(top)], capsys, tmp_path / "out", "extends", "longer than 16 files")


def test_two_moves_of_a_sequence_with_one_name_are_refused(tmp_path, capsys):
    """after = "robot.lift" must name one move: a second move called "lift" in that sequence is an error."""
    import tomllib
    cell = REPO / "studies" / "cell_sequencing" / "study.toml"
    doc = tomllib.loads(cell.read_text())
    sequence, moves = next((k, v["moves"]) for k, v in doc["sequences"].items()
                           if sum("name" in m for m in v["moves"]) >= 1 and len(v["moves"]) >= 2)
    named = next(k for k, m in enumerate(moves) if "name" in m)
    other = 1 if named == 0 else 0
    moves[other]["name"] = moves[named]["name"]
    doc["robot"]["model"] = str(REPO / "robots" / "kr10_cell" / "robot.urdf")
    study = write_study(tmp_path, doc)
    _rejects(["simulate", str(study)], capsys, tmp_path / "out", f"sequences.{sequence}.moves", "name",
             "another move of this sequence")


@pytest.mark.parametrize("name, content", [("empty.parquet", b""), ("garbage.parquet", b"PAR1 not really parquet"),
                                           ("text.csv", b"time_s,A2.setpoint_rad\nabc,def\n"),
                                           ("binary.csv", b"\xff\xfe\x00garbage"),
                                           ("nan_time.csv", b"time_s,A2.setpoint_rad,A3.setpoint_rad\n0,0,0\nnan,0,0\n"),
                                           ("time_back.csv", b"time_s,A2.setpoint_rad,A3.setpoint_rad\n0.004,0,0\n0.002,0,0\n"),
                                           ("mode.csv", b"time_s,A2.setpoint_rad,A3.setpoint_rad,A2.mode\n0,0,0,2000\n")])
def test_unreadable_replay_file_is_a_clear_error(tmp_path, capsys, name, content):
    replay = tmp_path / name
    replay.write_bytes(content)
    _rejects(["online", str(REFERENCE_STUDY), "--replay", str(replay)], capsys, tmp_path / "out", str(replay),
             *(("row 2: time_s",) if "time" in name else ("row 1: A2.mode",) if name == "mode.csv" else ("replay file",)))


@pytest.mark.parametrize("case", ["fixed_driven", "fixed_in_gearboxes", "equal_limits"])
def test_urdf_derived_errors_name_the_urdf(tmp_path, capsys, case):
    """A change in the URDF that breaks the study is reported with the URDF named (issue 25), whichever file's
    field the message is about."""
    def fix_joint_3(text):
        block = re.search(r'<joint name="joint_3".*?</joint>', text, re.S).group(0)
        return text.replace(block, block.replace('type="revolute"', 'type="fixed"'))

    def equal_limits(text):
        j2 = _joint_2(text)
        m = re.search(r'lower="([^"]+)" upper="([^"]+)"', j2)
        return text.replace(j2, j2.replace(m.group(0), 'lower="0" upper="0"'))
    edit = equal_limits if case == "equal_limits" else fix_joint_3
    urdf = _kr10_copy(tmp_path, edit)
    if case == "fixed_in_gearboxes":          # joint_3 no longer driven, but still in the gearboxes file
        import tomllib
        doc = tomllib.loads(REFERENCE_STUDY.read_text())
        del doc["axes"]["A3"]
        doc["bus"]["axes"] = ["A2"]
        for move in doc["moves"]:
            move["targets_rad"].pop("A3")
        doc["robot"]["model"] = str(urdf)
        study = write_study(tmp_path, doc, "two.toml")
        _rejects(["simulate", str(study)], capsys, tmp_path / "out", "gearboxes.toml", "joint_3",
                 f"is a fixed joint in {urdf}")
        return
    phrase = "joint_3' is a fixed joint in" if case == "fixed_driven" else "<limit> of 'joint_2' in"
    _rejects(["simulate", str(REFERENCE_STUDY), "--set", f"robot.model={urdf}"], capsys, tmp_path / "out",
             str(urdf), phrase)


def test_velocity_integral_time_below_the_stable_range_is_refused(tmp_path, capsys, monkeypatch):
    """Tn < 2 / w_c (twice the Routh-Hurwitz edge of the velocity PI on a first-order current loop) is refused,
    naming the override; the edge is real: allowed past the check, w_c Tn = 0.75 oscillates at the current limit
    (many times the energy), w_c Tn = 2.5 runs as the shipped tuning does."""
    import math
    import energyopt
    from energyopt.model import parameters
    _rejects(["simulate", str(REFERENCE_STUDY), "--no-plots", "--set",
              "axes.A2.controller_overrides.velocity_integral_time_s=1.5e-5"], capsys, tmp_path / "out",
             "axes.A2.controller_overrides.velocity_integral_time_s", "allowed: at least")
    shipped = energyopt.load_study(REFERENCE_STUDY)
    w_c = {a.name: 2 * math.pi * a.drivetrain.controller.current_loop_bandwidth_hz for a in shipped.axes}
    monkeypatch.setattr(parameters, "STABLE_INTEGRAL_MARGIN", 0.5)

    def energy(product):
        study = energyopt.load_study(REFERENCE_STUDY, [f"axes.{name}.controller_overrides.velocity_integral_time_s="
                                                       f"{product / w!r}" for name, w in w_c.items()])
        return energyopt.simulate(study).summary()["total_energy_j"]
    normal = energyopt.simulate(shipped).summary()["total_energy_j"]
    assert energy(2.5) == pytest.approx(normal, rel=0.01)
    assert energy(0.75) > 3 * normal
