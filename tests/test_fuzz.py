"""The project's own input fuzz campaign (tests/fuzzing.py) in the default test run.

A fixed seed and case count, so the run is the same every time; ``ENERGYOPT_FUZZ_CASES`` and
``ENERGYOPT_FUZZ_SEED`` choose a longer or another campaign (docs/validation.md, "Input fuzzing").
The campaign runs in its own process under an address-space limit (fuzzing.MEMORY_LIMIT_BYTES).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import fuzzing
from conftest import REPO

CASES = int(os.environ.get("ENERGYOPT_FUZZ_CASES", "800"))
SEED = int(os.environ.get("ENERGYOPT_FUZZ_SEED", "0"))


def test_fuzz_campaign_finds_no_defect(tmp_path):
    report_path = tmp_path / "fuzz.json"
    env = {**os.environ, "ENERGYOPT_NO_COMPILE": "1"}
    proc = subprocess.run([sys.executable, str(REPO / "tests" / "fuzzing.py"), "--seed", str(SEED), "--cases", str(CASES),
                           "--report", str(report_path), "--quiet", "--jobs", "2"], capture_output=True, text=True, cwd=tmp_path,
                          env=env, timeout=1800)
    assert report_path.is_file(), f"the campaign itself failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    report = json.loads(report_path.read_text())
    defects = [f"case {d['index']} ({d['description']}): {d['detail'][:400]}" for d in report["defects"]]
    assert not defects, "replay with: python tests/fuzzing.py --seed %d --case N\n" % SEED + "\n".join(defects[:20])
    assert proc.returncode == 0
    # the campaign must reach both sides of the promise, or it tests nothing
    counts = report["counts"]
    assert counts.get("ok", 0) >= 0.05 * CASES and counts.get("rejected", 0) >= 0.5 * CASES, counts
    assert report["peak_rss_mb"] < fuzzing.MEMORY_LIMIT_BYTES / 1024 ** 2
    # each family of inputs (issue 25: cells, setpoint streams, the twin's replay files, sweep files) is
    # reached on both sides: some mutations are refused, some still run
    for family in ("seed study cell", "mutate stream", "mutate replay", "mutate sweep"):
        outcomes = {r["outcome"] for r in report["results"] if family in r["description"]}
        assert {"ok", "rejected"} <= outcomes, (family, outcomes)


def _checked(tmp_path: Path, status, stderr, crash=None, summary=None, write_out=False):
    if summary is not None or write_out:
        (tmp_path / "out").mkdir(exist_ok=True)
        if summary is not None:
            (tmp_path / "out" / "summary.json").write_text(json.dumps(summary))
    return fuzzing.check_outcome(["simulate", str(tmp_path / "study.toml")], status, "", stderr, crash, tmp_path)[0]


def _summary(net=10.0, residual=0.0):
    axis = {k: 0.0 for k in fuzzing.AXIS_TERMS}
    axis.update(mechanical_energy_j=8.0, copper_loss_j=2.0, energy_j=net, consumed_energy_j=12.0,
                recovered_energy_j=2.0)
    bus = {"grid_import_energy_j": 12.0, "grid_export_energy_j": 0.0, "chopper_energy_j": 0.0,
           "books_residual_j": residual}
    return {"axes": {"A": axis}, "buses": {"bus": bus}}


def test_the_checker_can_fail(tmp_path):
    """Each broken promise is classed a defect (else the campaign above could pass whatever the code does)."""
    study = str(tmp_path / "study.toml")
    assert _checked(tmp_path, 2, f"energyopt: error: {study}: moves[0].dwell_s: is -1") == "rejected"
    assert _checked(tmp_path, 2, "Traceback (most recent call last):\nValueError: x\n") == "defect"
    assert _checked(tmp_path, 2, "energyopt: error: something went wrong") == "defect"          # names no file
    assert _checked(tmp_path, 2, f"energyopt: error: {study}: a\nenergyopt: error: {study}: b") == "defect"
    assert _checked(tmp_path, 2, f"Error: urdfdom says so\nenergyopt: error: {study}: x") == "defect"  # stray output
    assert _checked(tmp_path, 2, "energyopt: error: --set: x: out of memory") == "defect"
    assert _checked(tmp_path, 2, f"energyopt: error: {study}: x", write_out=True) == "defect"  # wrote something
    assert _checked(tmp_path, 1, "energyopt: error: the simulation diverged") == "defect"
    assert _checked(tmp_path, None, "", crash="KeyError escaped main") == "defect"
    assert _checked(tmp_path, 0, "", summary=_summary()) == "ok"
    assert _checked(tmp_path, 0, "", summary=_summary(net=10.5)) == "defect"                  # axis books open
    assert _checked(tmp_path, 0, "", summary=_summary(residual=1e-3)) == "defect"             # bus books open
    bad = _summary()
    bad["axes"]["A"]["peak_current_a"] = float("nan")
    assert _checked(tmp_path, 0, "", summary=bad) == "defect"


@pytest.mark.parametrize("index", [3, 17])
def test_a_case_replays_identically(tmp_path, index):
    """A case is a function of (seed, index) alone: the same files and arguments every time."""
    first, second = tmp_path / "a", tmp_path / "b"
    for folder in (first, second):
        folder.mkdir()
    args_a, what_a = fuzzing.make_case(SEED, index, first)
    args_b, what_b = fuzzing.make_case(SEED, index, second)
    assert what_a == what_b
    assert [a.replace(str(first), "") for a in args_a] == [a.replace(str(second), "") for a in args_b]
    for path in first.rglob("*"):
        if path.is_file():
            assert path.read_bytes() == (second / path.relative_to(first)).read_bytes()
