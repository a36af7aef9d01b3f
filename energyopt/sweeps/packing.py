"""A study packed to run on another machine: what a sweep sends to the workers of a Dask cluster.

A cluster's workers need not see the client's files at the client's paths (another host, another container,
a scheduler's scratch folder), and the client's files may change or go away while the sweep runs. So the
client packs the study once (:func:`pack`): its resolved document (``extends`` merged) with every data file it
names by a path — URDF or MJCF, gearboxes, motor, drive, supply, chopper files, setpoint streams — replaced by
``<hash>/<file name>``, and the content of those files by hash. Shipped data (``kr10_r1100_2``,
``msk050b_0600``, ``example-robot-data:…``) stays a name: every installation has it. A worker writes a packed
study into a temporary folder of its own, once per study (:func:`unpack`), and runs cases from there; the rows
name the client's files (:meth:`PackedStudy.messages_as_sent`), so they are the rows the local pool gives.

Not packed: files a robot description includes itself (MJCF ``<include>``; meshes, which the dynamics do not
read), and data files a sweep parameter names by a relative path (it is resolved on the worker).
"""

from __future__ import annotations

import atexit
import copy
import functools
import hashlib
import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..caches import remember


@dataclass(frozen=True)
class PackedStudy:
    """A study's resolved document with its data files by content (module docstring)."""

    #: the document, data-file references as ``<hash>/<file name>`` relative to the unpacked study
    document: dict[str, Any]
    #: file contents by hash
    files: dict[str, bytes]
    #: what a message should name instead of the unpacked paths: ``<hash>/<file name>`` -> the client's path,
    #: and ``study.toml`` -> the client's study file as the sweep names it
    originals: dict[str, str]

    @functools.cached_property
    def key(self) -> str:
        """The packed study's identity (its document and files)."""
        text = json.dumps(self.document, sort_keys=True, default=str) + "".join(sorted(self.files))
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def messages_as_sent(self, rows: list[dict], folder: Path) -> list[dict]:
        """``rows`` with the unpacked paths in their messages replaced by the client's."""
        folder = Path(folder)
        swaps = sorted(((str(folder / rel), original) for rel, original in self.originals.items()),
                       key=lambda pair: -len(pair[0]))
        out = []
        for row in rows:
            message = row.get("message")
            if message:
                for unpacked, original in swaps:
                    message = message.replace(unpacked, original)
                row = {**row, "message": message}
            out.append(row)
        return out


def pack(study_path: str | Path) -> PackedStudy:
    """Pack the study at ``study_path`` (loaded and checked here, on the client)."""
    from ..study import data_file_fields, load_study, portable_document

    study = load_study(study_path)
    document = portable_document(study)
    robot = document.get("robot", {})
    if "gearboxes" not in robot and any(table is robot and key == "model" for table, key, _, _ in
                                        data_file_fields(document)):
        beside = Path(robot["model"]).parent / "gearboxes.toml"     # the default, beside a URDF given by path
        if beside.is_file():
            robot["gearboxes"] = str(beside)
    files, originals = {}, {"study.toml": str(Path(study_path))}
    for table, key, _, _ in data_file_fields(document):
        path = Path(table[key])
        content = path.read_bytes()
        digest = hashlib.sha256(content).hexdigest()[:20]
        files[digest] = content
        table[key] = f"{digest}/{path.name}"
        originals[table[key]] = str(path)
    return PackedStudy(document, files, originals)


#: unpacked studies of this process by key: (folder, study file)
_UNPACKED: dict[str, Path] = {}


def unpack(packed: PackedStudy) -> Path:
    """The packed study written into this process's temporary folder (once per study); returns its study file."""
    if packed.key in _UNPACKED and _UNPACKED[packed.key].is_file():
        return _UNPACKED[packed.key]
    import tomli_w

    folder = Path(tempfile.mkdtemp(prefix="energyopt-packed-"))
    atexit.register(shutil.rmtree, folder, True)
    for table_key, original in packed.originals.items():
        if table_key == "study.toml":
            continue
        digest = table_key.split("/", 1)[0]
        target = folder / table_key
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(packed.files[digest])
    study = folder / "study.toml"
    study.write_text(tomli_w.dumps(copy.deepcopy(packed.document)))
    return remember(_UNPACKED, packed.key, study)
