"""``export_fmu(study, path)``: the study's drive twin as an FMI 2.0 or 3.0 co-simulation FMU with a native
binary for this platform (docs/fmu.md): the C of source.py compiled by the machine's C compiler, the
modelDescription.xml of interface.py, the C source beside the binary; written whole or not at all."""

from __future__ import annotations

import hashlib
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path

from ..errors import ArgumentError, InputError
from ..sim.lanes import compiler_flags as lanes_compiler_flags
from ..sim.setup import reference_for
from .interface import Variable, model_description, model_description_3, variables
from .source import c_source

#: the linker's part of the flags: a shared library exporting only the FMI calls
FLAGS = ["-shared", "-fPIC", "-fvisibility=hidden"]


def compiler_flags(portable: bool) -> list[str]:
    """The flags of energyopt's own compiled step (sim/lanes.py: the same IEEE operations, no contraction into
    fused multiply-adds, no errno; AVX2 where this processor has it, which makes the step about 1.5 times
    faster); ``portable``: no instructions beyond the platform's baseline (an FMU for another machine)."""
    flags = [*FLAGS, *lanes_compiler_flags()]
    return [f for f in flags if not (portable and f.startswith("-m"))]


@dataclass(frozen=True)
class ExportedFmu:
    """An exported FMU: its file, model identifier, GUID, FMI version and variables."""

    path: Path
    model_identifier: str
    guid: str
    fmi_version: str
    variables: tuple[Variable, ...]


def platform_folder(fmi: int) -> str:
    """The name of this platform's binaries folder: FMI 2.0's (linux64, darwin64, win64) or FMI 3.0's platform
    tuple (x86_64-linux, aarch64-darwin, ...)."""
    system = platform.system()
    if fmi == 2:
        bits = "64" if sys.maxsize > 2 ** 32 else "32"
        return {"Linux": "linux", "Darwin": "darwin", "Windows": "win"}.get(system, system.lower()) + bits
    machine = {"amd64": "x86_64", "arm64": "aarch64"}.get(platform.machine().lower(), platform.machine().lower())
    return f"{machine}-{ {'Linux': 'linux', 'Darwin': 'darwin', 'Windows': 'windows'}.get(system, system.lower())}"


def model_identifier(study) -> str:
    """A C identifier from the study's name (the binary's name and the FMI functions' owner)."""
    return "energyopt_" + re.sub(r"[^A-Za-z0-9_]", "_", study.name)[:60]


def _compiler() -> str:
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return name
    raise InputError("export-fmu", "", "no C compiler found (cc, gcc or clang; or $CC); allowed: a machine with one "
                     "(the FMU's binary is compiled here)")


def start_time_of(study) -> float:
    """When the drives begin to follow the setpoints: the study's first move's start (its start delay when it
    has none)."""
    starts = reference_for(study).move_starts_s
    return float(starts[0]) if starts else float(study.simulation.start_delay_s)


def export_fmu(study, path: str | os.PathLike, fmi_version: str = "2", portable: bool = False) -> ExportedFmu:
    """Write ``study``'s FMU to ``path`` (module docstring); ``fmi_version``: "2" (FMI 2.0) or "3" (FMI 3.0);
    ``portable``: a binary for any processor of this platform (compiler_flags)."""
    versions = {"2": 2, "2.0": 2, "3": 3, "3.0": 3}
    if str(fmi_version) not in versions:
        raise ArgumentError("fmi_version", f"is {fmi_version!r}; allowed: 2 or 3 (FMI 2.0, FMI 3.0)")
    fmi = versions[str(fmi_version)]
    path = Path(path)
    if path.suffix != ".fmu":
        raise ArgumentError("path", f"is {str(path)!r}; allowed: a file name ending in .fmu")
    identifier = model_identifier(study)
    start = start_time_of(study)
    items = variables(study, start)
    draft = c_source(study, items, "{00000000-0000-0000-0000-000000000000}", start, fmi)
    guid = "{" + str(uuid.UUID(hashlib.sha256(draft.encode()).hexdigest()[:32])) + "}"
    source = c_source(study, items, guid, start, fmi)
    stop = reference_for(study).duration_s
    description = (model_description if fmi == 2 else model_description_3)(study, identifier, guid, items, stop)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        binary = root / "binaries" / platform_folder(fmi) / (identifier + (".dll" if os.name == "nt" else
                                                                        ".dylib" if sys.platform == "darwin" else ".so"))
        binary.parent.mkdir(parents=True)
        (root / "sources").mkdir()
        (root / "sources" / f"{identifier}.c").write_text(source)
        (root / "modelDescription.xml").write_text(description)
        done = subprocess.run([_compiler(), *compiler_flags(portable), "-o", str(binary), str(root / "sources" / f"{identifier}.c"), "-lm"],
                              capture_output=True, text=True)
        if done.returncode != 0:
            raise InputError("export-fmu", "", f"the C compiler failed on the FMU's source: {done.stderr[-600:]}")
        partial = path.with_name(path.name + ".part")
        path.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as fmu:
            for file in sorted(root.rglob("*")):
                if file.is_file():
                    fmu.write(file, file.relative_to(root).as_posix())
        os.replace(partial, path)
    return ExportedFmu(path, identifier, guid, f"{fmi}.0", tuple(items))
