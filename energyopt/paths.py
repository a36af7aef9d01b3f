"""Where the shipped data files are, installed or in a source checkout."""

from __future__ import annotations

import functools
import re
from importlib import metadata, resources
from pathlib import Path

#: ``robot.model = "example-robot-data:<name>"`` names a robot description of that package
PUBLISHED_PREFIX = "example-robot-data:"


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


def is_shipped_name(reference: str) -> bool:
    """A bare name (no ``/``, ``\\`` or ``.``): a shipped data file, not a path."""
    return "/" not in reference and "\\" not in reference and "." not in reference


def resolve(reference: str, kind: str, base: Path) -> Path:
    """Resolve a data-file reference from a study.

    A bare name (no ``/``, no suffix) is a shipped file: ``robots/<name>/robot.urdf`` for
    kind ``robot``, ``robots/drives/<name>.toml`` for ``motor`` and ``drive``,
    ``robots/supplies/<name>.toml`` for ``supply`` and ``chopper``, ``robots/catalogues/<name>.toml`` for
    ``catalogue``. A robot ``example-robot-data:<name>`` is
    that package's file (:func:`published_robot`; LookupError if there is none). Anything else is a path,
    relative to the study file's folder.
    """
    if kind == "robot" and reference.startswith(PUBLISHED_PREFIX):
        return published_robot(reference)
    if is_shipped_name(reference):
        if kind == "robot":
            return robots_dir() / reference / "robot.urdf"
        folder = {"supply": "supplies", "chopper": "supplies", "catalogue": "catalogues"}.get(kind, "drives")
        return robots_dir() / folder / f"{reference}.toml"
    path = Path(reference)
    return path if path.is_absolute() else (base / path)


def safe_file_name(name: str) -> str:
    """``name`` as one path component inside an output folder: no separators, no leading dot, <= 100 characters."""
    cleaned = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).lstrip("._-")[:100]
    return cleaned or "study"


@functools.lru_cache(maxsize=1)
def published_robots() -> dict[str, Path]:
    """The robot descriptions of the installed ``example-robot-data`` package by name: each URDF by its file
    name without ``.urdf`` (``panda``, ``ur5_robot``), a name two folders share qualified by the folder
    (``anymal_b_simple_description/anymal``), and names ending in ``_robot`` also without it (``ur5``) where
    that is no other file's name. Empty when the package is not installed."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        return {}
    files = sorted(Path(str(dist.locate_file(f))) for f in (dist.files or []) if str(f).endswith(".urdf")
                   and "/robots/" in str(f).replace("\\", "/"))
    stems: dict[str, list[Path]] = {}
    for file in files:
        stems.setdefault(file.stem, []).append(file)
    names: dict[str, Path] = {}
    for stem, paths in stems.items():
        if len(paths) == 1:
            names[stem] = paths[0]
        else:
            for path in paths:
                folder = path.parts[path.parts.index("robots") + 1] if "robots" in path.parts else path.parent.name
                names[f"{folder}/{stem}"] = path
    for stem in list(stems):
        short = stem[: -len("_robot")] if stem.endswith("_robot") else None
        if short and short not in stems and stem in names:
            names[short] = names[stem]
    return dict(sorted(names.items()))


def published_robot(reference: str) -> Path:
    """The file of ``example-robot-data:<name>``; :class:`LookupError` with what to do when there is none."""
    name = reference[len(PUBLISHED_PREFIX):]
    robots = published_robots()
    if not robots:
        raise LookupError(f"{reference!r} names a robot of the example-robot-data package, which is not installed; "
                          "allowed: pip install example-robot-data (or energyopt[robots]), or a path to a URDF")
    if name not in robots:
        raise LookupError(f"{reference!r}: no robot {name!r} in example-robot-data; allowed: {', '.join(robots)}")
    return robots[name]
