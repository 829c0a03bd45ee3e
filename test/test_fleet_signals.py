"""
``ride-vibration fleet`` stopped by SIGINT or SIGTERM: the report of the bags done, one line.

Each case runs the command as a child in its own process group on one shared set of small
bags (one simulated 20-s run, copied), a local cluster of one worker, and sends the signal
to the process group (a terminal's Ctrl-C, a service manager's stop) or to the process
alone (``kill PID``), early (while the cluster starts: a worker process exists) or late
(after the first bag), once or twice. The
cases run at once (the cluster starts are most of their cost), each watched by one loop.
Every case: exit 130 (SIGINT) or 143 (SIGTERM), a whole report of fewer bags than asked
(``interrupted: true``), progress lines then the one stop line on stderr and nothing else
(no traceback, no Dask log), and no worker process left. Two more tests hold the reasons
there is no Dask log: the local workers' loggers write nothing below CRITICAL, and a stop
silences every Dask logger of the command, those with a level of their own too.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import os
import pathlib
import shutil
import signal
import subprocess
import time

import psutil
import pytest

from ride_vibration.analysis import fleet
from ride_vibration.analysis.fleet_signals import StopSignals
from ride_vibration.cli import main
from ride_vibration.processes import python_module

#: Bags of the shared set: enough left after the first for a late signal to find work.
BAGS = 6
#: Seconds all cases together may take to end (started, stopped, report, cluster closed).
ALL_WITHIN_S = 180.0
#: Seconds between the two signals of a case sent twice: the first one's shutdown is on.
SECOND_AFTER_S = 0.2


@dataclasses.dataclass
class Case:
    """One stopped run: when and how it is signalled, and what it left."""

    moment: str                  # 'early': a worker process exists; 'late': a bag is done
    sig: int
    twice: bool = False
    group: bool = True           # to the process group, else to the fleet process alone
    proc: subprocess.Popen | None = None
    out: pathlib.Path | None = None
    stderr: bytes = b''
    children: set[int] = dataclasses.field(default_factory=set)
    sent_at: float | None = None
    sent: int = 0

    def due(self, now: float) -> bool:
        """Return whether a signal is due now."""
        if self.sent_at is None:
            return bool(self.children) if self.moment == 'early' else \
                f'1/{BAGS} bags'.encode() in self.stderr
        return self.twice and self.sent == 1 and now - self.sent_at >= SECOND_AFTER_S


CASES = {
    'early SIGINT': Case('early', signal.SIGINT),
    'late SIGINT twice': Case('late', signal.SIGINT, twice=True),   # the second: shutting down
    'late SIGTERM': Case('late', signal.SIGTERM),   # the workers get it too: they leave it to us
    'late SIGTERM to the process': Case('late', signal.SIGTERM, group=False),
}


@pytest.fixture(scope='module')
def bags(tmp_path_factory) -> pathlib.Path:
    """Write one 20-s bag at 100 km/h and copy it into BAGS folders; return their parent."""
    root = tmp_path_factory.mktemp('bags')
    assert main(['simulate', '--speed-kmh', '100', '--duration', '20',
                 '--out', str(root / 'run0')]) == 0
    for i in range(1, BAGS):
        shutil.copytree(root / 'run0', root / f'run{i}')
    return root


@pytest.fixture(scope='module')
def stopped(bags, tmp_path_factory) -> dict[str, Case]:
    """Start every case at once, signal each at its moment, return them once all ended."""
    for name, case in CASES.items():
        case.out = tmp_path_factory.mktemp('out') / name.replace(' ', '_')
        case.proc = subprocess.Popen(
            python_module('ride_vibration', 'fleet', str(bags), '--out', str(case.out),
                          '--workers', '1'),
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        os.set_blocking(case.proc.stderr.fileno(), False)
    deadline = time.monotonic() + ALL_WITHIN_S
    running = list(CASES.values())
    while running and time.monotonic() < deadline:
        for case in running:
            case.children |= _descendants(case.proc.pid)
            case.stderr += _read(case.proc.stderr)
            if case.proc.poll() is None and case.due(time.monotonic()):
                (os.killpg if case.group else os.kill)(case.proc.pid, case.sig)
                case.sent_at, case.sent = time.monotonic(), case.sent + 1
        running = [case for case in running if case.proc.poll() is None]
        time.sleep(0.02)
    for case in CASES.values():
        if case.proc.poll() is None:          # a hung run: the test says so, nothing stays
            os.killpg(case.proc.pid, signal.SIGKILL)
        case.proc.wait()
        case.stderr += _read(case.proc.stderr)
        case.proc.stderr.close()
    return CASES


def _read(pipe) -> bytes:
    """Return what a non-blocking pipe holds now."""
    data = b''
    while True:
        try:
            chunk = os.read(pipe.fileno(), 65536)
        except BlockingIOError:
            return data
        if not chunk:
            return data
        data += chunk


def _descendants(pid: int) -> set[int]:
    try:
        return {c.pid for c in psutil.Process(pid).children(recursive=True)}
    except psutil.NoSuchProcess:
        return set()


def _alive(pids: set[int]) -> list[int]:
    alive = []
    for pid in pids:
        try:
            if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                alive.append(pid)
        except psutil.NoSuchProcess:
            pass
    return alive


@pytest.mark.slow  # four local clusters started and stopped at once: ~30-50 s on 2 busy cores
@pytest.mark.parametrize('name', CASES)
def test_a_stop_signal_leaves_the_report_of_the_bags_done(stopped, name):
    case = stopped[name]
    err = case.stderr.decode()
    assert case.sent == (2 if case.twice else 1), (case.sent, err)
    lines = [line for line in err.splitlines() if line]
    signame = signal.Signals(case.sig).name
    assert case.proc.returncode == 128 + case.sig, err
    # The message is the whole stderr as text: pytest shortens a list's repr.
    assert lines and lines[-1].startswith(f'ride-vibration fleet: {signame}: stopped; the '
                                          'report of the '), err
    assert all(line.startswith('fleet: ') for line in lines[:-1]), err
    report = json.loads((case.out / 'fleet.json').read_text())
    done = report['run']['bags_done']
    assert report['run']['interrupted'] is True and report['run']['bags_total'] == BAGS
    assert done < BAGS and (done >= 1 if case.moment == 'late' else True), done
    assert f'{done} bags done (of {BAGS})' in lines[-1], lines[-1]
    with open(case.out / 'bags.csv', newline='') as f:
        assert len(list(csv.reader(f))) == done + 1
    assert (case.out / 'comfort_map.png').stat().st_size > 100
    assert not [p for p in case.out.iterdir() if '.tmp' in p.name]
    assert case.children, 'no worker process was seen'
    end = time.monotonic() + 10
    while _alive(case.children) and time.monotonic() < end:
        time.sleep(0.1)
    assert not _alive(case.children), _alive(case.children)


@pytest.mark.slow  # a local cluster started and stopped: a few seconds
def test_the_local_workers_write_no_dask_log_to_the_commands_stderr():
    """
    The local cluster's workers share the command's stderr: their ERROR records never reach it.

    A worker still closing when its scheduler closes logs the failed heartbeat or comm read at
    ERROR with a traceback; a stopped fleet printed one once (a comm read) after its progress.
    """
    def levels() -> dict[str, int]:  # nested: pickled by value for the worker
        import logging

        return {name: logging.getLogger(name).getEffectiveLevel() for name in (
            'distributed', 'distributed.worker', 'distributed.core', 'distributed.comm')}

    with StopSignals() as stop, fleet._connect(None, 1, fleet.CONNECT_TIMEOUT_S, stop) as (
            client, _):
        workers = client.run(levels)
    # Above ERROR (its records are dropped), not above CRITICAL (those still reach stderr).
    assert len(workers) == 1 and all(logging.ERROR < level <= logging.CRITICAL
                                     for w in workers.values() for level in w.values()), workers


def test_a_stop_silences_dask_loggers_that_have_a_level_of_their_own():
    """After a stop no Dask logger writes, not even one Dask gave a level of its own."""
    loggers = logging.root.manager.loggerDict
    saved = {name: log.level for name, log in loggers.items() if isinstance(log, logging.Logger)}
    own = {'distributed.client': logging.WARNING, 'tornado.application': logging.ERROR}
    try:
        for name, level in own.items():    # as distributed's logging set-up leaves them
            logging.getLogger(name).setLevel(level)
        fleet._quiet()
        assert not [name for name in ('distributed', 'distributed.worker', 'tornado', 'asyncio',
                                      *own) if logging.getLogger(name).isEnabledFor(
                                          logging.CRITICAL)]
    finally:
        for name in own:
            logging.getLogger(name).setLevel(logging.NOTSET)
        for name, level in saved.items():
            logging.getLogger(name).setLevel(level)
