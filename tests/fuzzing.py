"""energyopt's own input fuzzer: seeded, structure-aware mutations of studies, data files, URDFs, ``--set``
values and command-line options, each run through the real CLI and held to the promise:

- exit 0: summary.json written, every number in it finite, each axis' energy books closed
  (net = mechanical + losses to 1e-6), each DC link's books closed (residual <= 1e-6 of the energy it moved);
- exit 2: exactly one ``energyopt: error:`` line on stderr, last, starting with the file (or ``--set`` /
  the option) it blames, no traceback, nothing written;
- anything else is a defect: another exit status, a traceback, an exception escaping ``main``, an
  out-of-memory error (memory is limited with RLIMIT_AS), a case running past its time limit.

Usage (the default test run uses a short campaign; docs/validation.md describes a deep one)::

    python tests/fuzzing.py --cases 2000 --seed 7 --report fuzz.json     # a campaign
    python tests/fuzzing.py --seed 7 --case 1234 --keep DIR               # replay one case, keep its files

Every case is generated from ``random.Random(f"{seed}:{index}")`` alone, so any case of any campaign can
be replayed by its number. The run is in-process (one interpreter for all cases, casadi's virtual machine
instead of compiled C so that a mutated robot costs no compiler run).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import json
import math
import os
import random
import resource
import shutil
import signal
import sys
import tempfile
import time
import tomllib
import traceback
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent
#: address-space limit of the fuzzing process [bytes]: the interpreter with its libraries maps ~0.7 GB,
#: one run may take RUN_LIMIT_MB of time series (energyopt's documented limit, lowered for the campaign
#: so that a mutated dwell of minutes costs seconds in casadi's interpreter, not minutes)
MEMORY_LIMIT_BYTES = 4 * 1024 ** 3
RUN_LIMIT_MB = "256"
#: wall-time limit of one case [s]
CASE_SECONDS = 120

# --------------------------------------------------------------------------- the seed corpus
PENDULUM_STUDY = {
    "study": {"name": "pendulum_fuzz"},
    "robot": {"model": "robot/robot.urdf"},
    "axes": {"P": {"joint": "hinge", "motor": "motor.toml", "drive": "drive.toml", "initial_position_rad": 0.0,
                   "max_velocity_rad_s": 2.0, "max_acceleration_rad_s2": 8.0, "max_jerk_rad_s3": 80.0}},
    "simulation": {"start_delay_s": 0.02},
    "bus": {"supply": "supply.toml", "chopper": "chopper.toml"},
    "moves": [{"targets_rad": {"P": 0.5}, "dwell_s": 0.1}, {"targets_rad": {"P": 0.0}, "dwell_s": 0.05}],
}


def _seed_files(kind: str, folder: Path) -> Path:
    """Write one seed case (study + every data file it uses, all local) into ``folder``; returns the study."""
    robots = REPO / "robots"
    if kind in ("pendulum", "pendulum_csp"):
        shutil.copytree(robots / "pendulum", folder / "robot")
        # geometry the dynamics ignore but urdfdom parses: mutations of it must be caught too
        urdf = folder / "robot" / "robot.urdf"
        urdf.write_text(urdf.read_text().replace('<link name="tip"/>', (
            '<link name="tip"><visual><origin xyz="0 0 0.25" rpy="0 0 0"/><geometry><cylinder radius="0.01" '
            'length="0.5"/></geometry><material name="steel"><color rgba="0.7 0.7 0.7 1"/></material></visual>'
            '<collision><geometry><sphere radius="0.05"/></geometry></collision></link>')))
        document = copy.deepcopy(PENDULUM_STUDY)
        if kind == "pendulum_csp":        # move 0 as a setpoint stream (CSP): a cosine ramp 0 -> 0.5 rad
            t = np.arange(0, 0.6 + 1e-9, 0.002)
            ramp = 0.25 * (1.0 - np.cos(np.pi * t / 0.6))
            (folder / "stream.csv").write_text("time_s,P\n" + "".join(f"{float(a)!r},{float(b)!r}\n"
                                                                     for a, b in zip(t, ramp)))
            document["moves"][0] = {"setpoints": "stream.csv", "interpolation": "cubic", "dwell_s": 0.1}
    elif kind == "cell":                  # a two-axis cell: two sequences, one waits for the other
        shutil.copytree(robots / "planar_2link", folder / "robot")
        axis = {"motor": "motor.toml", "drive": "drive.toml", "max_velocity_rad_s": 2.0,
                "max_acceleration_rad_s2": 8.0, "max_jerk_rad_s3": 80.0}
        document = {"study": {"name": "cell_fuzz"}, "robot": {"model": "robot/robot.urdf"},
                    "axes": {"S": {**axis, "joint": "shoulder", "initial_position_rad": 0.0},
                             "E": {**axis, "joint": "elbow", "initial_position_rad": 0.0}},
                    "simulation": {"start_delay_s": 0.02, "cycle_time_s": 2.0},
                    "bus": {"axes": ["S", "E"], "supply": "supply.toml", "chopper": "chopper.toml"},
                    "sequences": {
                        "arm": {"axes": ["S"], "offset_s": 0.0, "moves": [
                            {"name": "out", "targets_rad": {"S": 0.4}, "dwell_s": 0.1},
                            {"name": "back", "targets_rad": {"S": 0.0}, "dwell_s": 0.05}]},
                        "hand": {"axes": ["E"], "offset_s": 0.1, "moves": [
                            {"name": "open", "targets_rad": {"E": 0.3}, "after": "arm.out", "after_delay_s": 0.02},
                            {"name": "close", "targets_rad": {"E": 0.0}, "dwell_s": 0.05}]}}}
    else:
        with (REPO / "studies" / "pick_and_place" / "study.toml").open("rb") as fh:
            document = tomllib.load(fh)
        shutil.copytree(robots / "kr10_r1100_2", folder / "robot")
        document["robot"]["model"] = "robot/robot.urdf"
        for axis in document["axes"].values():
            axis["motor"], axis["drive"] = "motor.toml", "drive.toml"
        document["bus"]["supply"] = "supply.toml"
        document["bus"]["chopper"] = "chopper.toml"
        if kind == "kr10_path":           # move 0 as a time-optimal path move through three waypoints
            document["moves"][0] = {"path": {"axes": ["A2", "A3"], "waypoints_rad": [
                [-0.8727, 1.7453], [-1.2, 1.85], [-1.3963, 1.8326]]}, "timing": "time-optimal", "dwell_s": 0.4}
    shutil.copy(robots / "drives" / "msk050b_0600.toml", folder / "motor.toml")
    shutil.copy(robots / "drives" / "compact_servo_400v.toml", folder / "drive.toml")
    shutil.copy(robots / "supplies" / "diode_rectifier_400v.toml", folder / "supply.toml")
    shutil.copy(robots / "supplies" / "brake_chopper_33ohm.toml", folder / "chopper.toml")
    import tomli_w
    path = folder / "study.toml"
    path.write_text(tomli_w.dumps(document))
    return path


#: a sweep case whose (mutated) file is accepted with more cases than this is checked as accepted, not run:
#: a valid sweep of thousands of cases is a long run, not a defect
SWEEP_RUN_CASES = 12
SWEEP_SEED = {"sweep": {"study": "study.toml", "design": "grid"},
              "parameters": [{"path": "moves.0.dwell_s", "values": [0.05, 0.1]},
                             {"path": "bus.extra_capacitance_f", "range": [0.0, 0.002], "count": 2}]}
SAMPLED_SWEEP = {"sweep": {"study": "study.toml", "design": "sobol", "samples": 4, "seed": 3},
                 "parameters": [{"path": "axes.P.max_velocity_rad_s", "range": [1.0, 2.0]}]}


def _sweep_case(study: Path, folder: Path, rng: random.Random, what: list[str]) -> tuple[list[str], str]:
    """A sweep file beside the study, mutated; run with one worker."""
    document = copy.deepcopy(rng.choice([SWEEP_SEED, SAMPLED_SWEEP]))
    if rng.random() < 0.8:
        what += _mutate_document(document, rng)
    path = folder / "sweep.toml"
    path.write_text(_toml_text(document))
    return ["sweep", str(path), "--workers", "1", "--quiet", "--no-report", "--out", str(folder / "out")], "; ".join(what)


def _replay_case(study: Path, folder: Path, rng: random.Random, what: list[str]) -> tuple[list[str], str]:
    """A replay file of the twin (written as `emulate --replay-file` writes it), mutated as a CSV or turned
    into a Parquet file that is broken, empty or short of columns."""
    import csv

    import energyopt
    from energyopt.online import emulated_frames, replay_rows
    loaded = energyopt.load_study(study)
    rows = replay_rows(emulated_frames(loaded, seed=rng.randrange(1000)), loaded)
    path = folder / "replay.csv"
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    if rng.random() < 0.75:
        what += _mutate_csv(path, rng)
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq
        parquet = folder / "replay.parquet"
        columns = {k: [r[k] for r in rows] for k in rows[0]}
        choice = rng.choice(["whole", "garbage", "empty", "no time", "truncated"])
        if choice == "garbage":
            parquet.write_bytes(bytes(rng.randrange(256) for _ in range(rng.choice([0, 4, 100, 5000]))))
        elif choice == "truncated":
            pq.write_table(pa.table(columns), parquet)
            parquet.write_bytes(parquet.read_bytes()[:rng.randrange(8, 400)])
        else:
            if choice == "empty":
                columns = {k: v[:0] for k, v in columns.items()}
            elif choice == "no time":
                columns.pop(next(iter(columns)))
            pq.write_table(pa.table(columns), parquet)
        path = parquet
        what.append(f"a Parquet replay file: {choice}")
    return ["online", str(study), "--replay", str(path), "--out", str(folder / "out")], "; ".join(what)


# --------------------------------------------------------------------------- hostile values
HUGE_INTEGER = int("9" * 401)


def _number_variants(x: float, rng: random.Random) -> list[Any]:
    scale = 10.0 ** rng.choice([-300, -30, -9, -6, -3, -1, 1, 3, 6, 9, 30, 300])
    return [x * scale, -x, 0, -0.0, x * rng.uniform(0.5, 2.0), math.nan, math.inf, -math.inf, HUGE_INTEGER,
            5e-324, 1.7e308, -1, 1e-9, 2 ** 63, True, "1.0", "abc", [], {}, [x, x]]


STRING_VARIANTS = ["", " ", "../x", "../../../../etc/passwd", "m" * 300, "nonexistent", "\u0661", "x\ny", "/dev/null",
                   "/", ".", "a/b.c", "robot", 1.0, True, [], {"value": 1.0}]


def _hostile(value: Any, rng: random.Random) -> Any:
    if isinstance(value, bool):
        return rng.choice([not value, 1, "true", None if False else 0, []])
    if isinstance(value, (int, float)):
        return rng.choice(_number_variants(float(value), rng))
    if isinstance(value, str):
        return rng.choice(STRING_VARIANTS)
    if isinstance(value, list):
        choice = rng.randrange(5)
        if choice == 0 or not value:
            return []
        if choice == 1:
            return value[:-1]
        if choice == 2:
            return value * rng.choice([2, 50, 3000])
        if choice == 3:
            return [_hostile(value[0], rng)] + value[1:]
        deep: Any = 1.0
        for _ in range(rng.choice([40, 1200])):
            deep = [deep]
        return deep
    if isinstance(value, dict):
        choice = rng.randrange(3)
        if choice == 0:
            return {}
        if choice == 1:
            return {**value, "unknown_field": 1.0}
        return rng.choice([1.0, "table", [value]])
    return None


def _describe(value: Any) -> str:
    """A short description of a (possibly deeply nested) value, without recursing into it."""
    if isinstance(value, list):
        return f"[list of {len(value)}]"
    if isinstance(value, dict):
        return f"{{table of {len(value)}}}"
    return repr(value)[:40]


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path (tuple of keys / indices) into a TOML document, at most 12 levels deep (a mutation may
    already have nested a value a thousand levels)."""
    out = [prefix] if prefix else []
    if len(prefix) >= 12:
        return out
    if isinstance(node, dict):
        for key, child in node.items():
            out += _paths(child, prefix + (key,))
    elif isinstance(node, list):
        for k, child in enumerate(node[:20]):
            out += _paths(child, prefix + (k,))
    return out


