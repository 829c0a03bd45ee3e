"""
The one worker process beside the node's loop: the damping estimate and the track inversion.

Estimates of ~1 s of Python and small numpy calls in a thread would hold the GIL against the
node's tick (p99 lag 120 ms in the bench); a spawned process runs on its own, on copies of
what it is given. It is started with SIGINT/SIGTERM blocked, so it ignores them from its first
instruction (a Ctrl-C reaches the whole process group): its parent alone stops it.
"""

from __future__ import annotations

import concurrent.futures
import gc
import multiprocessing
import multiprocessing.resource_tracker
import multiprocessing.util
from typing import Callable

from ride_vibration.stopping import ignore_stop_signals, stop_signals_blocked


class EstimationWorker:
    """A pool of one spawned process, started on demand and killed at :meth:`close`."""

    def __init__(self) -> None:
        """Start nothing yet (the process's imports take seconds: :meth:`start` them early)."""
        self._executor: concurrent.futures.ProcessPoolExecutor | None = None
        #: The pool's processes (the one worker).
        self.processes: set[multiprocessing.process.BaseProcess] = set()

    @property
    def started(self) -> bool:
        """Return whether the process runs (or is starting)."""
        return self._executor is not None

    def start(self, warm_up: Callable[[], object]) -> None:
        """Start the process unless it runs, and have it import ``warm_up``'s module."""
        if self._executor is not None:
            return
        before = set(multiprocessing.active_children())
        # The resource tracker is started first: starting it unblocks both signals in the
        # calling thread, and inside the block the worker's spawn would start it.
        multiprocessing.resource_tracker.ensure_running()
        with stop_signals_blocked():
            self._executor = concurrent.futures.ProcessPoolExecutor(
                1, mp_context=multiprocessing.get_context('spawn'),
                initializer=ignore_stop_signals)
            self._executor.submit(warm_up)
        self.processes = set(multiprocessing.active_children()) - before

    def submit(self, fn: Callable, *args) -> concurrent.futures.Future:
        """Run ``fn(*args)`` in the process (started); return its future."""
        return self._executor.submit(fn, *args)

    def close(self) -> None:
        """
        Stop the process now and wait until it and the pool's thread are gone.

        The worker holds nothing but copies, so it is killed rather than left to finish an
        estimate; the pool then has nothing left for its exit hook to wake. (The resource
        tracker the spawn started beside it is the process's, shared with any other pool: an
        exiting executable stops it with :func:`stop_resource_tracker`.)
        """
        if self._executor is None:
            return
        pool, self._executor = self._executor, None
        pool.shutdown(wait=False, cancel_futures=True)
        for worker in self.processes:
            worker.kill()
            worker.join()
        pool.shutdown(wait=True)
        del pool
        gc.collect()  # the pool's semaphores are unlinked and unregistered: nothing to warn of


def stop_resource_tracker() -> None:
    """
    Stop multiprocessing's resource tracker of this process and wait for it (at its exit).

    The spawn start method starts it beside the estimation worker: a process of the group
    that ignores SIGINT/SIGTERM and ends only when its pipe closes, so it would outlive an
    executable by a second or more. Only a process that is ending calls this: the tracker
    serves every pool of the process.
    """
    stop = getattr(multiprocessing.resource_tracker._resource_tracker, '_stop', None)
    if stop is not None:
        stop()


def stop_resource_tracker_at_exit() -> None:
    """
    Have :func:`stop_resource_tracker` run at this process's exit, after multiprocessing's own.

    The pools' queues hold semaphores the tracker would unlink as leaked if it stopped first;
    their own finalizers (exit priority 0) then fail to unlink them, with a traceback on
    stderr. A finalizer of negative priority runs after every one of priority 0.
    """
    multiprocessing.util.Finalize(None, stop_resource_tracker, exitpriority=-1)
