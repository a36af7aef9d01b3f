"""Design sweeps: designs, invalid and faulted cases as rows, a real kill and resume, a changed sweep file,
the local pool against a real Dask cluster, bad sweep files."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import REPO, with_default_sigint
from energyopt.cli import main
from energyopt.sweeps import read_sweep

REFERENCE = REPO / "studies" / "pick_and_place" / "study.toml"


def _sweep(folder: Path, body: str, name: str = "sweep.toml") -> Path:
    path = folder / name
    path.write_text(f'[sweep]\nstudy = "{REFERENCE.as_posix()}"\n' + body)
    return path


def _rows(path: Path) -> list[dict]:
    import pyarrow.parquet as pq
    return pq.read_table(path).to_pylist()


GRID = """design = "grid"
[[parameters]]
path = "robot.payload.mass_kg"
range = [0.0, 8.0]
count = 4
[[parameters]]
path = "bus.extra_capacitance_f"
values = [0.0, 0.002, -1.0]
"""


def test_a_grid_sweep_gives_one_row_per_case_and_bad_values_are_rows(tmp_path):
    path = _sweep(tmp_path, GRID)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "2", "--quiet"]) == 0
    rows = _rows(tmp_path / "out" / "results.parquet")
    assert [r["case"] for r in rows] == list(range(12)) and len({r["case_id"] for r in rows}) == 12
    invalid = [r for r in rows if r["parameter.bus.extra_capacitance_f"] == -1.0]
    assert len(invalid) == 4 and all(r["status"] == "invalid" and "extra_capacitance_f" in r["message"] for r in invalid)
    ok = [r for r in rows if r["status"] == "ok"]
    assert len(ok) == 8
    # physics in the table: more payload costs more energy at equal capacitance
    for cap in (0.0, 0.002):
        energies = [r["cycle_energy_j"] for r in sorted(ok, key=lambda r: r["parameter.robot.payload.mass_kg"])
                    if r["parameter.bus.extra_capacitance_f"] == cap]
        assert energies == sorted(energies)
    for name in ("summary.json", "sensitivity.png", "pareto.png", "report.html"):
        assert (tmp_path / "out" / name).is_file()


def test_a_sweep_killed_midway_resumes_to_the_same_rows_without_duplicates(tmp_path):
    body = """design = "grid"
