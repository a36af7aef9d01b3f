"""The README's commands, .ci/run and the installed data files agree."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from conftest import REPO


def _quick_start_commands():
    text = (REPO / "README.md").read_text()
    block = re.search(r"(?ims)^#+\s*quick ?start.*?```(?:sh|bash|shell|console)?\n(.*?)```", text).group(1)
    return [line.strip() for line in block.splitlines() if line.strip() and not line.strip().startswith("#")]


def test_readme_has_two_commands_and_ci_runs_the_second():
    commands = _quick_start_commands()
    assert len(commands) == 2
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    assert commands[1] in ci
    assert "studies/pick_and_place/study.toml" in commands[0]


def test_installed_package_finds_its_robot_data(tmp_path):
    """Run from outside the checkout, so the installed package (not the source tree) is imported."""
    code = ("import energyopt, energyopt.paths as p; r = p.robots_dir(); s = p.studies_dir(); "
            "print(energyopt.__file__); print((r / 'kr10_r1100_2' / 'robot.urdf').is_file(), "
            "(r / 'drives' / 'msk050b_0600.toml').is_file(), (s / 'pick_and_place' / 'study.toml').is_file(), "
            "(s / 'validation' / 'kr10_swing.toml').is_file())")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    if proc.returncode != 0:
        pytest.skip("energyopt is not installed in this interpreter (running from the source tree)")
    location, found = proc.stdout.splitlines()[:2]
    if location.startswith(str(REPO / "energyopt")):
        pytest.skip("energyopt is installed in editable mode; the source tree's robots/ is used")
    assert found == "True True True True"