def _get(node: Any, path: tuple) -> Any:
    for part in path:
        node = node[part]
    return node


def _mutate_document(document: dict, rng: random.Random) -> list[str]:
    """Mutate a TOML document in place at 1-3 places; returns what was done."""
    done = []
    for _ in range(rng.choice([1, 1, 2, 3])):
        paths = _paths(document)
        if not paths:
            break
        numeric = [p for p in paths if isinstance(_get(document, p), (int, float))
                   and not isinstance(_get(document, p), bool) and abs(_get(document, p)) < 1e300]
        if numeric and rng.random() < 0.5:
            # a plausible-looking value: the original scaled by a power of ten or at a boundary; these pass
            # the format checks and reach the physics
            path = rng.choice(numeric)
            old = float(_get(document, path))
            new = rng.choice([old * 10.0 ** rng.choice([-3, -2, -1, 1, 2, 3]), -old, 0.0, old * rng.uniform(0.3, 3.0)])
            _get(document, path[:-1])[path[-1]] = new
            done.append(f"scale {'.'.join(map(str, path))}: {old!r} -> {new!r}")
            continue
        path = rng.choice(paths)
        parent = _get(document, path[:-1])
        action = rng.random()
        if action < 0.1 and isinstance(parent, dict):
            del parent[path[-1]]
            done.append(f"delete {'.'.join(map(str, path))}")
        elif action < 0.15 and isinstance(parent, dict):
            parent[rng.choice(["extra", "stepsize", "Dwell_s", "\u00e9t\u00e9"])] = 1.0
            done.append(f"add a key beside {'.'.join(map(str, path))}")
        else:
            new = _hostile(_get(document, path), rng)
            if new is None:
                continue
            parent[path[-1]] = new
            done.append(f"set {'.'.join(map(str, path))} = {_describe(new)}")
    return done


