"""The service loop of ``energyopt online`` (docs/online.md): the twin fed a machine's frames (a replay file, or
UDP until stopped or idle), each row logged (ParquetLog) and published, the first anomaly per axis noted; a stop
by a signal ends the loop normally, everything kept; online.json written at the end, under held signals."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable, Sequence

from ..stopping import Stopped, signals_held, stop_reason
from .replay import ParquetLog
from .transport import listen_udp
from .twin import Twin, run_frames


def serve(twin: Twin, out: Path, *, frames: list[bytes] | None = None, address: tuple[str, int] | None = None,
          idle_s: float | None = None, publishers: Sequence[Any] = (), tell: Callable[[str], None] | None = None,
          progress: Callable[[int, float], None] | None = None) -> dict[str, Any]:
    """Run the twin on ``frames`` (a replay), or on UDP at ``address`` until stopped (or ``idle_s`` without a
    frame); each row into ``out/log`` and to each publisher. ``tell`` hears the first anomaly of each axis,
    ``progress`` (frames, time [s]) every 500 frames. Returns online.json's content (also written to ``out``)."""
    log = ParquetLog(Path(out) / "log")
    flagged: dict[str, float] = {}
    axes = twin.study.axis_names

    def on_row(row: dict) -> None:
        log.add(row)
        for publisher in publishers:
            publisher.publish(row)
        for a in axes:
            if row[f"{a}.anomaly"] and a not in flagged:
                flagged[a] = row["time_s"]
                if tell:
                    tell(f"anomaly on {a} at {row['time_s']:.3f} s (score {row[f'{a}.score']:.1f})")
        if progress and twin.counts["frames"] % 500 == 0:
            progress(twin.counts["frames"], row["time_s"])

    stopped_by = None
    try:
        if frames is not None:
            for row in run_frames(twin, frames):
                on_row(row)
        else:
            assert address is not None, "frames or an address"
            listen_udp(twin, *address, idle_s=idle_s, on_row=on_row)
    except (KeyboardInterrupt, Stopped) as exc:        # a service's stop: keep everything, end normally
        stopped_by = stop_reason(exc)[0]
    with signals_held():
        twin.finish()
        log.flush()
        for publisher in publishers:
            publisher.close()
        summary = {"frames": twin.counts, "anomalies_first_s": flagged, "log_files": [str(p) for p in log.files],
                   "stopped_by": stopped_by,
                   "events": [{"after_s": t, "kind": kind, "count": c} for t, kind, c in twin.events]}
        (Path(out) / "online.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
