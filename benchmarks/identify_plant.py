"""The table of docs/identify.md, "Plant logs": energyopt identify on logs written as a plant's logger writes
them, one realism at a time and all together, judged in closed loop on a held-out slower motion.

The machine: the reference study with Coulomb friction x 1.5, viscous x 0.7 and a 4.5 kg payload (5 kg in the
study); the held-out motion: 1 rad/s, 3 rad/s^2, 30 rad/s^3 (the study: 2, 8, 80). Fitted (friction, payload)
on three cycles of the study's own motion, and on a designed excitation (--design-excitation, seed 1, a smaller
search). Printed per realism and axis: the calibrated study's energy error on the held-out motion in closed
loop, against the machine's, and the uncalibrated study's; the guard's verdict; the current offsets found.

    python benchmarks/identify_plant.py            (about 2 minutes)
"""

from __future__ import annotations

import csv
import math
import sys
import tempfile
from pathlib import Path

import numpy as np
import tomli_w

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import energyopt  # noqa: E402
from energyopt.identify import calibrated_document, identify  # noqa: E402
from energyopt.identify.excitation import design_excitation  # noqa: E402
from energyopt.identify.logs import read_column_map, read_log  # noqa: E402
from energyopt.study import extended, portable_document, study_from_document  # noqa: E402

STUDY = ROOT / "studies" / "pick_and_place" / "study.toml"
SLOW = {f"axes.{a}.{k}": v for a in ("A2", "A3") for k, v in
        (("max_velocity_rad_s", 1.0), ("max_acceleration_rad_s2", 3.0), ("max_jerk_rad_s3", 30.0))}
RATED_A = 3.0 / 0.7939
REALISMS = {"simulator values, 2 ms": {}, "rows every 4 ms": {"every": 4}, "positions quantised, 2^20 a turn":
            {"counts": 2 ** 20}, "current noise 0.02 A": {"noise": 0.02}, "reported velocity noise 0.002 rad/s":
            {"vnoise": 0.002}, "current offset 0.4 % of rated": {"offset": 0.004 * RATED_A},
            "rows every 8 ms": {"every": 8}, "current noise 0.05 A": {"noise": 0.05},
            "reported velocity noise 0.002 rad/s, used (--columns)": {"vnoise": 0.002, "use_velocity": True},
            "all together": {"every": 4, "counts": 2 ** 20, "noise": 0.02, "vnoise": 0.002, "offset": 0.004 * RATED_A}}


def machine_overrides(study) -> dict:
    out = {"robot.payload.mass_kg": 4.5}
    for a in study.axes:
        for table, data in (("motor_overrides", a.drivetrain.motor), ("gearbox_overrides", a.drivetrain.gearbox)):
            out[f"axes.{a.name}.{table}.coulomb_friction_nm"] = 1.5 * data.coulomb_friction_nm
            out[f"axes.{a.name}.{table}.viscous_friction_nm_s_per_rad"] = 0.7 * data.viscous_friction_nm_s_per_rad
    return out


def write(path, r, every=2, counts=None, noise=0.0, vnoise=0.0, offset=0.0, seed=1, use_velocity=False):
    rng = np.random.default_rng(seed)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s"] + [f"{a}.{f}" for a in r.axis_names for f in ("position_rad", "velocity_rad_s",
                                                                            "current_a")])
        for k in range(0, len(r.time_s), every):
            row = [r.time_s[k]]
            for j in range(len(r.axis_names)):
                q = r.position[k, j] if not counts else round(r.position[k, j] / (2 * math.pi) * counts) \
                    * 2 * math.pi / counts
                row += [q, r.velocity[k, j] + vnoise * rng.standard_normal(),
                        r.current_a[k, j] + noise * rng.standard_normal() + offset]
            w.writerow(row)
    return path


def velocity_map(folder: Path, study):
    """A column map that names the log's velocity: identify then uses it (docs/identify.md)."""
    path = folder / "columns.toml"
    path.write_text("[columns]\n" + "".join(f'"{a}.velocity_rad_s" = {{ column = "{a}.velocity_rad_s" }}\n'
                                           for a in study.axis_names))
    return read_column_map(path)


def energies(study) -> dict:
    return {a: v["energy_j"] for a, v in energyopt.simulate(study).summary()["axes"].items()}


def with_moves(study, moves):
    return study_from_document(extended(portable_document(study), {"moves": moves}), study.path)


def main() -> None:
    study = energyopt.load_study(STUDY)
    machine = energyopt.load_study(STUDY, machine_overrides(study))
    truth = energies(energyopt.load_study(STUDY, {**machine_overrides(study), **SLOW}))
    plain = energies(energyopt.load_study(STUDY, SLOW))
    held_run = energyopt.simulate(energyopt.load_study(STUDY, {**machine_overrides(study), **SLOW}))
    excitation = design_excitation(study, ("friction", "payload"), seed=1, candidates=100, rounds=100)
    fits = {"the study's own motion, 3 cycles": energyopt.simulate(
                with_moves(machine, list(portable_document(machine)["moves"]) * 3)),
            "a designed excitation": energyopt.simulate(with_moves(machine, excitation.document["moves"]))}
    print("uncalibrated study on the held-out motion: " + ", ".join(
        f"{a} {100 * (plain[a] - truth[a]) / truth[a]:+.2f} %" for a in truth))
    with tempfile.TemporaryDirectory() as tmp:
        for fit_name, fit_run in fits.items():
            print(f"\nfitted on {fit_name}:")
            for name, kw in REALISMS.items():
                columns = velocity_map(Path(tmp), study) if kw.get("use_velocity") else None
                f = read_log(write(Path(tmp) / "fit.csv", fit_run, seed=1, **kw), study, columns)
                h = read_log(write(Path(tmp) / "held.csv", held_run, seed=2, **kw), study, columns)
                ident = identify(study, [f], [h], ("friction", "payload"))
                path = Path(tmp) / "calibrated.toml"
                path.write_text(tomli_w.dumps(calibrated_document(ident, force=True)))
                cal = energies(energyopt.load_study(path, SLOW))
                cells = ", ".join(f"{a} {100 * (cal[a] - truth[a]) / truth[a]:+.2f} %" for a in truth)
                offsets = ", ".join(f"{x:+.4f} ± {e:.4f} A" for x, e in zip(ident.fit.current_offset_a,
                                                                           ident.fit.current_offset_std_a))
                print(f"  {name:54s} {cells}   guard {'WORSE' if ident.guard.worse else 'ok':5s} offsets {offsets}",
                      flush=True)


if __name__ == "__main__":
    main()