def _toml_text(document: dict) -> str:
    """TOML text of a mutated document; values tomli_w cannot write (nan in some versions, deep lists) are
    written by hand where needed, else the document is written as far as it goes."""
    import tomli_w
    try:
        return tomli_w.dumps(document)
    except (TypeError, ValueError, RecursionError):
        return "# unwritable mutation\n" + "x = " + "[" * 2000 + "]" * 2000 + "\n"


def _mutate_urdf(path: Path, rng: random.Random) -> list[str]:
    tree = ET.parse(path)
    root = tree.getroot()
    elements = [e for e in root.iter() if e.attrib]
    done = []
    for _ in range(rng.choice([1, 1, 2])):
        element = rng.choice(elements)
        action = rng.random()
        if action < 0.1:
            for parent in root.iter():
                if element in list(parent):
                    parent.remove(element)
                    done.append(f"remove <{element.tag}>")
                    break
            continue
        attribute = rng.choice(sorted(element.attrib))
        old = element.attrib[attribute]
        parts = old.split()
        try:
            numbers = [float(p) for p in parts]
        except ValueError:
            numbers = None
        if numbers and rng.random() < 0.7:
            k = rng.randrange(len(numbers))
            new_value = rng.choice(_number_variants(numbers[k], rng))
            parts[k] = new_value if isinstance(new_value, str) else (
                repr(new_value) if not isinstance(new_value, (list, dict, bool)) else "[1]")
            new = " ".join(str(p) for p in parts)
        else:
            new = rng.choice(["", "nan", "inf", "1_0", "0x10", "1e400", "-1", "0 0 0", "1 2", "\u0661", "abc", "world",
                              "continuous", "floating", "planar", "fixed", "prismatic", old + old])
        element.set(attribute, new)
        done.append(f"<{element.tag} {attribute}={old!r}> -> {new!r}")
    tree.write(path)
    return done


