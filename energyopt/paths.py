"""Where the shipped data files are, installed or in a source checkout."""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path


def _data_dir(package: str, folder: str, marker: str) -> Path:
    try:
        root = Path(str(resources.files(package)))
        if (root / marker).exists():
            return root
    except (ModuleNotFoundError, TypeError):
        pass
    return Path(__file__).resolve().parent.parent / folder


def robots_dir() -> Path:
    """The robots/ data folder (package ``energyopt.robots`` once installed)."""
    return _data_dir("energyopt.robots", "robots", "drives")


def studies_dir() -> Path:
    """The studies/ folder (package ``energyopt.studies`` once installed; study files only)."""
    return _data_dir("energyopt.studies", "studies", "pick_and_place")


def resolve(reference: str, kind: str, base: Path) -> Path:
    """Resolve a data-file reference from a study.

    A bare name (no ``/``, no suffix) is a shipped file: ``robots/<name>/robot.urdf`` for
    kind ``robot``, ``robots/drives/<name>.toml`` for ``motor`` and ``drive``,
    ``robots/supplies/<name>.toml`` for ``supply`` and ``chopper``. Anything else is a path,
    relative to the study file's folder.
    """
    if "/" not in reference and "\\" not in reference and "." not in reference:
        if kind == "robot":
            return robots_dir() / reference / "robot.urdf"
        folder = "supplies" if kind in ("supply", "chopper") else "drives"
        return robots_dir() / folder / f"{reference}.toml"
    path = Path(reference)
    return path if path.is_absolute() else (base / path)


def safe_file_name(name: str) -> str:
    """``name`` as one path component inside an output folder: no separators, no leading dot, <= 100 characters."""
    cleaned = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).lstrip("._-")[:100]
    return cleaned or "study"
