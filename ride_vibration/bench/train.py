"""
``ride-vibration bench --only train``: a whole train on one computer.

For each N of ``coaches`` (default 1, 2, 4, 8) one run on a private ROS domain: N nodes
(``ride_vibration_node`` at its default rates in namespaces ``/coach1`` … ``/coachN``), one
load generator process (:mod:`ride_vibration.ros.train_load`: every coach's speed at 50 Hz,
profile segments every 0.5 s and three IMUs at 200 Hz), one ``record`` of every topic of every
coach (inputs, outputs, /diagnostics) into a temporary bag, and in this process a probe that
takes every coach's ``carbody/accel/center`` (raw, polled, no executor). After the outputs of
every coach flow, ``warmup_s``, then a steady window of ``seconds``; figures ``train_N<n>_*``:

- ``node_cpu_percent``: each node's user + system CPU over the window, % of one core (its
  damping-estimate worker process not counted), and ``node_cpu_percent_max``;
- ``lag_median_ms``, ``lag_p99_ms``: over every coach's centre samples of the window, the
  middleware's reception time at the probe minus the sample's stamp (transport included, the
  probe's own scheduling not); ``lag_p99_worst_coach_ms``;
- ``gap_max_ms``: the longest interval between consecutive receptions of one coach's centre
  samples in the window (largest over the coaches);
- ``recorder_inputs_sent`` / ``_received`` / ``_lost``: the generator's messages (its own
  counts over the whole run) against the bag's count of each input topic; ``recorder_lost_on``
  names the topics that lost (the counts cover the whole run, the recorder's drain at the stop
  included); ``recorder_imu_missing_in_window``: holes in the bag's IMU stamps (a 5 ms grid)
  inside the window; ``recorder_outputs_probed`` / ``_missing``: centre, front and rear samples
  of every coach with the stamps the probe received in the window, and those the bag lacks;
- ``recorder_cpu_percent``, ``load_cpu_percent`` (the generator), ``unclean_exits`` (processes
  that did not exit 0 on SIGINT, or printed a traceback; ``nonzero_exits`` those of them that
  did not exit 0; ``unclean``: which, ``log:code``),
  ``load_average`` (1 min, at the end), ``meets_targets`` (TARGETS).

A table row per N goes to stderr as each run ends.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import pathlib
import re
import shutil
import signal
import struct
import sys
import tempfile
import time
from typing import Callable, Sequence

import numpy as np

from ride_vibration import topics
from ride_vibration.bench.common import cpu_seconds, join_ros_domain
from ride_vibration.processes import (python_module, requested_domain, ros_domain,
                                      ros_environment, start_process, stop_process)
from ride_vibration.ros.train_load import namespace

COACHES = (1, 2, 4, 8)
IMU_RATE = 200
#: The targets with four coaches on this 2-core machine (node alone: ``bench``'s node).
TARGETS = {'recorder_lost': 0, 'lag_p99_ms': 20.0, 'gap_max_ms': 100.0}
#: Longest wait for every coach's first output, s (N nodes start at once on two cores).
START_TIMEOUT_S = 180.0
POLL_S = 0.005
#: Each coach's topics the recorder records; the inputs are those the generator counts.
INPUTS = {topics.SPEED: 'speed', topics.PROFILE_SEGMENTS: 'profile_messages',
          **{topic: 'imu_samples' for topic in topics.IMU.values()}}
OUTPUTS = (*topics.ACCEL.values(), topics.UNCOVERED, topics.CHAINAGE, topics.RIDE_COMFORT,
           topics.SUSPENSION_HEALTH)
_TRACE = re.compile(r'Traceback|Exception ignored|terminate called')
_STAMP = struct.Struct('<iI')
ROW = ('coaches', 'node_cpu_percent_max', 'lag_median_ms', 'lag_p99_ms', 'gap_max_ms',
       'recorder_inputs_received', 'recorder_inputs_sent', 'recorder_imu_missing_in_window',
       'recorder_outputs_missing',
       'recorder_cpu_percent', 'load_cpu_percent', 'unclean_exits', 'load_average')


def _stamp_ns(data: bytes) -> int:
    """Return header.stamp of a CDR-encoded stamped message, ns (after the 4-byte header)."""
    sec, nsec = _STAMP.unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec


def _sent_by_generator(log: pathlib.Path) -> dict[str, dict[str, int]]:
    for line in reversed(log.read_text(errors='replace').splitlines()):
        if line.startswith('{') and 'train_load_sent' in line:
            return json.loads(line)['train_load_sent']
    raise RuntimeError(f'train bench: the load generator reported nothing ({log})')


class _Probe:
    """Every coach's carbody/accel/center, taken by polling (reception stamps of DDS)."""

    def __init__(self, context, coaches: int) -> None:
        import rclpy
        from geometry_msgs.msg import AccelStamped

        from ride_vibration.ros.conversions import ACCEL_QOS

        self.node = rclpy.create_node('ride_vibration_bench_train', context=context,
                                      start_parameter_services=False)
        self.subs = [self.node.create_subscription(
            AccelStamped, f'{namespace(k)}{topics.ACCEL["center"]}', lambda _: None,
            ACCEL_QOS, raw=True) for k in range(1, coaches + 1)]
        #: per coach: [(stamp ns, reception ns)] of the samples taken while measuring.
        self.samples: list[list[tuple[int, int]]] = [[] for _ in self.subs]
        self.seen = [0] * len(self.subs)
        self.measuring = False

    def poll(self) -> None:
        """Take what every subscription holds."""
        for k, sub in enumerate(self.subs):
            while True:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, True)
                if taken is None:
                    break
                data, info = taken
                self.seen[k] += 1
                if self.measuring:
                    self.samples[k].append((_stamp_ns(data), info['received_timestamp']))

    def close(self) -> None:
        """Destroy the probe's node."""
        self.node.destroy_node()