[[parameters]]
path = "moves.0.dwell_s"
range = [0.1, 1.1]
count = 48
"""                                                 # 48 cases of one compiled step: 6 parts
    path = _sweep(tmp_path, body)
    assert main(["sweep", str(path), "--out", str(tmp_path / "whole"), "--workers", "1", "--quiet", "--no-report"]) == 0
    whole = _rows(tmp_path / "whole" / "results.parquet")
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-m", "energyopt", "sweep", str(path), "--out", str(out), "--workers", "1",
                             "--quiet", "--no-report"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not list((out / "parts").glob("part-*.parquet")):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)               # a real kill, mid-sweep: no clean-up runs
    proc.wait()
    parts = list((out / "parts").glob("part-*.parquet"))
    assert 1 <= len(parts) < 6 and not (out / "results.parquet").exists()
    assert main(["sweep", str(path), "--out", str(out), "--quiet", "--no-report"]) == 2      # not without --resume
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1", "--resume", "--quiet", "--no-report"]) == 0
    resumed = _rows(out / "results.parquet")
    assert resumed == whole
    # the parts hold every case exactly once: nothing finished was computed again
    import pyarrow.parquet as pq
    ids = [i for part in (out / "parts").glob("part-*.parquet") for i in pq.read_table(part).column("case_id").to_pylist()]
    assert sorted(ids) == sorted(r["case_id"] for r in whole)


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid``, from /proc (the process table, not the sweep's own records)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_sweep_stopped_by_a_signal_keeps_whole_parts_and_leaves_no_worker(tmp_path, signum):
    """A batch scheduler's cancel (SIGTERM) or a Ctrl-C (SIGINT) mid-sweep, sent to the sweep's process: it
    exits with 128 + the signal's number within seconds, its pool workers are gone from the process table,
    every part is a whole Parquet file, and --resume gives the rows of an uninterrupted sweep."""
    import pyarrow.parquet as pq
    # 200 cases that share one compiled step (the first move's dwell): long enough a sweep that a stop lands mid-way
    body = 'design = "grid"\n[[parameters]]\npath = "moves.0.dwell_s"\nrange = [0.1, 1.1]\ncount = 200\n'
    path = _sweep(tmp_path, body)
    out = tmp_path / "stopped"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-m", "energyopt", "sweep", str(path), "--out", str(out), "--workers", "2",
                             "--quiet", "--no-report"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, preexec_fn=with_default_sigint)
    deadline = time.time() + 120
    while time.time() < deadline and not list((out / "parts").glob("part-*.parquet")):
        time.sleep(0.05)
    workers = _children(proc.pid)
    if len(workers) != 2:                       # say why: the sweep ended (its error), or no part came in time
        proc.kill()
        raise AssertionError(f"{len(workers)} workers, sweep exit {proc.poll()}: {proc.communicate()[1][-3000:]}")
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 128 + signum, err
    assert f"stopped by {signal.Signals(signum).name}" in err and "--resume" in err and "Traceback" not in err
    deadline = time.time() + 5
    while time.time() < deadline and any(_alive(pid) for pid in workers):
        time.sleep(0.05)
    assert not any(_alive(pid) for pid in workers), "a worker outlived the sweep"
    kept = [i for part in (out / "parts").glob("part-*.parquet") for i in pq.read_table(part).column("case_id").to_pylist()]
    assert 8 <= len(kept) < 200 and f"{len(kept)} of 200 cases are kept" in err
    assert not list((out / "parts").glob(".tmp-*")) and not (out / "results.parquet").exists()
    if signum == signal.SIGTERM:           # the rest, resumed, completes the table
        assert main(["sweep", str(path), "--out", str(out), "--workers", "2", "--resume", "--quiet", "--no-report"]) == 0
        rows = _rows(out / "results.parquet")
        assert [r["case"] for r in rows] == list(range(200)) and all(r["status"] == "ok" for r in rows)
        energies = [r["cycle_energy_j"] for r in rows]
        assert energies == sorted(energies)   # a longer hold against gravity, more energy: one consistent table


def test_a_changed_sweep_file_recomputes_only_the_new_cases(tmp_path):
    first = _sweep(tmp_path, 'design = "zip"\n[[parameters]]\npath = "robot.payload.mass_kg"\nvalues = [1.0, 2.0]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(first), "--out", str(out), "--workers", "1", "--quiet", "--no-report"]) == 0
    second = _sweep(tmp_path, 'design = "zip"\n[[parameters]]\npath = "robot.payload.mass_kg"\nvalues = [1.0, 2.0, 3.0]\n')
    import pyarrow.parquet as pq
    before = {p.name for p in (out / "parts").glob("part-*.parquet")}
    assert main(["sweep", str(second), "--out", str(out), "--workers", "1", "--resume", "--quiet", "--no-report"]) == 0
    new = [p for p in (out / "parts").glob("part-*.parquet") if p.name not in before]
    assert len(new) == 1 and pq.read_table(new[0]).num_rows == 1
    assert [r["parameter.robot.payload.mass_kg"] for r in _rows(out / "results.parquet")] == [1.0, 2.0, 3.0]


def test_a_dask_cluster_gives_the_same_table_as_the_local_pool(tmp_path):
    distributed = pytest.importorskip("distributed", reason="Dask is the optional extra energyopt[dask]")
    body = 'design = "sobol"\nsamples = 8\nseed = 3\n[[parameters]]\npath = "robot.payload.mass_kg"\nrange = [0.0, 8.0]\n' \
           '[[parameters]]\npath = "simulation.start_delay_s"\nrange = [0.05, 0.2]\n'
    path = _sweep(tmp_path, body)
    assert main(["sweep", str(path), "--out", str(tmp_path / "local"), "--workers", "2", "--quiet", "--no-report"]) == 0
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        assert main(["sweep", str(path), "--out", str(tmp_path / "dask"), "--scheduler", cluster.scheduler_address,
                     "--quiet", "--no-report"]) == 0
    assert _rows(tmp_path / "dask" / "results.parquet") == _rows(tmp_path / "local" / "results.parquet")


def test_cluster_workers_need_none_of_the_clients_files(tmp_path):
    """A user's study that extends a base in another folder and names its URDF, gearboxes and motor file by
    relative paths: packed on the client, then every one of those files moved away, a Dask cluster's workers
    give the rows the local pool gave (an invalid case's message naming the client's files as before)."""
    import shutil

    import tomli_w
    distributed = pytest.importorskip("distributed", reason="Dask is the optional extra energyopt[dask]")
    from conftest import pendulum_document
    from energyopt.sweeps.packing import pack
    from energyopt.sweeps import case_ids, read_sweep, run_packed_chunk
    files = tmp_path / "files"
    (files / "base").mkdir(parents=True)
    (files / "user").mkdir()
    shutil.copytree(REPO / "robots" / "pendulum", files / "base" / "robot")
    base = pendulum_document("packed_base")
    base["robot"]["model"] = "robot/robot.urdf"                     # its gearboxes.toml beside it, by default
    (files / "base" / "base.toml").write_text(tomli_w.dumps(base))
    shutil.copy(REPO / "robots" / "drives" / "msk050b_0600.toml", files / "user" / "my_motor.toml")
    axes = {"axes": {"P": {**base["axes"]["P"], "motor": "my_motor.toml"}}}     # extends replaces whole tables
    (files / "user" / "study.toml").write_text('extends = "../base/base.toml"\n' + tomli_w.dumps(axes))
    sweep_file = tmp_path / "sweeps" / "sweep.toml"
    sweep_file.parent.mkdir()
    sweep_file.write_text('[sweep]\nstudy = "../files/user/study.toml"\ndesign = "zip"\n[[parameters]]\n'
                          'path = "robot.payload.mass_kg"\nvalues = [0.0, 1.5, 1.0]\n'
                          '[[parameters]]\npath = "robot.payload.frame"\nvalues = ["tip", "tip", "tip"]\n'
                          '[[parameters]]\npath = "axes.P.initial_position_rad"\nvalues = [0.0, 0.0, 9.0]\n')
    assert main(["sweep", str(sweep_file), "--out", str(tmp_path / "local"), "--quiet", "--no-report"]) == 0
    local = _rows(tmp_path / "local" / "results.parquet")
    assert [r["status"] for r in local] == ["ok", "ok", "invalid"]
    assert str(files / "base" / "robot" / "robot.urdf") in local[2]["message"]      # the URDF's <limit>
    sweep = read_sweep(sweep_file)
    chunk = [(k, cid, case) for k, (cid, case) in enumerate(zip(case_ids(sweep), sweep["cases"]))]
    packed = pack(sweep["study"])
    shutil.move(files, tmp_path / "gone")                           # the client's copies are away
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster.scheduler_address) as client:
            rows = client.submit(run_packed_chunk, packed, chunk, "simulate", {}, pure=False).result()
    assert [{k: v for k, v in r.items() if v is not None} for r in rows] == \
        [{k: v for k, v in r.items() if v is not None} for r in local]


@pytest.mark.parametrize("body, phrase", [
    ('[[parameters]]\npath = "bus.no_such_field"\nvalues = [1.0]\n', "does not have"),
    ('[[parameters]]\npath = "robot.payload.mass_kg"\nrange = [2.0, 2.0]\ncount = 3\n', "empty"),
    ('[[parameters]]\npath = "robot.payload.mass_kg"\nrange = [0.0, 2.0]\ncount = -3\n', "count"),
    ('design = "random"\n[[parameters]]\npath = "robot.payload.mass_kg"\nvalues = [1.0]\n', "design"),
    ('[[parameters]]\npath = "robot.payload.mass_kg"\nrange = [0.0, 2.0]\n', "count: missing"),
    ('[[parameters]]\npath = "robot.payload.mass_kg"\nvalues = []\n', "non-empty list"),
    ('', "parameters: missing"),
    # issue 25: paths the base study does not have are errors before anything runs
    ('[[parameters]]\npath = "axes.A9.max_velocity_rad_s"\nvalues = [1.0]\n', "parameters[0].path"),
    ('[[parameters]]\npath = "moves.7.dwell_s"\nvalues = [0.2]\n', "parameters[0].path"),
    ('[[parameters]]\npath = "moves.x.dwell_s"\nvalues = [0.2]\n', "parameters[0].path"),
    ('[[parameters]]\npath = "buses.T.extra_capacitance_f"\nvalues = [0.001]\n', "parameters[0].path"),
    # found by the fuzz campaign: values of two kinds made one results column pyarrow cannot hold
    ('[[parameters]]\npath = "robot.payload.mass_kg"\nvalues = [1.0, "1.0"]\n', "values of one kind"),
])
def test_bad_sweep_files_are_clear_errors_and_write_nothing(tmp_path, capsys, body, phrase):
    path = _sweep(tmp_path, body)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert phrase in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_sampled_designs_are_seeded():
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        body = 'design = "lhs"\nsamples = 5\nseed = 7\n[[parameters]]\npath = "robot.payload.mass_kg"\nrange = [1.0, 9.0]\n'
        path = _sweep(Path(tmp), body)
        a, b = read_sweep(path)["cases"], read_sweep(path)["cases"]
        assert a == b and len(a) == 5 and all(1.0 <= c["robot.payload.mass_kg"] <= 9.0 for c in a)


def test_batched_simulation_equals_one_at_a_time():
    """Studies that share a compiled step (different capacitance, drive limits, gear efficiency, moves of
    different lengths) simulated together give each study's own run, to the last bit."""
    import numpy as np

    import energyopt
    from energyopt.sim.simulate import simulate_batch
    overrides = [{}, {"bus.extra_capacitance_f": 0.003}, {"axes.A2.max_velocity_rad_s": 1.0},
                 {"moves.1.dwell_s": 0.2, "axes.A3.max_acceleration_rad_s2": 4.0}]
    studies = [energyopt.load_study(REFERENCE, o) for o in overrides]
    batch = simulate_batch(studies)
    for study, together in zip(studies, batch):
        alone = energyopt.simulate(study)
        assert together.duration_s == alone.duration_s
        for name in ("position", "current_a", "energy_j", "power_w"):
            assert np.max(np.abs(getattr(together, name) - getattr(alone, name))) <= 1e-9
        assert abs(together.summary()["total_grid_energy_j"] - alone.summary()["total_grid_energy_j"]) <= 1e-9
    assert len({r.duration_s for r in batch}) > 1                 # runs of different lengths in one batch


