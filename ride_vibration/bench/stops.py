"""
``ride-vibration bench --only stops``: every executable stopped by every signal pattern.

Each cycle starts one executable, sends it one signal pattern at a random moment (drawn from
when the project's code starts to run, i.e. once the process catches SIGTERM: the
interpreter's own start is outside it) and sorts the end: ``clean`` (exit 0 within
STOP_BUDGET_S of the first signal, no traceback, no process of its group left, for ``record``
a complete bag holding every message it says it wrote), or the first of ``hang`` (still
running HANG_S after the first signal: killed), ``signal`` (killed by a signal),
``nonzero``, ``traceback`` (a Python traceback, an ignored exception, a resource tracker
warning or a C++ ``terminate`` on its output),
``slow``, ``orphan`` (a process of its group outlived it), ``bag``. The node runs in a
namespace with IMUs flowing (its damping-estimate worker running), fed by one telemetry_sim
that lives through all cycles. Each executable runs in its own namespace (``demo`` on its own
domain), so with ``together`` one cycle of a pattern starts them all at once (the wall time
of a cycle is then that of the slowest). No rclpy here: only processes.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import os
import pathlib
import random
import re
import signal
import subprocess
import sys
import tempfile
import time
from typing import Iterator, Sequence

import numpy as np

from ride_vibration.processes import (python_module, requested_domain, ros_domain,
                                      ros_environment, start_process)

#: A stop must end within this many seconds of the first signal.
STOP_BUDGET_S = 2.0
#: A process still running this long after the first signal is a hang (and is killed).
HANG_S = 5.0
#: The stop comes this many seconds after the start (uniform), start-up patterns before.
RUN_S = (1.5, 3.5)
STARTUP_S = (0.0, 1.5)
#: Spacing of a second signal, s (log-uniform: from "at once" to "during destruction").
SPACING_S = (1e-3, 0.5)
#: Spacing of launch's own SIGINT after the terminal's SIGINT to the process group, s.
LAUNCH_SPACING_S = (1e-4, 0.05)
NAMESPACE = '/coach7'
OUTCOMES = ('clean', 'nonzero', 'signal', 'traceback', 'hang', 'slow', 'orphan', 'bag')
#: pattern -> (when the first signal comes, [(signal, spacing, to the whole group)]).
PATTERNS = {
    'sigint': (RUN_S, [(signal.SIGINT, None, True)]),
    'sigint_twice': (RUN_S, [(signal.SIGINT, None, True), (signal.SIGINT, SPACING_S, True)]),
    'startup_twice': (STARTUP_S, [(signal.SIGINT, None, True),
                                  (signal.SIGINT, SPACING_S, True)]),
    'sigterm': (RUN_S, [(signal.SIGTERM, None, True)]),
    'sigint_sigterm': (RUN_S, [(signal.SIGINT, None, True),
                               (signal.SIGTERM, SPACING_S, False)]),
    'launch_ctrl_c': (RUN_S, [(signal.SIGINT, None, True),
                              (signal.SIGINT, LAUNCH_SPACING_S, False)]),
}
EXECUTABLES = ('ride_vibration_node', 'telemetry_sim', 'track_server', 'record', 'replay',
               'demo')
_TRACE = re.compile(r'Traceback|Exception ignored|terminate called|Segmentation fault|'
                    r'core dumped|resource_tracker')
_WROTE = re.compile(r'record: wrote .* \((\d+) messages')


def _command(name: str, where: pathlib.Path, cycle: str) -> list[str]:
    """Return the command line of one cycle of ``name``."""
    if name == 'ride_vibration_node':
        return python_module('ride_vibration.ros.node', '--ros-args', '-r',
                             f'__ns:={NAMESPACE}')
    if name == 'telemetry_sim':
        return python_module('ride_vibration.ros.telemetry_sim', '--ros-args', '-r',
                             '__ns:=/coach9', '-p', 'imu_rate:=200')
    if name == 'track_server':
        return python_module('ride_vibration.ros.track_server', '--ros-args', '-r',
                             '__ns:=/coach8', '-p', f'track_file:={where / "line.csv"}')
    if name == 'record':
        return python_module('ride_vibration.ros.recorder', '--out',
                             str(where / f'bag{cycle}'), '--topics',
                             *(f'{NAMESPACE}/{t}' for t in ('speed', 'carbody/imu/center',
                                                            'carbody/accel/center')))
    if name == 'replay':
        return python_module('ride_vibration.ros.player', str(where / 'replayed'), '--loop',
                             '--ros-args', '-r', '__ns:=/coach6')
    return python_module('ride_vibration', 'demo', '--duration', '3600', '--out',
                         str(where / f'demo{cycle}'))


def _write_survey(path: pathlib.Path) -> None:
    """Write a short surveyed line for track_server."""
    x = np.arange(0.0, 5000.0, 0.25)
    eta = 1e-3 * np.sin(2 * np.pi * x / 40.0)
    np.savetxt(path, np.column_stack((x, 1e3 * eta)), delimiter=',',
               header='chainage_m,eta_mm', comments='', fmt='%.10g')


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _handlers_installed(pid: int, timeout: float = 30.0) -> None:
    """Wait until ``pid`` catches SIGTERM: the project's code runs (its stop handler is in)."""
    deadline = time.monotonic() + timeout
    bit = 1 << (signal.SIGTERM - 1)
    while time.monotonic() < deadline:
        try:
            with open(f'/proc/{pid}/status') as handle:
                caught = next(line for line in handle if line.startswith('SigCgt:'))
        except (FileNotFoundError, StopIteration):
            return
        if int(caught.split()[1], 16) & bit:
            return
        time.sleep(0.002)


