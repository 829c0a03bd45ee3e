"""
Many bags on Dask: one task per bag, on a local cluster or on a user's scheduler.

The only module that imports Dask. Each bag is one ``distributed`` task running
:func:`~ride_vibration.analysis.fleet_bag.analyze_fleet_bag` on its **path**: the worker
reads the bag itself, so the bags must be readable by the workers at the same path (a
shared or copied file system); no bag bytes pass through the scheduler, and each task
returns a small result (summary row and section table).

- Without a scheduler address: a ``LocalCluster`` of worker processes (one thread each, so
  one bag per process at a time: the analysis is numpy/scipy code that holds the GIL in
  places), ``os.cpu_count()`` of them unless told; closed, workers and all, on the way out
  (a worker still alive after the close is killed).
- With ``tcp://host:8786``: that cluster's workers (waiting for ``workers`` of them when
  asked), once :func:`~.fleet_scheduler.probe_scheduler` has read its handshake; only
  this run's tasks are cancelled on a stop signal, the user's workers stay.
- SIGINT or SIGTERM (:mod:`.fleet_signals`): the tasks left are cancelled, ``finished``
  gets the run of the bags done before the cluster closes, and Dask's logging is silenced
  (the closed comms it would report are expected).
- A worker that dies mid-task: the scheduler re-runs its tasks elsewhere (up to
  ``distributed.scheduler.allowed-failures`` deaths per task, then the task fails with
  KilledWorker, one failed row). The report counts the tasks that were re-run from the
  scheduler's own record (``TaskState.suspicious``: how many worker deaths a task was part
  of), read through ``Client.run_on_scheduler`` while this run still holds the futures
  (every few seconds; finished ones are then let go, so the workers do not keep a whole
  fleet's results).
- The dashboard address is printed when the scheduler serves one (with ``bokeh``, a
  requirement, where the scheduler runs; a local cluster's on a free port); else the run
  says why there is none.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import multiprocessing
import os
import time
import uuid
from typing import Callable, Iterator

import dask
from distributed import Client, LocalCluster, as_completed

from ride_vibration.analysis.fleet_bag import BagResult, FleetOptions, analyze_fleet_bag
from ride_vibration.analysis.fleet_scheduler import parse_scheduler, probe_scheduler, scheduler_url
from ride_vibration.analysis.fleet_signals import Interrupted, StopSignals, signals_to_main_thread
from ride_vibration.errors import RideVibrationError

#: Seconds to reach a scheduler (``--timeout``), to wait for its workers, to close a client
#: or the local cluster.
CONNECT_TIMEOUT_S = 20.0
WORKERS_TIMEOUT_S = 60.0
CLOSE_TIMEOUT_S = 10.0
#: Least seconds between two reads of the retry counts while the run goes on, and the most
#: finished tasks held (their results on the workers) before one.
_RETRY_POLL_S = 2.0
_RELEASE_BATCH = 256
#: The environment Dask gives its worker processes, less MALLOC_TRIM_THRESHOLD_: fixing
#: glibc's trim threshold also fixes its mmap threshold, so every large numpy temporary is
#: mapped and faulted in afresh (+15 % CPU per bag measured here); a worker's memory is
#: bounded by one bag anyway. One BLAS/OpenMP thread per process, as Dask sets. The workers
#: log only CRITICAL (read by Dask's logging set-up as they start): they write to this
#: command's stderr, where their ERROR records come with tracebacks (a heartbeat or a comm
#: that fails while the cluster closes; a stop once printed one of a comm read), and what a
#: worker has to say reaches the report anyway: a task's error is its bag's row, a worker's
#: death its bag's retries.
_LOCAL_WORKER_ENVIRON = {'distributed.nanny.pre-spawn-environ': {
    'OMP_NUM_THREADS': 1, 'MKL_NUM_THREADS': 1, 'OPENBLAS_NUM_THREADS': 1,
    'DASK_LOGGING__DISTRIBUTED': 'critical'}}
#: Dask's loggers, and those of the libraries it logs through (tornado, asyncio's task errors).
_DASK_LOGGERS = ('distributed', 'tornado', 'asyncio', 'bokeh')


class RetryCountError(RideVibrationError):
    """The scheduler would not say how many tasks it re-ran."""


@dataclasses.dataclass
class FleetProgress:
    """Where a run stands: bags done (failed among them), tasks re-run, seconds so far."""

    done: int
    total: int
    failed: int
    retried: int
    elapsed_s: float

    @property
    def bags_per_s(self) -> float:
        """Return the throughput so far."""
        return self.done / self.elapsed_s if self.elapsed_s > 0 else 0.0


@dataclasses.dataclass
class FleetRun:
    """The results of the bags done (input order) and how the run went."""

    results: list[BagResult]
    total: int
    interrupted: bool
    retries: dict[int, int]
    cluster: dict
    startup_s: float
    wall_s: float


def run_fleet(paths: list[str], options: FleetOptions, scheduler: str | None = None,
              workers: int | None = None,
              progress: Callable[[FleetProgress], None] | None = None,
              started: Callable[[dict], None] | None = None,
              finished: Callable[[FleetRun], None] | None = None,
              timeout_s: float = CONNECT_TIMEOUT_S, stop: StopSignals | None = None
              ) -> FleetRun:
    """
    Analyse every bag as one Dask task; return when all are done or on a stop signal.

    ``started`` gets the cluster description (scheduler, workers, dashboard) once the
    workers are up; ``progress`` gets a :class:`FleetProgress` after each bag; ``finished``
    gets the run before the cluster closes (the report is on disk whatever the close does).
    ``scheduler`` is a ``tcp://`` address (:mod:`.fleet_scheduler`), reached within
    ``timeout_s``; ``stop`` the caller's :class:`StopSignals` (else this run's own).
    """
    with contextlib.nullcontext(stop) if stop else StopSignals() as signals:
        return _run(paths, options, scheduler, workers, progress, started, finished,
                    timeout_s, signals)


def _run(paths, options, scheduler, workers, progress, started, finished, timeout_s,
         stop: StopSignals) -> FleetRun:
    begin = time.perf_counter()
    try:
        with _connect(scheduler, workers, timeout_s, stop) as (client, cluster):
            startup = time.perf_counter() - begin
            if started:
                started(cluster)
            results, retries, note = _tasks(client, paths, options, progress, stop)
            run = FleetRun(results, len(paths), stop.signum is not None, retries,
                           {**cluster, 'retry_note': note}, startup,
                           time.perf_counter() - begin)
            if finished:
                finished(run)   # while the cluster is still up: the close comes after
            return run
    except Interrupted:                 # before the workers were up: no bag started
        run = FleetRun([], len(paths), True, {}, {
            'scheduler': scheduler or 'local cluster', 'address': None, 'workers': 0,
            'dashboard': None, 'dashboard_note': 'none (stopped before the workers were up)',
            'retry_note': None}, time.perf_counter() - begin, time.perf_counter() - begin)
        if finished:
            finished(run)
        return run


def _tasks(client: Client, paths: list[str], options: FleetOptions, progress,
           stop: StopSignals) -> tuple[list[BagResult], dict[int, int], str | None]:
    """Run one task per bag until all are done or a stop signal; return what came back."""
    run_id = uuid.uuid4().hex[:12]
    keys = [f'ride-vibration-fleet-{run_id}-{i}' for i in range(len(paths))]
    futures = {key: client.submit(analyze_fleet_bag, i, path, options, key=key, pure=False)
               for i, (key, path) in enumerate(zip(keys, paths))}
    index = {key: i for i, key in enumerate(keys)}
    done: dict[int, BagResult] = {}
    retries: dict[int, int] = {}
    finished_keys: list[str] = []
    polled, tasks_start = 0.0, time.perf_counter()
    retry_note: str | None = None

    def poll() -> None:
        """Read the retry counts of the tasks still held, then let the finished go."""
        nonlocal retry_note
        if retry_note is None:
            try:
                retries.update(_retries(client, list(futures), index))
            except RetryCountError as err:
                retry_note = f'retries not counted: {err}'
        for key in finished_keys:       # their results are in; the workers may drop them
            futures.pop(key, None)
        finished_keys.clear()

    try:
        with stop.armed():
            for future in as_completed(list(futures.values())):
                i = index[future.key]
                done[i] = _result(future, i, paths[i])
                finished_keys.append(future.key)
                now = time.perf_counter()
                if now - polled >= _RETRY_POLL_S or len(finished_keys) >= _RELEASE_BATCH:
                    poll()
                    polled = now
                if progress:
                    progress(FleetProgress(len(done), len(paths),
                                           sum(1 for r in done.values() if not r.ok),
                                           len(retries), now - tasks_start))
    except Interrupted:
        pass                            # stop.signum says so
    if stop.signum is not None:
        _quiet()
        client.cancel([f for f in futures.values() if not f.done()])
    poll()
    futures.clear()
    return [done[i] for i in sorted(done)], retries, retry_note


def _result(future, i: int, path: str) -> BagResult:
    """Return a task's result; a task Dask could not run (KilledWorker) is a failed row."""
    try:
        return future.result()
    except Exception as err:  # noqa: BLE001 (any task failure is one row, the run goes on)
        text = ' '.join(f'{type(err).__name__}: {err}'.split())
        return BagResult(i, path, ok=False, error=text)