@pytest.mark.parametrize("target", ["itself", "urdf", "csv"])
def test_sweep_study_that_is_no_study_is_an_error_naming_the_field(tmp_path, capsys, target):
    files = {"urdf": REPO / "robots" / "pendulum" / "robot.urdf", "csv": tmp_path / "data.csv"}
    (tmp_path / "data.csv").write_text("a,b\n1,2\n")
    path = tmp_path / "sweep.toml"
    study = path if target == "itself" else files[target]
    path.write_text(f'[sweep]\nstudy = "{study.as_posix()}"\n[[parameters]]\npath = "moves.0.dwell_s"\n'
                    'values = [0.2]\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "sweep.study" in err and "Traceback" not in err and not (tmp_path / "out").exists()


def test_a_grid_too_large_is_refused_from_its_counts_before_it_is_built(tmp_path, capsys, monkeypatch):
    import itertools

    import energyopt.sweeps.spec as sweep_module
    monkeypatch.setattr(sweep_module.itertools, "product", lambda *a: pytest.fail("the grid was built"))
    path = _sweep(tmp_path, '[[parameters]]\npath = "robot.payload.mass_kg"\nrange = [0.0, 8.0]\ncount = 1000000\n'
                            '[[parameters]]\npath = "bus.extra_capacitance_f"\nrange = [0.0, 0.01]\ncount = 1000000\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "1e+12 cases" in err and "at most" in err and "Traceback" not in err
    assert itertools.product is not None
