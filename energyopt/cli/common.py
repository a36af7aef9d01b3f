"""What the commands share: writing an output folder whole or not at all, and UDP addresses."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from ..errors import InputError


def write_atomically(out: Path, write) -> list[Path]:
    """Write into a temporary folder beside ``out`` and move the files in only when all succeeded."""
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent, prefix=f".{out.name}-") as tmp:
        files = write(Path(tmp))
        out.mkdir(parents=True, exist_ok=True)
        moved = []
        for f in files:
            target = out / f.name
            shutil.move(str(f), target)
            moved.append(target)
    return moved


def udp_address(text: str, option: str) -> tuple[str, int]:
    """HOST and PORT of ``udp://HOST:PORT`` given as ``option``; an error naming the option otherwise."""
    import re
    match = re.fullmatch(r"udp://([A-Za-z0-9.\-]+):(\d{1,5})", text or "")
    if not match or not 1 <= int(match.group(2)) <= 65535:
        raise InputError(option, "", f"is {str(text)[:60]!r}; allowed: udp://HOST:PORT, e.g. udp://127.0.0.1:15001")
    return match.group(1), int(match.group(2))