def _retries(client: Client, keys: list[str], index: dict[str, int]) -> dict[int, int]:
    """Return {bag index: worker deaths its task was part of} for the re-run tasks."""
    def suspicious(dask_scheduler, keys):  # defined here: pickled by value, for any scheduler
        tasks = dask_scheduler.tasks
        return {k: tasks[k].suspicious for k in keys if k in tasks and tasks[k].suspicious}

    try:
        counts = client.run_on_scheduler(suspicious, keys=keys)
    except Exception as err:  # noqa: BLE001 (e.g. a scheduler that refuses pickled functions)
        raise RetryCountError(' '.join(f'{type(err).__name__}: {err}'.split())) from None
    return {index[key]: int(n) for key, n in counts.items()}


@contextlib.contextmanager
def _connect(scheduler: str | None, workers: int | None, timeout_s: float,
             stop: StopSignals) -> Iterator[tuple[Client, dict]]:
    """Yield a client with its workers up and a description of the cluster; close on exit."""
    if scheduler is None:
        n = workers or os.cpu_count() or 1
        others = set(multiprocessing.active_children())     # a library caller's own
        # The cluster's start is not armed: a stop signal waits until it is up (seconds), as
        # a cluster interrupted half started could not be closed, having no reference yet.
        with signals_to_main_thread(), dask.config.set(_LOCAL_WORKER_ENVIRON):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=':0',   # a free port, never 8787's
                                   silence_logs=logging.ERROR)
            client = Client(cluster)
        try:
            with stop.armed():
                client.wait_for_workers(n, timeout=WORKERS_TIMEOUT_S)
            yield client, _describe(client, 'local cluster', n)
        finally:
            _close(client, cluster, others)
        return
    host, port = parse_scheduler(scheduler)
    with stop.armed():
        probe_scheduler(host, port, timeout_s)
    try:
        with signals_to_main_thread():
            client = Client(scheduler_url(host, port), timeout=timeout_s)
    except (OSError, TimeoutError, ValueError) as err:
        raise RideVibrationError(f'cannot reach the Dask scheduler at {scheduler}: '
                                 f'{" ".join(str(err).split())}') from None
    try:
        try:
            with stop.armed():
                client.wait_for_workers(workers or 1, timeout=WORKERS_TIMEOUT_S)
        except TimeoutError:
            raise RideVibrationError(f'the Dask scheduler at {scheduler} has fewer than '
                                     f'{workers or 1} workers after {WORKERS_TIMEOUT_S:g} s'
                                     ) from None
        yield client, _describe(client, scheduler, len(client.scheduler_info()['workers']))
    finally:
        _close(client)