def _figures(probe: _Probe) -> dict[str, object]:
    """Return the lag and gap figures of the probe's window."""
    lags, p99s, gaps = [], [], []
    for samples in probe.samples:
        if len(samples) < 2:
            gaps.append(float('inf'))
            continue
        stamp, received = np.array(samples, dtype=np.int64).T
        lag = (received - stamp) / 1e6
        lags.append(lag)
        p99s.append(float(np.percentile(lag, 99)))
        gaps.append(float(np.diff(received).max()) / 1e6)
    pooled = np.concatenate(lags) if lags else np.empty(0)
    return {'lag_median_ms': round(float(np.median(pooled)), 2) if pooled.size else None,
            'lag_p99_ms': round(float(np.percentile(pooled, 99)), 2) if pooled.size else None,
            'lag_p99_worst_coach_ms': round(max(p99s), 2) if p99s else None,
            'gap_max_ms': round(max(gaps), 1)}


def _grid_holes(stamps: np.ndarray, start: int, end: int) -> int:
    """Return the IMU samples missing between ``start`` and ``end`` (ns) of a 1/IMU_RATE grid."""
    inside = np.unique(stamps[(stamps >= start) & (stamps <= end)])
    steps = np.rint(np.diff(inside) * IMU_RATE / 1e9).astype(np.int64)
    return int(np.sum(steps - 1))


