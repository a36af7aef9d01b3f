"""The online twin beside a machine (docs/online.md), one room a concern: the wire protocol (protocol), the twin
and its frame ordering (twin), its per-frame arithmetic (kernels), the residual baseline (baseline), the emulated
machine (emulator), UDP transports (transport), replay files and the twin's log (replay), the service loop of
``energyopt online`` (service) and its OPC UA server (opcua). This face only re-exports."""

from .baseline import ResidualBaseline, default_learn_frames
from .emulator import emulated_frames, injected
from .protocol import (AXIS, BAD_KINDS, BUS, CSP, HEADER, HOLD, MAGIC, POSITIONING, RESULT_AXIS, RESULT_COUNTS,
                       RESULT_HEADER, RESULT_MAGIC, SEQUENCE_MODULUS, Frame, FrameError, decode, encode, frame_size)
from .replay import COMMAND_COLUMNS, ParquetLog, read_replay, replay_rows, write_replay
from .transport import UdpPublisher, listen_udp, send_udp
from .twin import MAX_EVENTS, MAX_GAP_S, FrameSequencer, StepChain, Twin, run_frames

__all__ = ["ResidualBaseline", "default_learn_frames", "emulated_frames", "injected", "AXIS", "BAD_KINDS", "BUS",
           "CSP", "HEADER", "HOLD", "MAGIC", "POSITIONING", "RESULT_AXIS", "RESULT_COUNTS", "RESULT_HEADER",
           "RESULT_MAGIC", "SEQUENCE_MODULUS", "Frame", "FrameError", "decode", "encode", "frame_size",
           "COMMAND_COLUMNS", "ParquetLog", "read_replay", "replay_rows", "write_replay", "UdpPublisher", "listen_udp",
           "send_udp", "MAX_EVENTS", "MAX_GAP_S", "FrameSequencer", "StepChain", "Twin", "run_frames"]
