"""
Bench of the live node: CPU, lag and dropped inputs with real processes over DDS.

``bench_node()`` starts ``ride_vibration_node`` (model 1 kHz, output 200 Hz) and
``telemetry_sim`` (speed at 50 Hz, one PointStamped profile sample per 0.111 m at 200 km/h,
i.e. 500 Hz) as separate processes on a private ROS domain (localhost only, temporary log
folder), subscribes to ``carbody/accel/center`` and ``/diagnostics`` itself, and measures over
a steady window:

- ``node_cpu_percent``: the node's user + system CPU time over the window, % of one core;
- ``lag_median_ms``, ``lag_p99_ms``: for each sample received, the clock at reception minus
  its stamp (model time), i.e. how far the newest prediction trails the clock, transport
  included;
- ``inputs_dropped``: speed and profile messages the simulator sent that the node never
  counted as received (read from the node's /diagnostics after the simulator stopped);
- ``node_self_lag_*``: the node's own measure of the same lag, taken right after each tick
  published (median of the per-period medians, worst per-period p99): without the tick wait
  and the bench process's own scheduling delays;
- ``node_*``: context (samples measured, the load average of
  this shared machine during the run, whether the targets of TARGETS were met).

``bench_node_variants()`` (the ``node`` group of ``ride-vibration bench``) runs it twice in
the same run: as above, then with telemetry_sim also publishing three IMUs at 200 Hz
(carbody/imu/*; figures prefixed ``imu3x200hz_``, targets IMU_TARGETS; its
``inputs_dropped`` counts the IMU samples too; the health monitor warms up in 10 s so that
its damping estimate runs inside the window).

Run it as ``python -m ride_vibration.bench.node`` (prints JSON) or ``ride-vibration bench``.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
from typing import Sequence

import numpy as np

from ride_vibration import strict_json
from ride_vibration.bench.common import cpu_seconds, join_ros_domain
from ride_vibration.processes import (python_module, requested_domain, ros_domain,
                                      ros_environment, start_process, stop_process)

SPEED = 200.0 / 3.6
PROFILE_RATE_HZ = 500.0
#: The node's targets (this 2-core shared machine: compare with a peer run beside it).
TARGETS = {'node_cpu_percent': 15.0, 'lag_p99_ms': 10.0, 'inputs_dropped': 0}
#: The targets with three IMUs at 200 Hz beside the other inputs.
IMU_TARGETS = {'node_cpu_percent': 30.0, 'lag_p99_ms': 20.0, 'inputs_dropped': 0}
IMU_VARIANT_RATE = 200


class _Probe:
    """The bench's own subscriber: each centre sample's lag while measuring, each /diagnostics."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import AccelStamped

        from ride_vibration import topics
        from ride_vibration.ros.conversions import ACCEL_QOS, STATUS_QOS, stamp_to_ns, values_of

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('ride_vibration_bench', context=self.context)
        self.lags: list[float] = []
        self.diagnostics: list[dict[str, dict[str, str]]] = []
        self.measuring = False

        def on_accel(msg: AccelStamped) -> None:
            if self.measuring:
                now = self.node.get_clock().now().nanoseconds
                self.lags.append((now - stamp_to_ns(msg.header.stamp)) / 1e6)

        def on_diag(msg: DiagnosticArray) -> None:
            self.diagnostics.append({s.name.split(': ', 1)[-1]: values_of(s)
                                     for s in msg.status})

        self.node.create_subscription(AccelStamped, topics.ros_name(topics.ACCEL['center']),
                                      on_accel, ACCEL_QOS)
        self.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, STATUS_QOS)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_once(self) -> None:
        """Take what arrived, waiting at most 50 ms."""
        self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        """Shut the probe's executor, node and context down."""
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _start(env: dict[str, str], tick_rate: float, imu_rate: int) -> tuple:
    """Start the node and telemetry_sim; return both processes."""
    # With IMUs the health monitor warms up in 10 s, so that its damping estimate (a
    # worker thread, ~1 s of CPU every 30 s of observation) falls inside the window.
    health = ('-p', 'health_min_observation:=10.0', '-p', 'health_window:=10.0') \
        if imu_rate else ()
    node = start_process(python_module(
        'ride_vibration.ros.node', '--ros-args', '-p', 'model_rate:=1000',
        '-p', 'output_rate:=200', '-p', f'tick_rate:={tick_rate}', *health), env)
    sim = start_process(python_module(
        'ride_vibration.ros.telemetry_sim', '--ros-args', '-p', f'speed:={SPEED}',
        '-p', 'speed_rate:=50.0', '-p', 'profile_form:=samples',
        '-p', f'profile_spacing:={SPEED / PROFILE_RATE_HZ}',
        '-p', 'profile_length:=5000.0', '-p', f'imu_rate:={imu_rate}'), env)
    return node, sim


def _warm_up(probe: _Probe, node, sim, warmup_s: float) -> None:
    """Spin until the node's diagnostics count outputs, then ``warmup_s`` more."""
    deadline = time.monotonic() + 60.0
    first = None
    while time.monotonic() < deadline:
        probe.spin_once()
        if node.poll() is not None or sim.poll() is not None:
            raise RuntimeError('a bench process exited early')
        if probe.diagnostics and probe.diagnostics[-1].get('model and clock', {}).get(
                'outputs', '0') != '0':
            first = first or time.monotonic()
            if time.monotonic() - first >= warmup_s:
                return
    raise RuntimeError('the node produced no output within 60 s')


