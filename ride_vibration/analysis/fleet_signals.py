"""
SIGINT and SIGTERM during a fleet run: taken once, by the main thread, at a moment it chooses.

A stop signal must end a run with the report of the bags done, whenever it comes: while the
tasks run, while the cluster starts, while the report is written or the cluster closes, and
twice. So the signal never acts where it lands, except in the *armed* stretches (waiting on
tasks or workers, walking folders), where the first one raises :class:`Interrupted`; anywhere
else it is kept and raised at the next armed stretch, and every later one is only counted.
The report and the shutdown therefore run to their end.

:func:`signals_to_main_thread` blocks both signals while the threads and worker processes of
a cluster are created: they inherit the mask, so a terminal's Ctrl-C (or a service manager's
SIGTERM to the process group) reaches only the main process, which stops the workers itself.
Without the main thread (a library caller's thread) nothing is installed.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from multiprocessing import resource_tracker
from typing import Iterator

#: The signals a run stops on, and the name each is reported by.
STOP_SIGNALS = {signal.SIGINT: 'SIGINT', signal.SIGTERM: 'SIGTERM'}


class Interrupted(BaseException):
    """A stop signal, raised in an armed stretch (a BaseException, as KeyboardInterrupt)."""

    def __init__(self, signum: int) -> None:
        super().__init__(STOP_SIGNALS.get(signum, str(signum)))
        self.signum = signum


class StopSignals:
    """The stop signals of one run: the first one's number, how many came after it."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.later = 0
        self._armed = False
        self._previous: dict[int, object] = {}

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for signum in STOP_SIGNALS:
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)
        self._previous.clear()

    @property
    def exit_code(self) -> int | None:
        """Return the shell's code of the first signal (130 SIGINT, 143 SIGTERM), or None."""
        return None if self.signum is None else 128 + self.signum

    @property
    def name(self) -> str:
        """Return what the first signal is called ('' without one)."""
        return '' if self.signum is None else STOP_SIGNALS[self.signum]

    @contextlib.contextmanager
    def armed(self) -> Iterator[None]:
        """Raise :class:`Interrupted` on the first signal (kept or arriving) in this stretch."""
        if self.signum is not None:
            raise Interrupted(self.signum)
        self._armed = True
        try:
            yield
        finally:
            self._armed = False

    def _handle(self, signum: int, frame) -> None:
        if self.signum is not None:
            self.later += 1
            return
        self.signum = signum
        if self._armed:
            self._armed = False
            raise Interrupted(signum)


@contextlib.contextmanager
def signals_to_main_thread() -> Iterator[None]:
    """Block the stop signals while threads and processes are made that must not take them."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    # The first process spawned starts multiprocessing's resource tracker, which unblocks
    # both signals in the spawning thread afterwards: started now, it leaves the mask alone.
    resource_tracker.ensure_running()
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, set(STOP_SIGNALS))
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
