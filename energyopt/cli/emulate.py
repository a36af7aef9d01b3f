"""``energyopt emulate STUDY``: play the machine: a study's frames (with deviations and noise) sent to a twin."""

from __future__ import annotations

import re
from pathlib import Path

from ..errors import InputError
from .common import udp_address


def add_parser(sub) -> None:
    """The ``emulate`` command's options."""
    emu = sub.add_parser("emulate", help="play the machine: send a study's frames to a twin (docs/online.md)")
    emu.add_argument("study", help="study TOML file")
    emu.add_argument("--send", required=True, metavar="udp://HOST:PORT", help="where to send the frames")
    emu.add_argument("--cycles", type=int, default=1, help="repetitions of the study's run (default 1)")
    emu.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a study field by its dotted path, e.g. --set axes.A2.max_velocity_rad_s=1.0 "
                          "(repeatable): the machine runs that study")
    emu.add_argument("--inject", action="append", default=[], metavar="SPEC",
                     help="a deviation from a time (repeatable): AXIS:friction=K@T, AXIS:resistance=K@T (AXIS * for "
                          "every axis), AXIS:encoder=stuck@T, payload=KG@T or JOINT:mass=KG@T (KG added to the link "
                          "the joint moves), e.g. A2:friction=1.3@6.0")
    emu.add_argument("--positioning", action="store_true",
                     help="send the study's moves as positioning commands (mode 1) instead of CSP setpoints")
    emu.add_argument("--noise", type=float, default=0.0, metavar="A", help="current measurement noise [A rms]")
    emu.add_argument("--realtime", action="store_true", help="one frame per bus cycle of wall time")
    emu.add_argument("--seed", type=int, default=0, help="seed of the noise")
    emu.add_argument("--replay-file", default=None, metavar="FILE", help="also write the frames as a replay file")


def _injection(text: str, study) -> list[dict]:
    """One --inject SPEC as the emulator's deviations (``*`` as the axis: one for each axis)."""
    joints = list(study.mechanics.model.names)[1:]
    allowed = (f"allowed: AXIS:friction=K@T, AXIS:resistance=K@T (AXIS an axis of the study: "
               f"{', '.join(study.axis_names)}, or * for every axis), AXIS:encoder=stuck@T, payload=KG@T or "
               f"JOINT:mass=KG@T (KG added to the link JOINT moves: {', '.join(joints)}); K from 0 to 100, KG from "
               "-1000 to 1000, T from 0 to 1e6 s")
    number = r"([0-9]+(?:\.[0-9]*)?(?:[eE][+-]?[0-9]+)?)"
    axis = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_-]*|\*):(friction|resistance)=" + number + "@" + number, text)
    stuck = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_-]*):encoder=stuck@" + number, text)
    payload = re.fullmatch(r"payload=" + number + "@" + number, text)
    link = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_./-]*):mass=([+-]?" + number[1:] + "@" + number, text)
    out = []
    if axis and (axis.group(1) in study.axis_names or axis.group(1) == "*") and float(axis.group(3)) <= 100:
        names = study.axis_names if axis.group(1) == "*" else [axis.group(1)]
        out = [{"axis": name, axis.group(2): float(axis.group(3)), "from_s": float(axis.group(4))} for name in names]
    elif stuck and stuck.group(1) in study.axis_names:
        out = [{"axis": stuck.group(1), "encoder": "stuck", "from_s": float(stuck.group(2))}]
    elif payload and float(payload.group(1)) <= 1e4:
        out = [{"payload_kg": float(payload.group(1)), "from_s": float(payload.group(2))}]
    elif link and link.group(1) in joints and abs(float(link.group(2))) <= 1e3:
        model = study.mechanics.model
        mass = model.inertias[model.getJointId(link.group(1))].mass
        if not mass + float(link.group(2)) > 0:
            raise InputError("--inject", "", f"is {text[:60]!r}: the link {link.group(1)} moves has {mass:.4g} kg; "
                             f"allowed: a change that leaves it a positive mass (more than {-mass:.4g} kg)")
        out = [{"joint": link.group(1), "link_mass_kg": float(link.group(2)), "from_s": float(link.group(3))}]
    if not out or not out[0]["from_s"] <= 1e6:
        raise InputError("--inject", "", f"is {text[:60]!r}; {allowed}")
    return out


def run(args) -> int:
    """``energyopt emulate``: play the machine: send a study's frames (with deviations and noise) to a twin."""
    from ..online import emulated_frames, replay_rows, send_udp, write_replay
    from ..study import load_study

    study = load_study(args.study, args.overrides)
    host, port = udp_address(args.send, "--send")
    if not 1 <= args.cycles <= 100_000:
        raise InputError("--cycles", "", f"is {args.cycles}; allowed: 1 to 100000")
    if not (args.noise >= 0 and args.noise < 1e3):
        raise InputError("--noise", "", f"is {args.noise}; allowed: 0 to 1000 A")
    inject = [spec for text in args.inject for spec in _injection(text, study)]
    frames = emulated_frames(study, inject=inject, noise_a=args.noise, seed=args.seed, cycles=args.cycles,
                             command="positioning" if args.positioning else "csp")
    if args.replay_file:
        write_replay(Path(args.replay_file), replay_rows(frames, study))
    send_udp(frames, host, port, study.simulation.bus_cycle_s if args.realtime else None)
    print(f"sent {len(frames)} frames to udp://{host}:{port}")
    return 0
