"""The online twin beside a machine (docs/online.md): the wire protocol, the twin, its residual baseline, the
emulated machine, UDP transports, replay files, the service loop and the OPC UA server."""

from .twin import *  # noqa: F401,F403  (the package's face: split into its rooms in the next commit)
from .twin import (CSP, MAX_EVENTS, POSITIONING, RESULT_AXIS, RESULT_HEADER, Frame, ParquetLog, Twin,  # noqa: F401
                   UdpPublisher, decode, emulated_frames, encode, listen_udp, read_replay, replay_rows, run_frames,
                   send_udp, write_replay)