def _mutate_csv(path: Path, rng: random.Random) -> list[str]:
    """Mutate a setpoint CSV as text: a cell, a row, the header or the file's shape."""
    lines = path.read_text().splitlines()
    action = rng.randrange(7)
    if action == 0:                                            # one cell
        r = rng.randrange(1, len(lines))
        cells = lines[r].split(",")
        c = rng.randrange(len(cells))
        cells[c] = rng.choice(["nan", "inf", "", "abc", "1e400", "\u0661", "-5", "10", repr(float(cells[c] or 0) * 1e3),
                               cells[c] + "0"])
        lines[r] = ",".join(cells)
        done = f"cell ({r}, {c}) -> {cells[c]!r}"
    elif action == 1:
        del lines[rng.randrange(1, len(lines))]
        done = "a row deleted"
    elif action == 2:
        r = rng.randrange(1, len(lines))
        lines.insert(r, lines[r])
        done = "a row repeated"
    elif action == 3:
        lines[0] = rng.choice(["time,P", "time_s,Q", "time_s,P,P", "P,time_s", "time_s", ""])
        done = f"header -> {lines[0]!r}"
    elif action == 4:
        lines = lines[:rng.choice([0, 1, 2])]
        done = "truncated"
    elif action == 5:
        lines = [line + ",0.0" for line in lines]
        done = "a column added"
    else:
        lines = lines[:1] + lines[1:] * rng.choice([2, 300])
        done = "rows repeated many times"
    path.write_text("\n".join(lines) + "\n")
    return [done]