def _log_uniform(rng: random.Random, bounds: tuple[float, float]) -> float:
    lo, hi = np.log(bounds[0]), np.log(bounds[1])
    return float(np.exp(rng.uniform(lo, hi)))


def _bag_complete(out: str, path: pathlib.Path) -> bool:
    """Return whether ``record`` said what it wrote and the bag holds exactly that."""
    from ride_vibration.bag.reader import open_bag
    wrote = _WROTE.search(out)
    if wrote is None:  # stopped before it opened a bag: nothing was promised
        return not path.exists()
    try:
        with open_bag(path, recover=False) as bag:
            return bag.metadata is not None and bag.message_count == int(wrote.group(1))
    except Exception:  # noqa: B902 - any failure to read is an incomplete bag
        return False


def run_cycle(name: str, pattern: str, env: dict[str, str], where: pathlib.Path, cycle: int,
              rng: random.Random) -> tuple[str, str, float]:
    """Run one cycle; return (outcome, the process's output, s from the first signal on)."""
    when, signals = PATTERNS[pattern]
    log = where / f'{name}-{pattern}-{cycle}.log'
    proc = start_process(_command(name, where, f'{pattern}{cycle}'), env, log=log)
    _handlers_installed(proc.pid)
    time.sleep(rng.uniform(*when))
    first = None
    for sig, spacing, group in signals:
        if spacing is not None:
            time.sleep(_log_uniform(rng, spacing))
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig) if group else os.kill(proc.pid, sig)
        first = first or time.monotonic()
    try:
        code = proc.wait(timeout=max(0.0, first + HANG_S - time.monotonic()))
    except subprocess.TimeoutExpired:
        code = None
    took = time.monotonic() - first
    time.sleep(0.05)  # a worker that is about to go has gone by now
    orphan = _group_alive(proc.pid)
    if orphan:  # say which, in the log kept
        with open(log, 'a') as handle:
            subprocess.run(['ps', '-o', 'pid,etimes,args', '-g', str(proc.pid)], stdout=handle,
                           stderr=subprocess.DEVNULL, check=False)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    if code is None:
        code = proc.wait()
    out = log.read_text(errors='replace')
    outcome = _outcome(name, code, took, out, orphan, where / f'bag{pattern}{cycle}')
    if outcome == 'clean':
        log.unlink()
    return outcome, out, took


def _outcome(name: str, code: int | None, took: float, out: str, orphan: bool,
             bag: pathlib.Path) -> str:
    """Return how a cycle ended: ``clean`` or the first of the unclean outcomes."""
    if code is None or took >= HANG_S:
        return 'hang'
    if code < 0:
        return 'signal'
    if code > 0:
        return 'nonzero'
    if _TRACE.search(out):
        return 'traceback'
    if took > STOP_BUDGET_S:
        return 'slow'
    if orphan:
        return 'orphan'
    if name == 'record' and not _bag_complete(out, bag):
        return 'bag'
    return 'clean'


@contextlib.contextmanager
def _companions(env: dict[str, str], where: pathlib.Path) -> Iterator[None]:
    """Run the node's inputs (speed, profile, IMUs at 200 Hz); record a bag for replay."""
    _write_survey(where / 'line.csv')
    sim = start_process(python_module(
        'ride_vibration.ros.telemetry_sim', '--ros-args', '-r', f'__ns:={NAMESPACE}',
        '-p', 'imu_rate:=200', '-p', 'profile_preload:=0.2'), env,
        log=where / 'companion_sim.log')
    try:
        # The simulator starts its run once both speed and profile have a subscriber.
        rec = start_process(python_module('ride_vibration.ros.recorder', '--out',
                                          str(where / 'replayed'), '--topics',
                                          f'{NAMESPACE}/speed',
                                          f'{NAMESPACE}/track/vertical_profile'),
                            env, log=where / 'rec.log')
        deadline = time.monotonic() + 60.0
        while not re.search(r': [1-9]\d+ msgs', (where / 'rec.log').read_text()):
            if time.monotonic() > deadline:
                raise RuntimeError(f'no input recorded for replay in 60 s: {where}/rec.log')
            time.sleep(0.1)
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=30)
        yield
    finally:
        sim.send_signal(signal.SIGINT)
        try:
            sim.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(sim.pid, signal.SIGKILL)
            sim.wait()