def _recorded(bag_dir: pathlib.Path, probe: _Probe,
              sent: dict[str, dict[str, int]]) -> dict[str, object]:
    """Return the recorder's figures: its bag against the generator's counts and the probe."""
    from ride_vibration.bag.reader import open_bag

    lost_on, sent_total, received_total, probed, missing, imu_missing = [], 0, 0, 0, 0, 0
    with open_bag(bag_dir, recover=False) as bag:
        for k, samples in enumerate(probe.samples, start=1):
            counts = sent.get(namespace(k), {})
            for topic, key in INPUTS.items():
                name = f'{namespace(k)}{topic}'
                info = bag.topics.get(name)
                got = info.count if info is not None else 0
                sent_total += counts.get(key, 0)
                received_total += got
                if got != counts.get(key, 0):
                    lost_on.append(f'{name}={counts.get(key, 0) - got}')
            stamps = np.unique(np.array([s for s, _ in samples], dtype=np.int64))
            for topic in topics.IMU.values():
                name = f'{namespace(k)}{topic}'
                if stamps.size and name in bag.topics:
                    imu_missing += _grid_holes(bag.read_arrays(name, ['header.stamp'])[
                        'header.stamp'], stamps[0], stamps[-1])
            for topic in topics.ACCEL.values():
                name = f'{namespace(k)}{topic}'
                held = bag.read_arrays(name, ['header.stamp'])['header.stamp'] \
                    if name in bag.topics else np.empty(0, np.int64)
                probed += stamps.size
                missing += int(np.setdiff1d(stamps, held).size)
    return {'recorder_inputs_sent': sent_total, 'recorder_inputs_received': received_total,
            'recorder_lost': sent_total - received_total,
            'recorder_lost_on': ' '.join(lost_on) or 'none',
            'recorder_imu_missing_in_window': imu_missing,
            'recorder_outputs_probed': probed, 'recorder_outputs_missing': missing}


def _stop_all(procs: Sequence, logs: Sequence[pathlib.Path]) -> list[tuple[str, int]]:
    """SIGINT every process at once, wait for each; return (log name, exit code) of the unclean."""
    for proc in procs:
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGINT)
    unclean = []
    for proc, log in zip(procs, logs):
        code, _, _ = stop_process(proc, signal.SIGINT, timeout=30.0)
        text = log.read_text(errors='replace')
        if code != 0 or _TRACE.search(text):
            unclean.append((log.stem, code))
            tail = '\n  '.join(text.strip().splitlines()[-6:])
            sys.stderr.write(f'train bench: {log.stem} exited {code}; its log ends:\n  {tail}\n')
    return unclean


def _commands(coaches: int, bag_dir: pathlib.Path) -> tuple[list[str], list[list[str]]]:
    """Return the names and command lines of the recorder, the generator and the nodes."""
    wanted = [f'{namespace(k)}{t}' for k in range(1, coaches + 1) for t in (*INPUTS, *OUTPUTS)]
    names = ['record', 'train_load', *(f'node{k}' for k in range(1, coaches + 1))]
    commands = [
        python_module('ride_vibration.ros.recorder', '--out', str(bag_dir), '--topics',
                      *wanted, topics.DIAGNOSTICS),
        python_module('ride_vibration.ros.train_load', str(coaches), '--imu-rate',
                      str(IMU_RATE), '--subscribers', '2'),
        *(python_module('ride_vibration.ros.node', '--ros-args', '-r',
                        f'__ns:={namespace(k)}') for k in range(1, coaches + 1))]
    return names, commands


def _spin(probe: _Probe, names: Sequence[str], procs: Sequence, where: pathlib.Path,
          until: float, condition: Callable[[], bool] = lambda: False) -> None:
    """Poll the probe until ``until`` or ``condition``; a process that exits is an error."""
    while time.monotonic() < until and not condition():
        probe.poll()
        dead = [n for n, p in zip(names, procs) if p.poll() is not None]
        if dead:
            raise RuntimeError(f'train bench: {", ".join(dead)} exited early (logs '
                               f'in {where})')
        time.sleep(POLL_S)


def _stop_train(procs: Sequence, logs: Sequence[pathlib.Path]) -> tuple[dict, list]:
    """Stop the train; return the generator's counts and the unclean exits."""
    recorder, load, nodes = procs[0], procs[1], procs[2:]
    # The generator first (its counts), then the nodes, last the recorder (it drains).
    unclean = _stop_all([load], logs[1:2])
    sent = _sent_by_generator(logs[1])
    unclean += _stop_all(nodes, logs[2:])
    unclean += _stop_all([recorder], logs[:1])
    return sent, unclean


