"""
How every executable stops: SIGINT and SIGTERM are a stop request, never an exception.

rclpy's own handlers (``SignalHandlerOptions.ALL``) shut the context down and then hand
every signal on to Python's (KeyboardInterrupt for SIGINT) wherever the main thread is: a
second Ctrl-C (or launch's SIGINT right after the terminal's) lands inside ``destroy_node``
and the process dies of it. Here one handler serves the whole life of the process. Before the
process owns anything (imports, argument checks) a request ends it at once with exit 0
(``os._exit``: nothing to clean up); from :meth:`StopRequest.running` on it is a flag that
the main loop polls, and every later signal is only counted, so that destruction runs to its
end. No ROS here.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import signal
import sys
import time
from typing import Iterator

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """The process's stop request: the first SIGINT/SIGTERM and how many signals followed."""

    def __init__(self) -> None:
        """Nothing received, handlers not installed."""
        self.received: int | None = None
        self.at_ns: int | None = None   # system time of the first signal, ns
        self.count = 0
        self.installed = False
        self._owns_something = False

    def install(self) -> StopRequest:
        """Install the handlers (once per process); return self."""
        if not self.installed:
            for sig in STOP_SIGNALS:
                signal.signal(sig, self._handle)
            self.installed = True
            atexit.register(_ignore_from_now_on)
        return self

    def running(self) -> None:
        """From now on a stop request is a flag: the process has something to clean up."""
        self.install()
        self._owns_something = True

    def _handle(self, signum: int, frame: object) -> None:
        self.count += 1
        if self.received is None:
            self.received = signum
            self.at_ns = time.time_ns()
        if not self._owns_something:
            # Nothing to clean up, and an exception raised here would land inside an import
            # (a C extension's initialisation fails on it, with a traceback).
            with contextlib.suppress(Exception):
                sys.stdout.flush()
                sys.stderr.flush()
            os._exit(0)

    def __bool__(self) -> bool:
        """Return whether a stop was requested."""
        return self.received is not None


#: The one stop request of this process.
STOP = StopRequest()


def _ignore_from_now_on() -> None:
    """
    Ignore SIGINT/SIGTERM for the rest of an exiting process.

    The interpreter's finalization puts a Python handler back to SIG_DFL (where a signal
    would kill the process it ends); an ignored signal stays ignored.
    """
    for sig in STOP_SIGNALS:
        for _ in range(3):
            try:
                signal.signal(sig, signal.SIG_IGN)
                break
            except OSError:  # one came in between: it is taken, the next try sets it
                continue


@contextlib.contextmanager
def stop_signals_blocked() -> Iterator[None]:
    """
    Block SIGINT and SIGTERM in this thread while the body runs (delivered after it).

    A child process started inside inherits the mask, so that a signal to the process group
    cannot reach it before it has set its own dispositions (as multiprocessing's resource
    tracker is started).
    """
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def ignore_stop_signals() -> None:
    """In a helper process: ignore SIGINT/SIGTERM (its parent stops it), then unblock them."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