class _Tally:
    """The outcomes and stop times of each (executable, pattern), written into ``figures``."""

    def __init__(self, executables: Sequence[str], patterns: Sequence[str],
                 figures: dict[str, object]) -> None:
        self.counts = {(name, pattern): dict.fromkeys(OUTCOMES, 0) for name in executables
                       for pattern in patterns}
        self.took: dict[tuple[str, str], list[float]] = {key: [] for key in self.counts}
        self.figures = figures

    def count(self, name: str, pattern: str, result: tuple[str, str, float]) -> None:
        self.counts[name, pattern][result[0]] += 1
        self.took[name, pattern].append(result[2])

    def done(self, name: str, pattern: str) -> None:
        line = ' '.join(f'{k}={v}' for k, v in self.counts[name, pattern].items()
                        if v or k == 'clean')
        self.figures[f'stops_{name}_{pattern}'] = line
        ms = np.asarray(self.took[name, pattern]) * 1e3
        for stat, value in (('median', np.median(ms)), ('max', ms.max())):
            self.figures[f'stops_{name}_{pattern}_stop_ms_{stat}'] = round(float(value))
        sys.stderr.write(f'{name} {pattern}: {line} (stop median {np.median(ms):.0f} ms, '
                         f'max {ms.max():.0f} ms)\n')


def bench_stops(cycles: int = 3, executables: Sequence[str] = EXECUTABLES,
                patterns: Sequence[str] = tuple(PATTERNS), seed: int = 1,
                keep: pathlib.Path | None = None, together: bool = False) -> dict[str, object]:
    """
    Return outcome counts per (executable, pattern) over ``cycles`` cycles each.

    ``together``: every executable's cycle of a pattern at once (one wall time for all).

    Keys ``stops_<executable>_<pattern>``: ``clean`` of cycles and what the others were;
    ``..._stop_ms_median`` and ``..._stop_ms_max``: from the first signal to the end;
    ``stops_unclean``: the total of unclean cycles; ``stops_cycle_s``: wall time per cycle
    (shared by those run together).
    The logs of unclean cycles are kept under ``keep`` (default: a temp folder, printed).
    """
    rng = random.Random(seed)
    figures: dict[str, object] = {}
    start = time.monotonic()
    where = pathlib.Path(keep or tempfile.mkdtemp(prefix='ride_vibration_stops_'))
    where.mkdir(parents=True, exist_ok=True)
    with ros_domain(requested_domain()) as domain:
        env = ros_environment(domain, where / 'ros_log')
        with _companions(env, where):
            tally = _Tally(executables, patterns, figures)
            if together:
                with concurrent.futures.ThreadPoolExecutor(len(executables)) as pool:
                    for pattern in patterns:
                        for cycle in range(cycles):
                            runs = {name: pool.submit(run_cycle, name, pattern, env, where,
                                                      cycle, random.Random(rng.random()))
                                    for name in executables}
                            for name, run in runs.items():
                                tally.count(name, pattern, run.result())
                        for name in executables:
                            tally.done(name, pattern)
            else:
                for name, pattern in tally.counts:
                    for cycle in range(cycles):
                        tally.count(name, pattern,
                                    run_cycle(name, pattern, env, where, cycle, rng))
                    tally.done(name, pattern)
            unclean = sum(cycles - count['clean'] for count in tally.counts.values())
    figures['stops_unclean'] = unclean
    total = cycles * len(executables) * len(patterns)
    figures['stops_cycle_s'] = (time.monotonic() - start) / max(1, total)
    figures['stops_logs'] = str(where)
    return figures


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m ride_vibration.bench.stops``: the stops bench with its own options."""
    parser = argparse.ArgumentParser(prog='bench_stops', description=__doc__.splitlines()[1])
    parser.add_argument('--cycles', type=int, default=3)
    parser.add_argument('--executables', nargs='+', choices=EXECUTABLES, default=EXECUTABLES)
    parser.add_argument('--patterns', nargs='+', choices=tuple(PATTERNS),
                        default=tuple(PATTERNS))
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--keep', type=pathlib.Path, help='folder for logs and bags')
    parser.add_argument('--together', action='store_true',
                        help='every executable\'s cycle of a pattern at once')
    args = parser.parse_args(argv)
    figures = bench_stops(args.cycles, args.executables, args.patterns, args.seed, args.keep,
                          args.together)
    for key, value in figures.items():
        print(f'{key:<44} {value}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
