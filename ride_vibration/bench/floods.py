"""
``ride-vibration bench --only floods``: the node's output cadence under floods of its inputs.

Each run starts a real node process (its /diagnostics every 0.5 s), a stall witness
(:mod:`ride_vibration.stall_witness`) and, in this process, a subscriber of
``carbody/accel/center`` and steady inputs (a stored profile, speed at 50 Hz); once the
outputs flow, one flood of :mod:`ride_vibration.ros.flooder` (the cases of the flood tests):
``speed`` (10⁵ messages at once, the flooder then the one speed source), ``points`` (10⁵
single profile samples), ``clouds`` (60 clouds of 20 000 samples, five a second). Per run,
from the flood's start until 1 s after its end:

- ``gap_ms``: the longest output gap at the subscriber (arrival times); ``written_gap_ms``
  and ``received_gap_ms`` the same gap in the middleware's own stamps of each sample (the
  node's write, the subscriber's reception): where the time went, writer or transport;
- ``lag_ms``: the node's own ``lag_max_ms`` ('model and clock'; taken after each tick's
  publishing, so a publish that blocks shows in it, a late tick that then catches up not);
- ``restarts``: model restarts (``clock_jumps_forward``); ``clock_step_ms``: the largest
  step of the system clock against the monotonic one (a clock sync: the node restarts its
  model on it, and the write stamps are taken back to the monotonic clock); ``witness_ms``:
  the witness's longest stall;
- ``gap_running_ms``, ``gap_runnable_ms``, ``gap_blocked_ms``: how the node's main thread
  spent the longest gap between two writes (``/proc/PID/schedstat``): its own work, waiting
  for a core, blocked in a call; ``blocked_ms`` the longest blocked time over every gap
  between writes above STALL_BEYOND_S; ``load_average``: the machine's (1 min) at the end.

A **stall** is an output gap more than STALL_BEYOND_S longer than the witness's longest
(``writer_stall``: the same in the write stamps; ``blocked_stall``: more than STALL_BEYOND_S
blocked in a call). The witness sleeps, and a sleeper wakes at once on a loaded machine where
a busy process waits its turn for a core: ``gap_runnable_ms`` says how much of a stall was the
machine's load. The middleware's configuration is the one of this process's environment
(``FASTRTPS_DEFAULT_PROFILES_FILE``, ``RMW_FASTRTPS_PUBLICATION_MODE``...): every process of a
run inherits it.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import tempfile
import time
from typing import Callable, Sequence

import numpy as np

from ride_vibration.bench.common import join_ros_domain
from ride_vibration.processes import (python_module, requested_domain, ros_domain,
                                      ros_environment, start_process, stop_process)
from ride_vibration.stall_witness import StallWitness

#: An output gap this much longer than the witness's longest stall is the node's own stall.
STALL_BEYOND_S = 0.05
SPEED = 30.0
FLOOD = 100_000
CLOUDS = 60
#: Period of the samples of the node's scheduler statistics, s.
SCHED_PERIOD_S = 0.01
#: flood -> the node's parameters for it (those of the flood tests).
NODE_PARAMETERS = {'speed': (), 'points': ('profile_max_length:=2000.0',),
                   'clouds': ('profile_max_length:=500.0', 'profile_resolution:=0.05')}
FLOODS = tuple(NODE_PARAMETERS)
#: Environment variables that configure the middleware, reported with the figures.
MIDDLEWARE_ENV = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'RMW_FASTRTPS_PUBLICATION_MODE',
                  'FASTDDS_BUILTIN_TRANSPORTS', 'RMW_FASTRTPS_USE_QOS_FROM_XML')


class _Run:
    """One run's node, witness and in-process subscriber with its steady inputs."""

    def __init__(self, context, env: dict[str, str], flood: str) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import AccelStamped, TwistStamped
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import PointCloud2

        from ride_vibration.ros.conversions import ACCEL_QOS, twist_from_speed, values_of

        self.env, self.flood = env, flood
        self.witness = StallWitness(env)
        parameters = [arg for p in ('diagnostics_period:=0.5', *NODE_PARAMETERS[flood])
                      for arg in ('-p', p)]
        self.node = start_process(python_module('ride_vibration.ros.node', '--ros-args',
                                                *parameters), env)
        self.probe = rclpy.create_node('ride_vibration_bench_floods', context=context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=context)
        self.executor.add_node(self.probe)
        self.arrivals: list[float] = []
        self.written: list[int] = []
        self.received: list[int] = []
        self.diagnostics: list[dict[str, dict[str, str]]] = []
        self.outputs = self.probe.create_subscription(
            AccelStamped, 'carbody/accel/center', self._on_output, ACCEL_QOS)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', lambda msg: (
            self.diagnostics.append({s.name.split(': ', 1)[-1]: values_of(s)
                                     for s in msg.status})), 50)
        self.sched: list[tuple[int, int, int, int]] = []
        self.probe.create_timer(SCHED_PERIOD_S, self._note_sched)
        self.cloud_pub = self.probe.create_publisher(PointCloud2, 'track/vertical_profile', 50)
        self.publishers = [self.cloud_pub]
        if flood != 'speed':  # else the flooder is the one speed source
            speed_pub = self.probe.create_publisher(TwistStamped, 'speed', 100)
            self.probe.create_timer(0.02, lambda: speed_pub.publish(serialize_message(
                twist_from_speed(time.time_ns(), SPEED))))
            self.publishers.append(speed_pub)

    def _on_output(self, msg, info: dict) -> None:
        self.arrivals.append(time.monotonic())
        self.written.append(info['source_timestamp'])
        self.received.append(info['received_timestamp'])

    def _note_sched(self) -> None:
        try:
            with open(f'/proc/{self.node.pid}/schedstat') as handle:
                run_ns, wait_ns = handle.read().split()[:2]
        except (FileNotFoundError, ProcessLookupError, ValueError):
            return
        self.sched.append((time.monotonic_ns(), time.time_ns(), int(run_ns), int(wait_ns)))

    def gap_breakdown(self, start: int, end: int) -> tuple[float, float, float]:
        """
        Return how the node's main thread spent [start, end] (monotonic ns), in ms.

        Running, runnable, neither: from the samples of /proc/PID/schedstat just outside the
        interval (so it is a little longer than the gap). Running: the node's own work;
        runnable: waiting for a core (the machine's load); neither: blocked in a call (a lock,
        a write, a sleep).
        """
        times = np.array([t for t, _, _, _ in self.sched])
        i, j = np.searchsorted(times, start, 'right') - 1, np.searchsorted(times, end)
        if i < 0 or j >= times.size:
            return (float('nan'),) * 3
        (t0, _, run0, wait0), (t1, _, run1, wait1) = self.sched[i], self.sched[j]
        run, wait = (run1 - run0) / 1e6, (wait1 - wait0) / 1e6
        return run, wait, (t1 - t0) / 1e6 - run - wait

    def monotonic(self, stamps: Sequence[int]) -> tuple[np.ndarray, float]:
        """
        Return system-clock ``stamps`` (ns) on the monotonic clock, and its largest step, ms.

        The middleware stamps a sample with the system clock, which a virtual machine's clock
        sync sometimes steps by seconds (the node then restarts its model): a step is no gap.
        """
        samples = np.array([(mono, real) for mono, real, _, _ in self.sched], dtype=np.int64)
        if not samples.size:
            return np.asarray(stamps, dtype=np.int64), 0.0
        offset = samples[:, 1] - samples[:, 0]
        index = np.clip(np.searchsorted(samples[:, 1], stamps, 'right') - 1, 0, None)
        step = float(np.abs(np.diff(offset)).max()) / 1e6 if offset.size > 1 else 0.0
        return np.asarray(stamps, dtype=np.int64) - offset[index], step

    def spin_until(self, condition: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin until ``condition()``; raise after ``timeout`` s or if the node died."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline or self.node.poll() is not None:
                raise RuntimeError(f'floods bench: no {what} within {timeout:g} s')
            self.executor.spin_once(timeout_sec=0.02)

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def value(self, status: str, key: str, default: float = 0.0) -> float:
        """Return the latest /diagnostics value ``key`` of ``status``."""
        for entry in reversed(self.diagnostics):
            if status in entry:
                return float(entry[status].get(key, default))
        return default

    def store_profile(self) -> None:
        """Wait for the node, store a profile covering the whole run (re-sent until stored)."""
        from ride_vibration.ros.conversions import cloud_from_profile
        from ride_vibration.track.profile import synthesize_profile
        from ride_vibration.track.spectra import track_spectrum

        self.spin_until(lambda: all(p.get_subscription_count() for p in self.publishers)
                        and self.outputs.get_publisher_count(), 60.0, 'match')
        chainage, eta = synthesize_profile(track_spectrum('ore-good'), 1500.0, 0.25, seed=4,
                                           start_m=-30.0)
        cloud = cloud_from_profile(0, chainage, eta)
        deadline = time.monotonic() + 30.0
        while self.value('track profile input', 'accepted') < chainage.size:
            if time.monotonic() > deadline:
                raise RuntimeError('floods bench: the node did not store the profile')
            self.cloud_pub.publish(cloud)
            self.spin_for(1.0)

    def flooder(self, *args: str):
        """Start the flooder with ``args``."""
        return start_process(python_module('ride_vibration.ros.flooder', self.flood, *args),
                             self.env)

    def measure(self) -> dict[str, float]:
        """Run the flood; return the run's figures."""
        flooder = self.flooder(str(FLOOD), '--before', '3', '--after', '2') \
            if self.flood == 'speed' else None
        self.spin_until(lambda: len(self.arrivals) >= 400, 60.0, 'steady output')
        self.spin_for(1.0)
        first, n_diag = len(self.arrivals), len(self.diagnostics)
        restarts = self.value('model and clock', 'clock_jumps_forward')
        here = self.value('model and clock', 'chainage_m')
        if self.flood == 'points':
            flooder = self.flooder(str(FLOOD), '--from', str(here + 20.0),
                                   '--to', str(here + 400.0))
        elif self.flood == 'clouds':
            flooder = self.flooder(str(CLOUDS), '--from', str(here), '--to', str(here + 480.0))
        try:
            self.spin_until(lambda: flooder.poll() is not None, 120.0, 'end of the flood')
        finally:
            code, out, err = stop_process(flooder, signal.SIGKILL)
        if code != 0:
            raise RuntimeError(f'floods bench: the flooder failed ({code}): {err.strip()}')
        self.spin_for(1.0)
        gaps = np.diff(self.arrivals[first:])
        stamps, step = self.monotonic(self.written[first:])
        written = np.diff(stamps) / 1e6
        received = np.diff(self.monotonic(self.received[first:])[0]) / 1e6
        breakdown = {int(k): self.gap_breakdown(stamps[k], stamps[k + 1])
                     for k in np.flatnonzero(written > 1e3 * STALL_BEYOND_S)}
        run, wait, blocked = breakdown.get(int(np.argmax(written)) if written.size else -1,
                                           (0.0, 0.0, 0.0))
        lags = [float(entry['model and clock']['lag_max_ms'])
                for entry in self.diagnostics[n_diag:] if 'model and clock' in entry]
        return {'gap_ms': 1e3 * float(gaps.max()) if gaps.size else float('inf'),
                'written_gap_ms': float(written.max()) if written.size else float('inf'),
                'received_gap_ms': float(received.max()) if received.size else float('inf'),
                'lag_ms': max(lags, default=float('nan')),
                'gap_running_ms': run, 'gap_runnable_ms': wait, 'gap_blocked_ms': blocked,
                'blocked_ms': max((b for _, _, b in breakdown.values() if b == b),
                                  default=0.0),
                'clock_step_ms': step,
                'restarts': self.value('model and clock', 'clock_jumps_forward') - restarts,
                'flood_s': float(json.loads(out.strip().splitlines()[-1])['flood_s'])}

    def close(self) -> tuple[int, str, float]:
        """Stop the node and the witness; return (node exit code, its stderr, witness s)."""
        code, _, err = stop_process(self.node, signal.SIGINT)
        self.executor.shutdown()
        self.probe.destroy_node()
        return code, err, self.witness.stop()


def run_once(context, env: dict[str, str], flood: str) -> dict[str, float]:
    """Run one flood against a fresh node; return its figures (see the module doc)."""
    run = _Run(context, env, flood)
    try:
        run.store_profile()
        figures = run.measure()
    finally:
        code, err, witness_s = run.close()
    figures['witness_ms'] = 1e3 * witness_s
    figures['load_average'] = os.getloadavg()[0]
    beyond = 1e3 * STALL_BEYOND_S + figures['witness_ms']
    figures['stall'] = figures['gap_ms'] > beyond
    figures['writer_stall'] = figures['written_gap_ms'] > beyond
    figures['blocked_stall'] = figures['blocked_ms'] > 1e3 * STALL_BEYOND_S
    figures['unclean_stop'] = code != 0 or 'Traceback' in err
    return figures


def summary(flood: str, runs: Sequence[dict[str, float]]) -> dict[str, object]:
    """Return the distribution figures of one flood's runs, keys ``floods_<flood>_*``."""
    out: dict[str, object] = {f'floods_{flood}_runs': len(runs)}
    for kind in ('', 'writer_', 'blocked_'):
        out[f'floods_{flood}_{kind}stalls'] = sum(bool(r[f'{kind}stall']) for r in runs)
    for key in ('gap_ms', 'written_gap_ms', 'received_gap_ms', 'lag_ms', 'witness_ms',
                'gap_running_ms', 'gap_runnable_ms', 'gap_blocked_ms', 'blocked_ms',
                'clock_step_ms', 'load_average'):
        values = np.array([r[key] for r in runs], dtype=float)
        out[f'floods_{flood}_{key}_median'] = round(float(np.median(values)), 1)
        out[f'floods_{flood}_{key}_p90'] = round(float(np.percentile(values, 90)), 1)
        out[f'floods_{flood}_{key}_max'] = round(float(values.max()), 1)
    out[f'floods_{flood}_restarts'] = int(sum(r['restarts'] for r in runs))
    out[f'floods_{flood}_unclean_stops'] = sum(bool(r['unclean_stop']) for r in runs)
    out[f'floods_{flood}_flood_s_median'] = round(float(np.median([r['flood_s']
                                                                   for r in runs])), 2)
    return out


def bench_floods(runs: int = 10, floods: Sequence[str] = FLOODS) -> dict[str, object]:
    """Return each flood's figures over ``runs`` runs (a line per run on stderr)."""
    import rclpy

    figures: dict[str, object] = {
        'floods_middleware': ' '.join(f'{k}={os.environ[k]}' for k in MIDDLEWARE_ENV
                                      if k in os.environ) or 'default'}
    with tempfile.TemporaryDirectory(prefix='ride_vibration_floods_') as log_dir, \
            ros_domain(requested_domain()) as domain:
        env = ros_environment(domain, log_dir)
        join_ros_domain(env)
        context = rclpy.Context()
        rclpy.init(context=context)
        try:
            for flood in floods:
                done = []
                for index in range(runs):
                    done.append(run_once(context, env, flood))
                    sys.stderr.write(f'floods {flood} {index + 1}/{runs}: ' + ' '.join(
                        f'{k}={v:.1f}' if isinstance(v, float) else f'{k}={v}'
                        for k, v in done[-1].items()) + '\n')
                figures.update(summary(flood, done))
        finally:
            rclpy.try_shutdown(context=context)
    return figures