def _sent(sim_out: str) -> dict[str, int]:
    """Return telemetry_sim's counts of what it sent, from its output."""
    sent = {}
    for line in sim_out.splitlines():
        if line.startswith('{'):
            sent = json.loads(line).get('telemetry_sim_sent', {})
    return sent


def _dropped(sent: dict[str, int], last: dict[str, dict[str, str]], imu_rate: int) -> int:
    """Return the inputs sent that the node's last diagnostics do not count as received."""
    from ride_vibration import topics

    received_speed = int(last['speed input']['received'])
    received_profile = int(last['track profile input']['received'])
    dropped = (sent.get('speed', 0) - received_speed
               + sent.get('profile_samples', 0) - received_profile)
    if imu_rate:  # three IMUs: each sent imu_samples messages
        imus = last.get('measured inputs', {})
        dropped += 3 * sent.get('imu_samples', 0) - sum(
            int(imus.get(f'{point}_received', 0)) for point in topics.IMU)
    return dropped


def _figures(probe: _Probe, window: list[dict[str, str]], sent: dict[str, int],
             dropped: int, cpu_percent: float, seconds: float) -> dict:
    """Return the run's figures, the targets aside, from the probe and the node's window."""
    lag = np.asarray(probe.lags)
    self_median = [float(v['lag_median_ms']) for v in window] or [math.nan]
    self_p99 = [float(v['lag_p99_ms']) for v in window] or [math.nan]
    return {
        'node_cpu_percent': cpu_percent,
        'lag_median_ms': round(float(np.median(lag)), 2) if lag.size else None,
        'lag_p99_ms': round(float(np.percentile(lag, 99)), 2) if lag.size else None,
        'inputs_dropped': int(dropped),
        'node_samples_received': int(lag.size),
        'node_self_lag_median_ms': round(float(np.median(self_median)), 2),
        'node_self_lag_p99_ms': round(float(np.max(self_p99)), 2),
        'node_inputs_sent': (sent.get('speed', 0) + sent.get('profile_samples', 0)
                             + 3 * sent.get('imu_samples', 0)),
        'node_bench_seconds': round(seconds, 1),
    }


def _measure(probe: _Probe, node, sim, duration_s: float, tick_rate: float,
             imu_rate: int) -> dict:
    """Measure the window, stop the simulator, read the node's counts; return the figures."""
    cpu0, t0 = cpu_seconds(node.pid), time.monotonic()
    n_measured = len(probe.diagnostics) + 1
    probe.measuring = True
    while time.monotonic() - t0 < duration_s:
        probe.spin_once()
    cpu1, t1 = cpu_seconds(node.pid), time.monotonic()
    probe.measuring = False
    sent = _sent(stop_process(sim)[1])
    # The node's counts one diagnostics period after the simulator stopped.
    n_diag = len(probe.diagnostics)
    wait_until = time.monotonic() + 5.0
    while len(probe.diagnostics) < n_diag + 2 and time.monotonic() < wait_until:
        probe.spin_once()
    dropped = _dropped(sent, probe.diagnostics[-1], imu_rate)
    # The node's own view, per diagnostics period inside the measured window.
    window = [d['model and clock'] for d in probe.diagnostics[n_measured:n_diag]
              if 'model and clock' in d]
    result = _figures(probe, window, sent, dropped,
                      round(100.0 * (cpu1 - cpu0) / (t1 - t0), 1), t1 - t0)
    result['node_bench_tick_rate_hz'] = tick_rate
    result['node_bench_load_average'] = round(os.getloadavg()[0], 2)
    targets = IMU_TARGETS if imu_rate else TARGETS
    result['node_meets_targets'] = bool(
        result['node_cpu_percent'] <= targets['node_cpu_percent']
        and result['lag_p99_ms'] is not None
        and result['lag_p99_ms'] <= targets['lag_p99_ms'] and dropped <= 0)
    return result


def bench_node(duration_s: float = 20.0, warmup_s: float = 3.0,
               tick_rate: float = 100.0, imu_rate: int = 0) -> dict:
    """Run the node against the simulator and return the figures (see the module doc)."""
    with tempfile.TemporaryDirectory(prefix='ride_vibration_bench_') as log_dir, \
            ros_domain(requested_domain()) as domain:
        env = ros_environment(domain, log_dir)
        join_ros_domain(env)
        node, sim = _start(env, tick_rate, imu_rate)
        probe = _Probe()
        try:
            _warm_up(probe, node, sim, warmup_s)
            result = _measure(probe, node, sim, duration_s, tick_rate, imu_rate)
        finally:
            stop_process(sim)
            stop_process(node)
            probe.close()
    return result


def bench_node_variants(duration_s: float = 20.0) -> dict:
    """Return the node's figures without IMUs, then with three at 200 Hz (same run)."""
    plain = bench_node(duration_s)
    with_imus = bench_node(duration_s, imu_rate=IMU_VARIANT_RATE)
    return {**plain, **{f'imu3x{IMU_VARIANT_RATE}hz_{key}': value
                        for key, value in with_imus.items()}}


def main(argv: Sequence[str] | None = None) -> int:
    """Print the bench figures as JSON."""
    import argparse
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=20.0, help='measured seconds')
    parser.add_argument('--tick-rate', type=float, default=100.0, help='node tick rate, Hz')
    parser.add_argument('--imu-rate', type=int, default=0,
                        help='telemetry_sim also publishes three IMUs at this rate, Hz')
    args = parser.parse_args(argv)
    sys.stdout.write(strict_json.dumps(bench_node(args.duration, tick_rate=args.tick_rate,
                                                  imu_rate=args.imu_rate)))
    sys.stdout.write('\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
