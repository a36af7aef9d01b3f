"""Stopping long runs cleanly.

SIGINT (Ctrl-C) raises KeyboardInterrupt in the main thread; :func:`stop_on_signals` makes SIGTERM (a batch
scheduler's cancel, ``systemctl stop``, ``kill``) raise :class:`Stopped` there too, so that a sweep or an
optimiser unwinds the same way for both: it keeps what finished, ends its worker processes and exits
with 128 + the signal's number. Pool workers leave stopping to their parent (:func:`worker_initializer`):
Ctrl-C reaches every process of the terminal's foreground group, and the parent ends its workers with
SIGTERM, which must then kill them rather than raise.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager


class Stopped(BaseException):
    """The run was asked to stop by a signal (a BaseException: ``except Exception`` does not swallow it)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum

    @property
    def name(self) -> str:
        """The signal's name (SIGINT, SIGTERM)."""
        return signal.Signals(self.signum).name

    @property
    def exit_status(self) -> int:
        """The exit status a process stopped by this signal reports (128 + its number)."""
        return 128 + self.signum


def _raise_stopped(signum, frame):
    raise Stopped(signum)


@contextmanager
def stop_on_signals():
    """While the block runs, SIGTERM raises :class:`Stopped` in the main thread (outside the main thread,
    or where signals cannot be set, nothing changes); the previous handler is restored afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_stopped)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def stop_reason(exc: BaseException) -> tuple[str, int]:
    """The signal's name and the exit status for a KeyboardInterrupt or a :class:`Stopped`."""
    if isinstance(exc, Stopped):
        return exc.name, exc.exit_status
    return "SIGINT", 128 + signal.SIGINT


@contextmanager
def signals_held():
    """While the block runs (a stopping process writing what it has), SIGINT and SIGTERM are ignored, so a
    second Ctrl-C cannot cut the write short; the previous handlers are restored afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@contextmanager
def signals_deferred():
    """While the block runs (a pool forking its workers), SIGINT and SIGTERM are held back, not lost: one that
    arrives is delivered as the block ends, so a stop never lands in a half-built pool, whose workers would
    outlive it. Children forked inside start with both blocked; :func:`worker_initializer` unblocks them."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def worker_initializer() -> None:
    """For pool workers: ignore SIGINT (the parent decides what a Ctrl-C ends) and die on SIGTERM (how the
    parent ends them); both unblocked (a pool forked inside :func:`signals_deferred` has them blocked)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
