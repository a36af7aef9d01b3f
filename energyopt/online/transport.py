"""The online twin's UDP transports: frames received from a machine (listen_udp) and sent by the emulator
(send_udp), and the twin's results sent back as result frames (UdpPublisher, docs/online.md)."""

from __future__ import annotations

import socket
import time

from .protocol import BAD_KINDS, RESULT_AXIS, RESULT_COUNTS, RESULT_HEADER, RESULT_MAGIC
from .twin import Twin, run_frames


def listen_udp(twin: Twin, host: str, port: int, *, idle_s: float | None = None, first_s: float | None = None,
               max_frames: int | None = None, on_row=None, ready=None) -> None:
    """Receive frames on host:port and give each row to ``on_row``: until stopped (a signal: the exception
    propagates to the caller, which keeps what it was given), or, for batch use, until no frame came for
    ``idle_s`` once the stream has begun (``first_s`` for the first frame), or ``max_frames``. A pause is not
    an end: without ``idle_s`` the twin waits, and the next frame's time gap is counted (Twin.advance).
    ``ready`` is called once the socket listens. Nothing is kept here: memory does not grow with the frames."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)
        sock.bind((host, port))
        sock.settimeout(first_s)
        if ready:
            ready()
        while max_frames is None or twin.counts["frames"] < max_frames:
            try:
                data, _ = sock.recvfrom(65536)
            except socket.timeout:
                break
            sock.settimeout(idle_s)
            for row in run_frames(twin, [data]):
                if on_row:
                    on_row(row)


def send_udp(frames: list[bytes], host: str, port: int, realtime_period_s: float | None = None) -> None:
    """Send ``frames`` to HOST:PORT over UDP, one per ``realtime_period_s`` of wall time when given."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        start = time.perf_counter()
        for k, data in enumerate(frames):
            sock.sendto(data, (host, port))
            if realtime_period_s:
                delay = start + (k + 1) * realtime_period_s - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            elif k % 64 == 63:
                time.sleep(0.001)        # let the receiver keep up on one machine (UDP drops what overflows)


class UdpPublisher:
    """The twin's results back over UDP, one result frame per frame (docs/online.md)."""

    def __init__(self, host: str, port: int, twin: Twin):
        self.address, self.twin = (host, port), twin
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def publish(self, row: dict) -> None:
        """Send one row of results as a result datagram (docs/online.md)."""
        t = self.twin
        parts = [RESULT_HEADER.pack(RESULT_MAGIC, row["sequence"], row["time_s"], t.n, 0)]
        for a in t.study.axis_names:
            parts.append(RESULT_AXIS.pack(row[f"{a}.current_a"], row[f"{a}.torque_nm"], row[f"{a}.dc_power_w"],
                                          row[f"{a}.energy_j"], row[f"{a}.residual_a"], row[f"{a}.score"],
                                          row[f"{a}.winding_temperature_c"], int(row[f"{a}.anomaly"])))
        parts.append(RESULT_COUNTS.pack(*(t.counts[k] for k in ("frames",) + BAD_KINDS)))
        self.sock.sendto(b"".join(parts), self.address)

    def close(self) -> None:
        """Close the publisher's socket."""
        self.sock.close()
