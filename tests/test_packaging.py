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


# --------------------------------------------------------------------------- the package as installed
def _source_modules() -> list[str]:
    names = []
    for file in sorted((REPO / "energyopt").rglob("*.py")):
        parts = list(file.relative_to(REPO).with_suffix("").parts)
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names + ["energyopt.robots", "energyopt.studies"]


def test_the_wheel_holds_every_module_of_the_source_tree_and_its_data(installed_wheel):
    code = ("import importlib, sys, energyopt\n"
            "for name in sys.argv[1:]:\n    importlib.import_module(name)\n"
            "print(energyopt.__file__)\n"
            "print(len(energyopt.shipped_studies()))")
    modules = _source_modules()
    out = installed_wheel.run([str(installed_wheel.python), "-c", code, *modules])
    assert out.returncode == 0, out.stderr[-3000:]
    location, shipped = out.stdout.split()
    assert location.startswith(str(installed_wheel.venv)), location          # the wheel's, not the checkout's
    studies = [f for f in (REPO / "studies").glob("*/*.toml")
               if re.search(r"(?m)^\s*(\[study\]|extends\s*=)", f.read_text())]      # the study files of the tree
    assert int(shipped) == len(studies) >= 10
    import zipfile
    names = set(zipfile.ZipFile(installed_wheel.wheel).namelist())
    assert "energyopt/py.typed" in names
    for data in ("energyopt/robots/kr10_r1100_2/robot.urdf", "energyopt/robots/drives/msk050b_0600.toml",
                 "energyopt/studies/pick_and_place/study.toml"):
        assert data in names, data


def test_every_command_runs_once_from_the_installed_wheel(installed_wheel):
    """Each command on a shipped study by name, from a folder outside the checkout, as a user runs them."""
    run, cmd = installed_wheel.run, str(installed_wheel.command)
    steps = [
        ["simulate", "pick_and_place", "--out", "sim"],
        ["optimise", "pick_and_place", "--vary", "limits", "--generations", "2", "--population", "2", "--out", "opt",
         "--quiet"],
        ["emulate", "pick_and_place", "--send", "udp://127.0.0.1:9", "--cycles", "3", "--noise", "0.01",
         "--replay-file", "machine.parquet"],
        ["online", "pick_and_place", "--replay", "machine.parquet", "--out", "twin", "--quiet"],
        ["identify", "pick_and_place", "--log", "machine.parquet", "--what", "friction", "--out", "identified"],
        ["validate", "--out", "validation", "--quiet"],
    ]
    (installed_wheel.work / "sweep.toml").write_text(
        '[sweep]\nstudy = "pick_and_place"\n[[parameters]]\npath = "moves.0.dwell_s"\nvalues = [0.2, 0.4]\n')
    steps.append(["sweep", "sweep.toml", "--out", "swept", "--quiet"])
    for args in steps:
        out = run([cmd, *args])
        assert out.returncode in (0, 1) if args[0] == "validate" else out.returncode == 0, (args, out.stderr[-3000:])
        assert "Traceback" not in out.stderr, (args, out.stderr[-3000:])
    work = installed_wheel.work
    for produced in ("sim/summary.json", "opt/optimised_study.toml", "machine.parquet", "twin/online.json",
                     "identified/calibrated_study.toml", "validation/validation.json", "swept/results.parquet"):
        assert (work / produced).is_file(), produced
    assert not (REPO / "sim").exists() and not (REPO / "out").exists()


def _python_examples() -> dict[str, str]:
    """Every page's ```python blocks, in order, as one script per page (a later block may use an earlier one's
    names, as a reader does)."""
    pages = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md")), *sorted((REPO / "studies").glob("*/README.md"))]
    found = {}
    for page in pages:
        blocks = re.findall(r"(?ms)^```python\n(.*?)^```", page.read_text())
        if blocks:
            found[str(page.relative_to(REPO))] = "\n".join(blocks)
    return found


EXAMPLES = _python_examples()


def test_the_docs_have_python_examples():
    assert {"README.md", "docs/api.md", "docs/optimise.md"} <= set(EXAMPLES)


@pytest.mark.parametrize("page", sorted(EXAMPLES))
def test_every_python_example_runs_from_outside_the_checkout_against_the_wheel(installed_wheel, page):
    folder = installed_wheel.work / "examples" / page.replace("/", "_")
    folder.mkdir(parents=True)
    (folder / "example.py").write_text(EXAMPLES[page])
    out = installed_wheel.run([str(installed_wheel.python), "example.py"], timeout=900, cwd=folder)
    assert out.returncode == 0, f"{page}:\n{out.stderr[-4000:]}"