def _close(client: Client, cluster: LocalCluster | None = None, others: set = frozenset()
           ) -> None:
    """
    Close the client, and the local cluster, within CLOSE_TIMEOUT_S each; kill what is left.

    The workers are asked to stop (this run's tasks are done or cancelled); a worker
    process still alive after that is killed, so that none outlives the run.
    """
    with contextlib.suppress(Exception):
        client.close(timeout=CLOSE_TIMEOUT_S)
    if cluster is None:
        return
    with contextlib.suppress(Exception):
        cluster.close(timeout=CLOSE_TIMEOUT_S)
    for child in set(multiprocessing.active_children()) - others:
        child.kill()
        child.join(CLOSE_TIMEOUT_S)


def _quiet() -> None:
    """
    Keep Dask's own logging off stderr once the run stops: closed comms are expected.

    Each logger under them is set, not the parents alone: Dask gives some their own level
    (``distributed.client``, ``tornado.application``), which a parent's level does not reach.
    """
    for name in (*_DASK_LOGGERS, *logging.root.manager.loggerDict):
        if name.split('.', 1)[0] in _DASK_LOGGERS:
            logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def _describe(client: Client, scheduler: str, workers: int) -> dict:
    """Return the scheduler, its workers and its dashboard link (None where none is served)."""
    def serves_dashboard(dask_scheduler):  # defined here: pickled by value, for any scheduler
        # The HTTP server (services['dashboard']) runs without a dashboard too; the bokeh
        # application is added to it only with bokeh installed and the dashboard not refused.
        web = getattr(dask_scheduler, 'http_application', None)
        return bool(getattr(web, 'applications', None))

    info = client.scheduler_info()
    served = 'dashboard' in info.get('services', {}) and client.run_on_scheduler(
        serves_dashboard)
    return {'scheduler': scheduler, 'address': info.get('address'), 'workers': workers,
            'dashboard': client.dashboard_link if served else None,
            'dashboard_note': None if served else 'none (the scheduler serves no dashboard: '
                                                  'no bokeh where it runs, or --no-dashboard)'}
