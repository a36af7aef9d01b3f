"""`energyopt validate`: every case against its independent reference, skips that are not passes."""

from __future__ import annotations

import json

import pytest

from energyopt.cli import main
from energyopt.validation import default_measured_path, voraus_cases


def test_validate_passes_every_case(tmp_path, capsys):
    out = tmp_path / "json" / "cases.json"
    status = main(["validate", "--json", str(out), "--out", str(tmp_path / "val")])
    stdout = capsys.readouterr().out
    cases = json.loads(out.read_text())
    assert status == 0, stdout
    names = [c["name"] for c in cases]
    for group in ("closed_form", "mujoco", "seed"):
        assert any(n.startswith(group) for n in names)
    for case in cases:
        assert set(case) >= {"name", "reference", "simulated", "relative_error", "tolerance", "passed", "source"}
        assert case["passed"] in (True, None)
        assert case["passed"] is True or case["skipped"] or case["comparison"] == "report"
        if case["comparison"] == "relative" and not case["skipped"]:
            assert case["tolerance"] <= 0.05 and case["relative_error"] <= case["tolerance"]
    # the closed-form and MuJoCo tolerances are those of the issue
    assert all(c["tolerance"] <= 0.01 for c in cases if c["name"].startswith("closed_form"))
    assert all(c["tolerance"] <= 0.005 for c in cases if c["name"].startswith("mujoco") and not c["skipped"])
    assert (tmp_path / "val" / "validation.json").is_file()


def test_measured_data_cases_when_the_sample_is_there():
    path = default_measured_path()
    if not path.is_file():
        pytest.skip(f"voraus-AD sample not found at {path}")
    cases = voraus_cases(path)
    judged = [c for c in cases if c.comparison == "relative"]
    assert any("dc_input" in c.name for c in judged)
    assert all(c.passed for c in judged)


def test_missing_measured_data_is_skipped_not_passed(tmp_path):
    cases = voraus_cases(tmp_path / "nothing.parquet")
    assert len(cases) == 1 and cases[0].skipped and cases[0].passed is None


def test_validate_rejects_a_missing_measured_path(tmp_path, capsys):
    status = main(["validate", "--measured", str(tmp_path / "absent.parquet")])
    assert status == 2 and "does not exist" in capsys.readouterr().err
