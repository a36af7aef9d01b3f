"""Shared helpers: small studies on the closed-form test machines, written to a temp folder.

The suite tests energyopt as installed (``pip install '.[test]'``: the wheel's files), not the source tree beside
it: the checkout's root is taken off the import path before energyopt is imported, so a module the wheel lacks
fails here as it would for a user. For development, ``pip install -e '.[test]'`` maps the installed package to
this tree on purpose (docs/api.md).
"""

from __future__ import annotations

import copy
import os
import subprocess
import sys
from pathlib import Path

import pytest
import tomli_w

REPO = Path(__file__).resolve().parent.parent
sys.path[:] = [p for p in sys.path if Path(p or os.curdir).resolve() != REPO]
try:
    import energyopt
except ModuleNotFoundError:       # pragma: no cover - a setup error, said once
    raise pytest.UsageError("energyopt is not installed in this interpreter: pip install '.[test]' (or -e for "
                            "development) first; the tests test the installed package") from None
REFERENCE_STUDY = REPO / "studies" / "pick_and_place" / "study.toml"

#: losses switched off, for closed-form checks
LOSSLESS_MOTOR = {"coulomb_friction_nm": 0.0, "viscous_friction_nm_s_per_rad": 0.0,
                  "iron_hysteresis_coefficient_nm": 0.0, "iron_eddy_coefficient_nm_s_per_rad": 0.0}
IDEAL_GEAR = {"efficiency_forward": 1.0, "efficiency_backward": 1.0}


def axis(joint: str, q0: float, **extra) -> dict:
    base = {"joint": joint, "motor": "msk050b_0600", "drive": "compact_servo_400v", "initial_position_rad": q0}
    base.update(extra)
    return base


def energy_balance_residual(study, result) -> float:
    """|mechanical work of the axes - change of kinetic + potential energy| / energy consumed: the rigid body's
    own energy balance over a run (pinocchio's energies of the study's mechanics)."""
    mech, s = study.mechanics, result.summary()
    q, v = result.position, result.velocity
    delta = (mech.kinetic_energy(q[-1], v[-1])[0] + mech.potential_energy(q[-1])[0]
             - mech.kinetic_energy(q[0], v[0])[0] - mech.potential_energy(q[0])[0])
    mechanical = sum(a["mechanical_energy_j"] for a in s["axes"].values())
    consumed = sum(a["consumed_energy_j"] for a in s["axes"].values())
    return abs(mechanical - delta) / consumed


def write_study(tmp_path: Path, document: dict, name: str = "study.toml") -> Path:
    path = Path(tmp_path) / name
    path.write_text(tomli_w.dumps(document))
    return path


def single_axis_document(robot: str, joint: str, q0: float, moves: list[dict], **axis_extra) -> dict:
    return {
        "study": {"name": f"{robot}_test"},
        "robot": {"model": robot},
        "axes": {"X": axis(joint, q0, **axis_extra)},
        "simulation": {"step_s": 0.001, "substeps": 8, "bus_cycle_s": 0.002, "start_delay_s": 0.05},
        "moves": moves,
    }


def pendulum_document(name: str = "pendulum_cli", dwells: tuple[float, float] = (0.2, 0.1)) -> dict:
    """A small two-move pendulum study (one axis P), for CLI and input tests."""
    return {
        "study": {"name": name},
        "robot": {"model": "pendulum"},
        "axes": {"P": axis("hinge", 0.0, max_velocity_rad_s=2.0, max_acceleration_rad_s2=8.0, max_jerk_rad_s3=80.0)},
        "simulation": {"start_delay_s": 0.02},
        "moves": [{"targets_rad": {"P": 0.5}, "dwell_s": dwells[0]}, {"targets_rad": {"P": 0.0}, "dwell_s": dwells[1]}],
    }


@pytest.fixture(scope="session", autouse=True)
def _cache_dir(tmp_path_factory):
    # compiled steps are cached per user; tests use a private cache unless one is set
    if "ENERGYOPT_CACHE_DIR" not in os.environ:
        os.environ["ENERGYOPT_CACHE_DIR"] = str(tmp_path_factory.mktemp("energyopt-cache"))
    yield


@pytest.fixture(scope="session")
def reference_result():
    study = energyopt.load_study(REFERENCE_STUDY)
    return study, energyopt.simulate(study)


def deep(document: dict) -> dict:
    return copy.deepcopy(document)


def with_default_sigint() -> None:
    """A subprocess's ``preexec_fn``: SIGINT at its default disposition, as a terminal starts a program. (A shell
    without job control starts its background jobs with SIGINT ignored, which energyopt rightly keeps; a test
    that sends SIGINT must not inherit that from how the test run was started.)"""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Wheel:
    """energyopt as a user gets it: built into a wheel from a copy of the checkout, installed into a fresh virtual
    environment, run from a folder outside the checkout."""

    def __init__(self, venv: Path, work: Path, wheel: Path):
        self.venv, self.work, self.wheel = venv, work, wheel
        self.python = venv / "bin" / "python"
        self.command = venv / "bin" / "energyopt"

    def run(self, args: list[str], timeout: float = 600, cwd: Path | None = None) -> "subprocess.CompletedProcess[str]":
        """``args`` in ``cwd`` (default: the work folder), both outside the checkout."""
        env = {**os.environ, "PYTHONPATH": ""}
        return subprocess.run(args, cwd=cwd or self.work, capture_output=True, text=True, timeout=timeout, env=env)


def _copy_of_checkout(target: Path) -> Path:
    import shutil
    ignore = shutil.ignore_patterns(".git", ".venv", "out", "build", "dist", "*.egg-info", "__pycache__",
                                    ".pytest_cache")
    shutil.copytree(REPO, target, ignore=ignore)
    return target


@pytest.fixture(scope="session")
def installed_wheel(tmp_path_factory) -> Wheel:
    """The wheel of this checkout in a fresh virtual environment. Its dependencies are the test environment's
    (a .pth file adds that site-packages after the venv's own, written after the wheel is installed so that pip
    sees no energyopt there): nothing is downloaded, and the venv's own energyopt is the wheel's."""
    import site
    root = tmp_path_factory.mktemp("wheel")
    source = _copy_of_checkout(root / "source")
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                            str(root / "dist"), str(source)], capture_output=True, text=True, timeout=600)
    assert built.returncode == 0, built.stderr[-3000:]
    wheel = next((root / "dist").glob("energyopt-*.whl"))
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=300)
    installed = subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install", "-q",
                                "--no-deps", "--no-index", str(wheel)], capture_output=True, text=True, timeout=600)
    assert installed.returncode == 0, installed.stderr[-3000:]
    purelib = subprocess.run([str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                             capture_output=True, text=True, check=True).stdout.strip()
    # addsitedir: the test environment's own .pth files count too (pinocchio's cmeel prefix is one)
    Path(purelib, "test-environment.pth").write_text("".join(f"import site; site.addsitedir({p!r})\n"
                                                             for p in site.getsitepackages()))
    work = root / "work"
    work.mkdir()
    return Wheel(venv, work, wheel)
