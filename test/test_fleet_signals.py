"""
``ride-vibration fleet`` stopped by SIGINT or SIGTERM: the report of the bags done, one line.

Each case runs the command as a child in its own process group on one shared set of small
bags (one simulated 20-s run, copied), a local cluster of one worker, and sends the signal
to the process group (a terminal's Ctrl-C, a service manager's stop) early (while the
cluster starts: a worker process exists) or late (after the first bag), once or twice.
Every case: exit 130 (SIGINT) or 143 (SIGTERM), a whole report of fewer bags than asked
(``interrupted: true``), progress lines then the one stop line on stderr and nothing else
(no traceback, no Dask log), and no worker process left.
"""

from __future__ import annotations

import csv
import json
import os
import pathlib
import select
import shutil
import signal
import time

import psutil
import pytest

from ride_vibration.cli import main
from ride_vibration.processes import python_module, start_process

#: Bags of the shared set: enough left after the first for a late signal to find work.
BAGS = 6
#: Seconds a stopped run may take to end (report, cluster closed), on 2 loaded cores.
STOP_WITHIN_S = 90.0


@pytest.fixture(scope='module')
def bags(tmp_path_factory) -> pathlib.Path:
    """Write one 20-s bag at 100 km/h and copy it into BAGS folders; return their parent."""
    root = tmp_path_factory.mktemp('bags')
    assert main(['simulate', '--speed-kmh', '100', '--duration', '20',
                 '--out', str(root / 'run0')]) == 0
    for i in range(1, BAGS):
        shutil.copytree(root / 'run0', root / f'run{i}')
    return root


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


@pytest.mark.slow  # one local cluster started and stopped per case: ~10-30 s on 2 busy cores
@pytest.mark.parametrize('moment, sig, group, twice', [
    ('early', signal.SIGINT, True, False),
    ('late', signal.SIGINT, True, True),       # the second one while it shuts down
    ('late', signal.SIGTERM, True, False),     # the workers get it too: they leave it to us
])
def test_a_stop_signal_leaves_the_report_of_the_bags_done(bags, tmp_path, moment, sig, group,
                                                          twice):
    out = tmp_path / 'out'
    proc = start_process(python_module('ride_vibration', 'fleet', str(bags), '--out', str(out),
                                       '--workers', '1'), dict(os.environ))
    children: set[int] = set()
    seen = b''                     # stderr so far, read raw: communicate() reads the rest
    deadline = time.monotonic() + STOP_WITHIN_S
    while proc.poll() is None and time.monotonic() < deadline:
        children |= _descendants(proc.pid)
        if moment == 'early' and children:
            break
        if select.select([proc.stderr], [], [], 0.02)[0]:
            seen += os.read(proc.stderr.fileno(), 65536)
        if moment == 'late' and f'1/{BAGS} bags'.encode() in seen:
            break
    assert proc.poll() is None, proc.communicate()      # still running: the signal can land
    send = os.killpg if group else os.kill
    send(proc.pid, sig)
    if twice:
        time.sleep(0.2)                                  # into the shutdown
        children |= _descendants(proc.pid)
        send(proc.pid, sig)
    _, err = proc.communicate(timeout=STOP_WITHIN_S)
    lines = [line for line in (seen.decode() + err).splitlines() if line]
    name = 'SIGINT' if sig == signal.SIGINT else 'SIGTERM'
    assert proc.returncode == 128 + sig, err
    assert lines and lines[-1].startswith(f'ride-vibration fleet: {name}: stopped; the report '
                                          'of the '), lines
    assert all(line.startswith('fleet: ') for line in lines[:-1]), lines
    report = json.loads((out / 'fleet.json').read_text())
    done = report['run']['bags_done']
    assert report['run']['interrupted'] is True and report['run']['bags_total'] == BAGS
    assert done < BAGS and (done >= 1 if moment == 'late' else True), done
    assert f'{done} bags done (of {BAGS})' in lines[-1], lines[-1]
    with open(out / 'bags.csv', newline='') as f:
        assert len(list(csv.reader(f))) == done + 1
    assert (out / 'comfort_map.png').stat().st_size > 100
    assert not [p for p in out.iterdir() if '.tmp' in p.name]
    assert children, 'no worker process was seen'
    end = time.monotonic() + 10
    while _alive(children) and time.monotonic() < end:
        time.sleep(0.1)
    assert not _alive(children), _alive(children)