def _meets_targets(figures: dict[str, object]) -> bool:
    """Return whether a run's figures meet TARGETS (and no output is missing)."""
    return bool(
        figures['recorder_lost'] <= TARGETS['recorder_lost']
        and figures['recorder_outputs_missing'] == 0
        and figures['lag_p99_ms'] is not None
        and figures['lag_p99_ms'] <= TARGETS['lag_p99_ms']
        and figures['gap_max_ms'] <= TARGETS['gap_max_ms'])


def run_train(coaches: int, seconds: float, warmup_s: float, context,
              env: dict[str, str], where: pathlib.Path) -> dict[str, object]:
    """Run one train of ``coaches`` coaches; return its figures (see the module doc)."""
    bag_dir = where / f'bag{coaches}'
    names, commands = _commands(coaches, bag_dir)
    logs = [where / f'{name}-{coaches}.log' for name in names]
    procs = []
    probe = _Probe(context, coaches)
    try:
        for command, log in zip(commands, logs):
            procs.append(start_process(command, env, log=log))
        recorder, load, nodes = procs[0], procs[1], procs[2:]
        spin = functools.partial(_spin, probe, names, procs, where)
        spin(time.monotonic() + START_TIMEOUT_S, lambda: all(probe.seen))
        if not all(probe.seen):
            raise RuntimeError(f'train bench: no output from every coach within '
                               f'{START_TIMEOUT_S:g} s (logs in {where})')
        spin(time.monotonic() + warmup_s)
        watched = [*nodes, recorder, load]
        cpu0, t0 = [cpu_seconds(p.pid) for p in watched], time.monotonic()
        probe.measuring = True
        spin(t0 + seconds)
        cpu1, t1 = [cpu_seconds(p.pid) for p in watched], time.monotonic()
        probe.measuring = False
        cpu = [round(100.0 * (b - a) / (t1 - t0), 1) for a, b in zip(cpu0, cpu1)]
        sent, unclean = _stop_train(procs, logs)
        figures = {'coaches': coaches, 'node_cpu_percent': cpu[:coaches],
                   'node_cpu_percent_max': max(cpu[:coaches]), **_figures(probe),
                   **_recorded(bag_dir, probe, sent),
                   'recorder_cpu_percent': cpu[coaches], 'load_cpu_percent': cpu[coaches + 1],
                   'unclean_exits': len(unclean),
                   'nonzero_exits': sum(code != 0 for _, code in unclean),
                   'unclean': ' '.join(f'{name}:{code}' for name, code in unclean) or 'none',
                   'seconds': round(t1 - t0, 1),
                   'load_average': round(os.getloadavg()[0], 2)}
    finally:  # after a failure, whatever still runs
        alive = [(proc, log) for proc, log in zip(procs, logs) if proc.poll() is None]
        if alive:
            _stop_all(*zip(*alive))
        probe.close()
    figures['meets_targets'] = _meets_targets(figures)
    return figures


def _row(figures: dict[str, object]) -> str:
    return ' '.join(f'{figures[key]!s:>{len(key)}}' for key in ROW)


def bench_train(coaches: Sequence[int] = COACHES, seconds: float = 20.0,
                warmup_s: float = 5.0) -> dict[str, object]:
    """Return the figures of a train of each length in ``coaches`` (see the module doc)."""
    import rclpy

    figures: dict[str, object] = {}
    where = pathlib.Path(tempfile.mkdtemp(prefix='ride_vibration_train_'))
    try:
        with ros_domain(requested_domain()) as domain:
            env = ros_environment(domain, where / 'ros_log')
            join_ros_domain(env)
            context = rclpy.Context()
            rclpy.init(context=context)
            sys.stderr.write(' '.join(ROW) + '\n')
            try:
                for n in coaches:
                    row = run_train(n, seconds, warmup_s, context, env, where)
                    sys.stderr.write(_row(row) + '\n')
                    figures.update({f'train_N{n}_{k}': v for k, v in row.items()
                                    if k != 'coaches'})
            finally:
                rclpy.try_shutdown(context=context)
    except BaseException:
        sys.stderr.write(f'train bench: logs kept in {where}\n')
        raise
    shutil.rmtree(where, ignore_errors=True)
    return figures
