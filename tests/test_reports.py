"""Reports people open: report.html of simulate, optimise, validate and identify, rendered in headless Chromium; the
console's DC-link lines and progress; motion_blocks.csv."""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path

import pytest

import energyopt
from browser import render
from conftest import REPO, pendulum_document, write_study
from energyopt.cli import main
from energyopt.report.html import validation_page, write_report
from energyopt.progress import Progress, optimiser_progress
from energyopt.validation import closed_form_cases

def _check(page, name: str, min_traces: int, height: int = 3800):
    """Render in headless Chromium; the screenshot goes beside the page, or to $ENERGYOPT_SCREENSHOTS (how
    docs/reports/ was made: ENERGYOPT_SCREENSHOTS=docs/reports pytest tests/test_reports.py)."""
    folder = Path(os.environ.get("ENERGYOPT_SCREENSHOTS") or page.parent)
    folder.mkdir(parents=True, exist_ok=True)
    shot = folder / f"{name}.png"
    traces, console = render(page, shot, height)
    assert console == [], console[:3]               # no errors, no failed loads (no network), nothing logged
    assert traces >= min_traces                     # every plot drew, with data
    assert shot.stat().st_size > 20_000


def test_the_simulate_report_renders_with_its_plots_and_energy_flow(tmp_path, capsys):
    assert main(["simulate", str(REPO / "studies" / "pick_and_place" / "study.toml"), "--out", str(tmp_path),
                 "--no-plots"]) == 0
    out = capsys.readouterr().out
    # the console's DC-link line under the axis table
    assert "DC link bus (diode): grid import" in out and "peak supply current" in out and "voltage" in out
    _check(tmp_path / "report.html", "simulate", min_traces=6 * 1 + 1)


def test_the_optimise_report_renders_and_motion_blocks_hold_the_chosen_limits(tmp_path, capsys):
    study = write_study(tmp_path, pendulum_document("pendulum_report", dwells=(0.4, 0.3)))
    out = tmp_path / "opt"
    assert main(["optimise", str(study), "--out", str(out), "--generations", "3", "--population", "4", "--quiet"]) == 0
    assert "generation" not in capsys.readouterr().err                     # --quiet: no progress
    _check(out / "report.html", "optimise", min_traces=2 * 6 + 1)
    rows = list(csv.DictReader((out / "motion_blocks.csv").open()))
    optimised = energyopt.load_study(out / "optimised_study.toml")
    assert len(rows) == sum(len(m.targets) for m in optimised.moves)
    ratio = optimised.axes[0].drivetrain.gearbox.gear_ratio
    for row, move in zip(rows, optimised.moves):
        assert float(row["position_rad"]) == move.targets["P"]
        assert float(row["velocity_rad_s"]) == pytest.approx(move.max_velocity["P"], rel=1e-12)
        assert float(row["acceleration_rad_s2"]) == pytest.approx(move.max_acceleration["P"], rel=1e-12)
        assert float(row["jerk_rad_s3"]) == pytest.approx(move.max_jerk["P"], rel=1e-12)
        assert float(row["dwell_s"]) == pytest.approx(move.dwell_s)
        # motor units through the gear: rpm = rad/s * N * 60 / (2 pi)
        assert float(row["velocity_rpm"]) == pytest.approx(move.max_velocity["P"] * abs(ratio) * 60 / (2 * math.pi))


def test_the_validate_report_renders(tmp_path):
    cases = closed_form_cases(tmp_path)
    page = write_report(validation_page(cases), tmp_path)
    _check(page, "validate", min_traces=1, height=1300)


def test_progress_is_a_bar_on_a_terminal_lines_otherwise_and_nothing_when_quiet():
    class Terminal(io.StringIO):
        def isatty(self):
            return True
    bar, lines, quiet = Terminal(), io.StringIO(), io.StringIO()
    for stream, q in ((bar, False), (lines, False), (quiet, True)):
        report = optimiser_progress(4, q, stream)
        for g in range(1, 5):
            report(g, 1.0 / g, 10 * g, 0.1 * g)
        report.close()
    assert "4/4" in bar.getvalue() and "generation/s" in bar.getvalue()         # the bar, with its rate
    assert lines.getvalue().count("\n") == 4 and "generation   4: best objective 0.25000" in lines.getvalue()
    assert quiet.getvalue() == ""
    p = Progress(None, "group", False, lines)
    p.step("validating: closed form")
    assert lines.getvalue().endswith("  validating: closed form\n")


def test_the_identify_report_renders_with_the_guard_and_what_the_logs_could_tell(tmp_path, capsys):
    """identify's report.html: per log part and axis the measured current against the prediction (2 parts x
    2 axes, 3 traces each), and the tables of the guard, of what the logs could tell and of the signals."""
    from test_identify import machine_study, write_log
    study = energyopt.load_study(REPO / "studies" / "pick_and_place" / "study.toml")
    log = write_log(tmp_path / "fit.csv", energyopt.simulate(machine_study(study)), 0.01, 1)
    out = tmp_path / "identified"
    assert main(["identify", str(REPO / "studies" / "pick_and_place" / "study.toml"), "--log", str(log),
                 "--out", str(out)]) == 0
    text = (out / "report.html").read_text()
    for title in ("Guard: the calibrated study against the study on the held-out logs", "What the logs could tell",
                  "Nuisances of the measurement", "Signals: velocity and acceleration from the filtered positions"):
        assert title in text, title
    _check(out / "report.html", "identify", min_traces=2 * 2 * 3, height=5200)


def test_the_drivetrain_report_renders_with_the_trains_both_verdicts_and_each_change(tmp_path, capsys):
    out = tmp_path / "dt"
    assert main(["optimise", str(REPO / "studies" / "pick_and_place" / "drivetrain.toml"), "--vary", "drivetrain",
                 "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "drive train A2: motor" in printed and "drive train A3: motor" in printed
    _check(out / "report.html", "drivetrain", min_traces=2 * 6 + 1, height=4200)
    page = (out / "report.html").read_text()
    for title in ("Drive trains as written and chosen", "Sizing verdict as written and chosen",
                  "change alone against the study as written", "Cost over the"):
        assert title in page, title
    markdown = (out / "report.md").read_text()
    assert "| A2 | chosen |" in markdown and "| A3 | as written |" in markdown and "gear rms" in markdown