def _measured_file(folder: Path, rng: random.Random) -> Path:
    path = folder / "measured.parquet"
    choice = rng.randrange(4)
    if choice == 0:
        path.write_bytes(rng.randbytes(rng.choice([0, 10, 5000])))
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq
        columns = {"sample": [1.0, 1.0, 2.0, 2.0], "time": [0.0, 0.01, 0.0, 0.01]}
        if choice == 2:
            columns["robot_voltage"] = ["a", "b", "c", "d"]
        pq.write_table(pa.table(columns), path)
        if choice == 3:
            data = path.read_bytes()
            path.write_bytes(data[: len(data) // 2])
    return path


# --------------------------------------------------------------------------- one case
def make_case(seed: int, index: int, folder: Path) -> tuple[list[str], str]:
    """Write case ``index`` of campaign ``seed`` into ``folder``; returns (CLI arguments, description)."""
    rng = random.Random(f"{seed}:{index}")
    kind = rng.choices(["pendulum", "kr10", "pendulum_csp", "kr10_path", "cell"], weights=[3, 2, 1, 1, 1])[0]
    study = _seed_files(kind, folder)
    out = folder / "out"
    targets, weights = ["study", "data", "urdf", "set", "options", "measured"], [30, 20, 20, 20, 6, 4]
    if kind == "pendulum_csp":
        targets, weights = targets + ["stream"], weights + [40]
    if kind in ("pendulum", "pendulum_csp"):        # the twin's replay files and the sweep files, on a cheap study
        targets, weights = targets + ["replay", "sweep"], weights + [15, 15]
    target = rng.choices(targets, weights=weights)[0]
    what: list[str] = [f"seed study {kind}", f"mutate {target}"]
    args = ["simulate", str(study), "--no-plots", "--no-report"]
    if target == "replay":
        return _replay_case(study, folder, rng, what)
    if target == "sweep":
        return _sweep_case(study, folder, rng, what)
    if target in ("study", "data"):
        path = study if target == "study" else folder / rng.choice(["motor.toml", "drive.toml", "supply.toml",
                                                                      "chopper.toml", "robot/gearboxes.toml"])
        with path.open("rb") as fh:
            document = tomllib.load(fh)
        what += [path.name] + _mutate_document(document, rng)
        path.write_text(_toml_text(document))
    elif target == "urdf":
        what += _mutate_urdf(folder / "robot" / "robot.urdf", rng)
    elif target == "stream":
        what += _mutate_csv(folder / "stream.csv", rng)
    elif target == "set":
        with study.open("rb") as fh:
            document = tomllib.load(fh)
        for _ in range(rng.choice([1, 1, 2])):
            path = rng.choice(_paths(document))
            key = ".".join(str(p) for p in path)
            if rng.random() < 0.1:
                key = rng.choice([key + ".x", "no.such.field", key + "." * 3, ".".join(["k"] * 40), "moves.\u00b2.dwell_s",
                                  "moves.99.dwell_s", "=", ""])
            value = _hostile(_get(document, path), rng)
            try:
                literal = json.dumps(value)
            except (ValueError, RecursionError):
                literal = "[" * 2000 + "]" * 2000
            text = rng.choice([literal, str(value)[:5000] if not isinstance(value, list) else literal[:5000],
                               "[" * 50, "1\n2", '"unterminated'])
            args += ["--set", f"{key}={text}"]
            what.append(f"--set {key}={text[:40]!r}")
    elif target == "options":
        if rng.random() < 0.5:
            args = ["optimise", str(study), "--generations", "1", "--population", "1"]
            option = rng.choice(["--max-cycle-time", "--weight", "--seed", "--objective", "--generations", "--population"])
            value = rng.choice(["-1", "0", "nan", "inf", "1e9", "1e-9", "abc", "", "1" * 401, "weighted", "3"])
            args += [option, value]
            what.append(f"optimise {option} {value}")
        else:
            args += rng.choice([["--set"], ["--set", "novalue"], ["--bogus"], ["--out"], ["--no-plots", "--no-plots"]])
            what.append(f"options {args[4:]}")
    else:
        args = ["validate", "--no-report", "--measured", str(_measured_file(folder, rng))]
        what.append("a measured file that is not a voraus-AD file")
    return args + ["--out", str(out)], "; ".join(what)


def _walk_numbers(node: Any):
    if isinstance(node, dict):
        for v in node.values():
            yield from _walk_numbers(v)
    elif isinstance(node, list):
        for v in node:
            yield from _walk_numbers(v)
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        yield float(node)


#: what energyopt itself prints on stderr besides an error: progress lines
PROGRESS_PREFIXES = ("simulating ", "optimising ", "  generation", "  pareto", "validating: ")
AXIS_TERMS = ("mechanical_energy_j", "copper_loss_j", "iron_loss_j", "friction_loss_j", "gear_loss_j",
              "inverter_loss_j", "magnetic_energy_change_j")


def check_outcome(args: list[str], status: int | None, stdout: str, stderr: str, crash: str | None,
                  folder: Path) -> tuple[str, str]:
    """('ok' | 'rejected' | 'defect', detail) for one case."""
    out = folder / "out"
    if crash:
        return "defect", crash
    if "Traceback" in stderr:
        return "defect", "traceback on stderr: " + stderr[-600:]
    if status == 0:
        if args[0] == "validate":
            return "ok", "validated"
        if args[0] == "sweep":
            return _sweep_outcome(out)
        if args[0] == "online":
            return _online_outcome(out)
        summary_path = out / ("summary.json" if args[0] == "simulate" else "optimisation.json")
        if not summary_path.is_file():
            return "defect", "exit 0 without its result file"
        summary = json.loads(summary_path.read_text())
        if not all(math.isfinite(x) for x in _walk_numbers(summary)):
            return "defect", "exit 0 with a non-finite number in the result"
        if args[0] == "simulate":
            for name, axis in summary["axes"].items():
                terms = sum(axis[k] for k in AXIS_TERMS)
                scale = axis["consumed_energy_j"] + axis["recovered_energy_j"] + 1e-9
                if abs(axis["energy_j"] - terms) > 1e-6 * scale:
                    return "defect", f"axis {name}: net {axis['energy_j']} J but the terms add to {terms} J"
            buses = summary["buses"]
            for name, bus in buses.items():
                moved = bus["grid_import_energy_j"] + bus["grid_export_energy_j"] + bus["chopper_energy_j"] + 1e-9
                if abs(bus["books_residual_j"]) > 1e-6 * moved:
                    return "defect", f"bus {name}: books residual {bus['books_residual_j']} J of {moved} J moved"
        return "ok", "simulated"
    stray = [line for line in stderr.splitlines()
             if line.strip() and not line.startswith(("energyopt: error:", "usage:", "energyopt: ")) and
             not line.startswith(PROGRESS_PREFIXES) and not line.startswith(" " * 10)]
    if stray and not stderr.startswith("usage:"):
        return "defect", "stray output on stderr (a library printing past energyopt): " + stray[0][:300]
    if status == 2:
        errors = [line for line in stderr.splitlines() if line.startswith("energyopt: error:")]
        usage = stderr.startswith("usage:") or "\nusage:" in stderr   # argparse's own usage error, also status 2
        if usage and not errors:
            return "rejected", stderr.strip().splitlines()[-1][:200]
        if len(errors) != 1 or stderr.strip().splitlines()[-1] != errors[0]:
            return "defect", "exit 2 without exactly one final error line: " + stderr[-600:]
        message = errors[0][len("energyopt: error: "):]
        # a file (absolute paths: the case names its files so), --set or an option, or argparse's own
        # message, which names the option
        sources = ["/", "--", "cannot write the output", "argument ", "unrecognized arguments"]
        if not any(message.startswith(s) for s in sources):
            return "defect", "the message names no file, --set or option: " + message[:300]
        if "out of memory" in message:
            return "defect", "out of memory: " + message[:300]
        if out.exists() or any(p.name.startswith(".out-") for p in folder.iterdir()):
            return "defect", "exit 2 but something was written"
        return "rejected", message[:300]
    return "defect", f"exit status {status}: " + stderr[-600:]


def _sweep_outcome(out: Path) -> tuple[str, str]:
    """A sweep that ran: one row per case, each ok, fault or invalid with a message, the numbers finite."""
    import pyarrow.parquet as pq
    summary_path, results = out / "summary.json", out / "results.parquet"
    if not summary_path.is_file() or not results.is_file():
        return "defect", "sweep exit 0 without results.parquet and summary.json"
    rows = pq.read_table(results).to_pylist()
    summary = json.loads(summary_path.read_text())
    if len(rows) != summary["cases"] or [r["case"] for r in rows] != list(range(len(rows))):
        return "defect", f"{len(rows)} rows for {summary['cases']} cases"
    for row in rows:
        if row["status"] not in ("ok", "fault", "invalid") or (row["status"] == "invalid" and not row["message"]):
            return "defect", f"case {row['case']}: status {row['status']!r} with message {row.get('message')!r}"
        if row["status"] == "ok" and not all(math.isfinite(v) for k, v in row.items()
                                             if k.endswith("_j") and isinstance(v, float)):
            return "defect", f"case {row['case']}: an ok row with a non-finite energy"
    return "ok", f"swept {len(rows)} cases"


def _online_outcome(out: Path) -> tuple[str, str]:
    """A replay the twin took: online.json written, its numbers finite."""
    path = out / "online.json"
    if not path.is_file():
        return "defect", "online exit 0 without online.json"
    if not all(math.isfinite(x) for x in _walk_numbers(json.loads(path.read_text()))):
        return "defect", "online exit 0 with a non-finite number in online.json"
    return "ok", "replayed"


class _Timeout(Exception):
    pass


def run_case(seed: int, index: int, keep: Path | None = None) -> dict[str, Any]:
    from energyopt.cli import main

    folder = Path(tempfile.mkdtemp(prefix=f"fuzz{index}-")) if keep is None else keep
    folder.mkdir(parents=True, exist_ok=True)
    try:
        try:
            args, description = make_case(seed, index, folder)
        except Exception as exc:     # the fuzzer's own failure: reported as such, and the test fails on it
            return {"index": index, "description": "(case could not be made)", "args": [], "outcome": "harness",
                    "detail": "".join(traceback.format_exception(exc))[-800:], "seconds": 0.0}
        started = time.perf_counter()
        large = _large_sweep(args)
        if large:
            return {"index": index, "description": description, "args": [a[:200] for a in args], "outcome": "ok",
                    "detail": f"a sweep of {large} cases accepted (not run)", "seconds": 0.0}
        stdout, stderr = io.StringIO(), io.StringIO()
        crash, status = None, None

        def on_alarm(signum, frame):
            raise _Timeout()

        previous = signal.signal(signal.SIGALRM, on_alarm)
        signal.alarm(CASE_SECONDS)
        # what C/C++ libraries print goes to file descriptors 1 and 2, past sys.stdout/sys.stderr: capture those too
        native = [tempfile.TemporaryFile(), tempfile.TemporaryFile()]
        saved = [os.dup(1), os.dup(2)]
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(native[0].fileno(), 1)
        os.dup2(native[1].fileno(), 2)
        try:
            with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
                import warnings
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")      # a warning is not a message; it must not hide one
                    status = main(args)
        except _Timeout:
            crash = f"took longer than {CASE_SECONDS} s"
        except BaseException as exc:                     # anything escaping main is a defect
            crash = f"{type(exc).__name__} escaped main: " + "".join(traceback.format_exception(exc))[-800:]
        finally:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, previous)
            for fd, copy_ in zip((1, 2), saved):
                os.dup2(copy_, fd)
                os.close(copy_)
        printed = []
        for f in native:
            f.seek(0)
            printed.append(f.read().decode("utf-8", "replace"))
            f.close()
        outcome, detail = check_outcome(args, status, printed[0] + stdout.getvalue(), printed[1] + stderr.getvalue(),
                                        crash, folder)
        return {"index": index, "description": description, "args": [a[:200] for a in args], "outcome": outcome,
                "detail": detail, "seconds": round(time.perf_counter() - started, 3)}
    finally:
        if keep is None:
            shutil.rmtree(folder, ignore_errors=True)
        _trim_caches()


def _large_sweep(args: list[str]) -> int:
    """The number of cases of a sweep file energyopt accepts with more than SWEEP_RUN_CASES of them, else 0."""
    if args[0] != "sweep":
        return 0
    from energyopt.errors import InputError
    from energyopt.sweeps import read_sweep
    try:
        with warnings_ignored():
            cases = len(read_sweep(Path(args[1]))["cases"])
    except InputError:
        return 0
    return cases if cases > SWEEP_RUN_CASES else 0


@contextlib.contextmanager
def warnings_ignored():
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def _trim_caches() -> None:
    """Each mutated robot builds its own step; keep the in-process caches from growing without bound."""
    import importlib
    compile_ = importlib.import_module("energyopt.sim.compile")
    setup = importlib.import_module("energyopt.sim.setup")
    simulate = importlib.import_module("energyopt.sim.simulate")   # the module, not the function of that name
    lanes = importlib.import_module("energyopt.sim.lanes")
    if len(setup._STEP_CACHE) > 4:
        setup._STEP_CACHE.clear()
        simulate._RUNNERS.clear()
        compile_._LOADED.clear()
    if len(lanes._RUNNERS) > 4:
        lanes._RUNNERS.clear()


def _case_of(args: tuple[int, int]) -> dict[str, Any]:
    return run_case(*args)


def campaign(seed: int, cases: int, progress=None, jobs: int = 1) -> dict[str, Any]:
    """The campaign's cases in order; with ``jobs`` > 1 on that many forked processes (each case is seeded by
    the seed and its index alone, so the results are the same either way)."""
    results = []
    if jobs > 1:
        import multiprocessing
        with multiprocessing.get_context("fork").Pool(jobs) as pool:
            for result in pool.imap(_case_of, [(seed, index) for index in range(cases)], chunksize=8):
                results.append(result)
                if progress:
                    progress(result)
    else:
        for index in range(cases):
            results.append(run_case(seed, index))
            if progress:
                progress(results[-1])
    counts: dict[str, int] = {}
    for r in results:
        counts[r["outcome"]] = counts.get(r["outcome"], 0) + 1
    peak_kb = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
    return {"seed": seed, "cases": cases, "counts": counts, "peak_rss_mb": round(peak_kb / 1024, 1),
            "defects": [r for r in results if r["outcome"] in ("defect", "harness")], "results": results}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cases", type=int, default=200)
    parser.add_argument("--case", type=int, default=None, help="replay this one case")
    parser.add_argument("--keep", default=None, help="with --case: write the case's files here and keep them")
    parser.add_argument("--report", default=None, help="write the campaign as JSON to this file")
    parser.add_argument("--quiet", action="store_true")
    parser.add_argument("--jobs", type=int, default=1, help="run the cases on this many processes (same results)")
    args = parser.parse_args(argv)
    os.environ.setdefault("ENERGYOPT_NO_COMPILE", "1")
    os.environ.setdefault("ENERGYOPT_MAX_RUN_MB", RUN_LIMIT_MB)
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = MEMORY_LIMIT_BYTES if hard == resource.RLIM_INFINITY else min(MEMORY_LIMIT_BYTES, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    if args.case is not None:
        result = run_case(args.seed, args.case, Path(args.keep) if args.keep else None)
        print(json.dumps(result, indent=2))
        return 0 if result["outcome"] != "defect" else 1

    def progress(r):
        if not args.quiet:
            mark = {"ok": ".", "rejected": "r", "defect": "D", "harness": "H"}[r["outcome"]]
            print(mark, end="\n" if (r["index"] + 1) % 80 == 0 else "", file=sys.stderr, flush=True)

    report = campaign(args.seed, args.cases, progress, max(1, args.jobs))
    if not args.quiet:
        print(file=sys.stderr)
    summary = {k: v for k, v in report.items() if k != "results"}
    print(json.dumps(summary, indent=2))
    if args.report:
        Path(args.report).write_text(json.dumps(report, indent=2) + "\n")
    return 0 if not report["defects"] else 1


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    sys.exit(main())
