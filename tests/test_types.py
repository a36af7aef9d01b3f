"""The public API is typed and documented (issue 31): mypy is clean on its modules and on a planning script that
uses it, and every public name, method and property has a docstring and full annotations."""

from __future__ import annotations

import inspect
import re
import subprocess
import sys

import pytest

import energyopt
from conftest import REPO

#: the modules the public names live in (docs/api.md); mypy checks them whole
PUBLIC_MODULES = ["energyopt/__init__.py", "energyopt/errors.py", "energyopt/frozen.py", "energyopt/study/__init__.py", "energyopt/study/core.py", "energyopt/study/types.py",
                  "energyopt/study/files.py", "energyopt/study/standby.py", "energyopt/sim/standby.py",
                  "energyopt/sim/result.py", "energyopt/sim/simulate.py", "energyopt/optimisers/core.py",
                  "energyopt/optimisers/registry.py", "energyopt/sweeps/__init__.py", "energyopt/sweeps/run.py",
                  "energyopt/sweeps/spec.py", "energyopt/identify/__init__.py", "energyopt/identify/calibration.py",
                  "energyopt/identify/guard.py", "energyopt/identify/logs.py", "energyopt/identify/signals.py",
                  "energyopt/fmu/__init__.py", "energyopt/fmu/export.py", "energyopt/fmu/interface.py",
                  "energyopt/model/drivetrain.py", "energyopt/optimisers/drivetrain.py",
                  "energyopt/optimisers/drivetrain_screen.py", "energyopt/report/drivetrain.py", "energyopt/sim/sizing.py"]


def _mypy(tmp_path, *files: str):
    pytest.importorskip("mypy")
    return subprocess.run([sys.executable, "-m", "mypy", "--cache-dir", str(tmp_path / "mypy-cache"),
                           "--config-file", str(REPO / "pyproject.toml"), *files], capture_output=True, text=True,
                          cwd=REPO, timeout=900)


def test_mypy_is_clean_on_the_public_modules_and_on_a_planning_script(tmp_path):
    text = (REPO / "docs" / "api.md").read_text()
    script = tmp_path / "planning.py"
    script.write_text(re.search(r"(?ms)^```python\n(.*?)^```", text).group(1) + "\n"
                      "energy: float = results['as written'].cycle_energy_j\n"
                      "saved: float = best.savings.energy_percent\n"
                      "study2: energyopt.Study = best.optimised_study\n")
    wrong = tmp_path / "wrong.py"
    wrong.write_text("import energyopt\nstudy = energyopt.load_study('pick_and_place')\n"
                     "energy: str = energyopt.simulate(study).cycle_energy_j\n")
    out = _mypy(tmp_path, *PUBLIC_MODULES, str(script))
    assert out.returncode == 0, out.stdout[-4000:]
    refused = _mypy(tmp_path, str(wrong))                     # and it can fail: a float is no str
    assert refused.returncode == 1 and "wrong.py:3" in refused.stdout, refused.stdout


def _public_callables():
    for name in energyopt.__all__:
        obj = getattr(energyopt, name)
        if inspect.isfunction(obj):
            yield name, obj
        elif inspect.isclass(obj) and not issubclass(obj, BaseException):
            yield name, obj
            for attr, member in vars(obj).items():
                if attr.startswith("_") or attr in getattr(obj, "__dataclass_fields__", {}):
                    continue
                if isinstance(member, property):
                    yield f"{name}.{attr}", member.fget
                elif inspect.isfunction(member) or isinstance(member, (classmethod, staticmethod)):
                    yield f"{name}.{attr}", getattr(member, "__func__", member)


def test_every_public_name_method_and_property_has_a_docstring_and_annotations():
    missing_doc, missing_types = [], []
    for name, obj in _public_callables():
        if not (obj.__doc__ or "").strip():
            missing_doc.append(name)
        if inspect.isfunction(obj):
            signature = inspect.signature(obj)
            unannotated = [p for p, v in signature.parameters.items() if p not in ("self", "cls")
                           and v.annotation is inspect.Parameter.empty]
            if unannotated or signature.return_annotation is inspect.Signature.empty:
                missing_types.append(f"{name}({', '.join(unannotated)})")
    assert not missing_doc, missing_doc
    assert not missing_types, missing_types


def test_the_error_classes_are_documented():
    for name in ("EnergyoptError", "InputError", "ArgumentError", "SimulationError", "SolverError"):
        assert (getattr(energyopt, name).__doc__ or "").strip(), name


def test_every_public_function_of_the_package_has_a_docstring():
    """Not only the API's face: every function and method without a leading underscore, in every module."""
    import ast
    missing = []
    for file in sorted((REPO / "energyopt").rglob("*.py")):
        def visit(node, prefix):
            for n in ast.iter_child_nodes(node):
                if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and not n.name.startswith("_"):
                    if not ast.get_docstring(n):
                        missing.append(f"{file.relative_to(REPO)}:{n.lineno} {prefix}{n.name}")
                elif isinstance(n, ast.ClassDef) and not n.name.startswith("_"):
                    visit(n, f"{prefix}{n.name}.")
        visit(ast.parse(file.read_text()), "")
    assert not missing, missing
