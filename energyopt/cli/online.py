"""``energyopt online STUDY``: the twin beside a machine's command stream (UDP or a replay file), its options
checked up front (OPC UA's secure mode included)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import InputError
from ..paths import safe_file_name
from .common import udp_address


def add_parser(sub) -> None:
    """The ``online`` command's options."""
    onl = sub.add_parser("online", help="run the twin beside a machine's command stream (docs/online.md)")
    onl.add_argument("study", help="study TOML file")
    source = onl.add_mutually_exclusive_group(required=True)
    source.add_argument("--listen", metavar="udp://HOST:PORT", help="receive frames on this UDP address")
    source.add_argument("--replay", metavar="FILE", help="a replay file (Parquet or CSV) instead of a live stream")
    onl.add_argument("--out", default=None, help="output folder (default: out/<study>_online)")
    onl.add_argument("--mode", choices=("tracking", "free"), default="tracking",
                     help="tracking: pull the twin toward the measured positions; free: commands only")
    onl.add_argument("--learn-frames", type=int, default=None,
                     help="normal frames the residual baseline learns on (default: two of the study's cycles)")
    onl.add_argument("--threshold", type=float, default=6.0, help="anomaly flag above this score")
    onl.add_argument("--opcua-certificate", default=None, metavar="FILE",
                     help="secure OPC UA: the server's certificate (DER or PEM); with --opcua-key and --opcua-users")
    onl.add_argument("--opcua-key", default=None, metavar="FILE", help="secure OPC UA: the server's private key (PEM)")
    onl.add_argument("--opcua-users", default=None, metavar="FILE",
                     help="secure OPC UA: who may connect (TOML [users], name = password hash; docs/online.md)")
    onl.add_argument("--idle", type=float, default=None, metavar="S",
                     help="for batch use: stop after this long without a frame [s] (default: run until stopped)")
    onl.add_argument("--quiet", action="store_true", help="no live status on stderr")
    onl.add_argument("--publish", default=None, metavar="udp://HOST:PORT", help="send a result frame per frame there")
    onl.add_argument("--opcua", default=None, metavar="opc.tcp://HOST:PORT/PATH",
                     help="serve the results as an OPC UA server (asyncua) at this endpoint")


def _check_online_options(args):
    """The online command's options, each against its range (exit 2 naming the option); the OPC UA server's
    secure mode (None: the plain mode, or no server)."""
    import math
    if args.learn_frames is not None and not 1 <= args.learn_frames <= 10_000_000:
        raise InputError("--learn-frames", "", f"is {args.learn_frames}; allowed: 1 to 10^7")
    if not (math.isfinite(args.threshold) and 0 < args.threshold <= 1e6):
        raise InputError("--threshold", "", f"is {args.threshold}; allowed: a score above 0 and at most 10^6")
    if args.idle is not None and not (math.isfinite(args.idle) and 0 < args.idle <= 1e6):
        raise InputError("--idle", "", f"is {args.idle}; allowed: a time above 0 and at most 10^6 s (or leave it "
                         "out: the twin then runs until it is stopped)")
    if args.opcua is not None:
        _opcua_address(args.opcua)
        import importlib.util
        if importlib.util.find_spec("asyncua") is None:
            raise InputError("--opcua", "", "needs asyncua: pip install 'energyopt[online]'")
        return _opcua_security(args)
    if args.opcua_certificate or args.opcua_key or args.opcua_users:
        raise InputError("--opcua-certificate" if args.opcua_certificate else "--opcua-key" if args.opcua_key
                         else "--opcua-users", "", "goes with --opcua opc.tcp://HOST:PORT")
    return None


def _opcua_security(args):
    """The OPC UA server's secure mode from the options (None: the plain mode), its files checked."""
    given = [bool(args.opcua_certificate), bool(args.opcua_key)]
    if not any(given) and not args.opcua_users:
        return None
    if not all(given):
        missing = "--opcua-key" if given[0] else "--opcua-certificate"
        raise InputError(missing, "", "missing; the secure mode needs the server's certificate and its private key")
    if not args.opcua_users:
        raise InputError("--opcua-users", "", "missing; a secure server takes no anonymous session: a users file "
                         "(docs/online.md) names who may connect")
    from ..online.opcua import OpcUaSecurity, read_users
    for option, path in (("--opcua-certificate", args.opcua_certificate), ("--opcua-key", args.opcua_key),
                         ("--opcua-users", args.opcua_users)):
        if not Path(path).is_file():
            raise InputError(option, str(path), "no such file")
    return OpcUaSecurity(Path(args.opcua_certificate), Path(args.opcua_key), read_users(Path(args.opcua_users)))


def _opcua_address(text: str) -> tuple[str, int, str]:
    """HOST, PORT and PATH of opc.tcp://HOST:PORT[/PATH], the host and the port explicit (no silent bind to every
    interface or to a random port)."""
    import re
    match = re.fullmatch(r"opc\.tcp://([A-Za-z0-9.\-]+|\[[0-9A-Fa-f:.]+\]):(\d{1,5})(/[A-Za-z0-9._~/\-]*)?", text or "")
    if not match or not 1 <= int(match.group(2)) <= 65535:
        raise InputError("--opcua", "", f"is {str(text)[:60]!r}; allowed: opc.tcp://HOST:PORT[/PATH] with the address "
                         "to bind (e.g. 127.0.0.1, or 0.0.0.0 for every interface, said explicitly) and a port 1-65535")
    return match.group(1), int(match.group(2)), match.group(3) or ""


def run(args) -> int:
    """``energyopt online``: the twin beside a machine's command stream (UDP or a replay file), its log and figures."""
    from ..online import Twin, read_replay
    from ..online.service import serve
    from ..study import load_study

    security = _check_online_options(args)
    study = load_study(args.study)
    address = udp_address(args.listen, "--listen") if args.listen else None
    frames = read_replay(args.replay, study) if args.replay else None
    out = Path(args.out) if args.out else Path("out") / f"{safe_file_name(study.name)}_online"
    twin = Twin(study, mode=args.mode, learn_frames=args.learn_frames, threshold=args.threshold)
    publishers = []
    if args.publish:
        from ..online import UdpPublisher
        publishers.append(UdpPublisher(*udp_address(args.publish, "--publish"), twin))
    if args.opcua:
        from ..online.opcua import OpcUaPublisher
        publishers.append(OpcUaPublisher(args.opcua, twin, security))
    if frames is None:
        print(f"listening on udp://{address[0]}:{address[1]} "
              f"({'until stopped' if args.idle is None else f'until {args.idle:g} s without a frame'}) ...",
              file=sys.stderr)
    quiet = args.quiet
    summary = serve(twin, out, frames=frames, address=address, idle_s=args.idle, publishers=publishers,
                    tell=None if quiet else lambda text: print(text, file=sys.stderr),
                    progress=None if quiet or not sys.stderr.isatty() else
                    lambda n, t: print(f"\r{n} frames, t = {t:.2f} s", end="", file=sys.stderr))
    from ..report.text import online_lines
    for line in online_lines(summary, out):
        print(line)
    return 0
