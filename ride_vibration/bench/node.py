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
(carbody/imu/*, issue 10; figures prefixed ``imu3x200hz_``, targets IMU_TARGETS; its
``inputs_dropped`` counts the IMU samples too; the health monitor warms up in 10 s so that
its damping estimate runs inside the window).

Run it as ``python -m ride_vibration.ros.bench`` (prints JSON) or ``ride-vibration bench``.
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
from ride_vibration.processes import (python_module, requested_domain, ros_domain,
                                      ros_environment, start_process, stop_process)

SPEED = 200.0 / 3.6
PROFILE_RATE_HZ = 500.0
#: Issue 11's targets (this 2-core shared machine: compare with a peer run beside it).
TARGETS = {'node_cpu_percent': 15.0, 'lag_p99_ms': 10.0, 'inputs_dropped': 0}
#: Issue 10's targets with three IMUs at 200 Hz beside today's inputs.
IMU_TARGETS = {'node_cpu_percent': 30.0, 'lag_p99_ms': 20.0, 'inputs_dropped': 0}
IMU_VARIANT_RATE = 200


def cpu_seconds(pid: int) -> float:
    """Return the user + system CPU time of a process, s (Linux /proc)."""
    with open(f'/proc/{pid}/stat') as handle:
        fields = handle.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def bench_node(duration_s: float = 20.0, warmup_s: float = 3.0,
               tick_rate: float = 100.0, imu_rate: int = 0) -> dict:
    """Run the node against the simulator and return the figures (see the module doc)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import AccelStamped

    from ride_vibration import topics
    from ride_vibration.ros.conversions import ACCEL_QOS, STATUS_QOS, stamp_to_ns, values_of

    with tempfile.TemporaryDirectory(prefix='ride_vibration_bench_') as log_dir, \
            ros_domain(requested_domain()) as domain:
        env = ros_environment(domain, log_dir)
        for key in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID', 'ROS_LOG_DIR'):
            os.environ[key] = env[key]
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
        context = rclpy.Context()
        rclpy.init(context=context)
        probe = rclpy.create_node('ride_vibration_bench', context=context)
        lags: list[float] = []
        diagnostics: list[dict[str, dict[str, str]]] = []
        measuring = [False]

        def on_accel(msg: AccelStamped) -> None:
            if measuring[0]:
                now = probe.get_clock().now().nanoseconds
                lags.append((now - stamp_to_ns(msg.header.stamp)) / 1e6)

        def on_diag(msg: DiagnosticArray) -> None:
            diagnostics.append({s.name.split(': ', 1)[-1]: values_of(s) for s in msg.status})

        probe.create_subscription(AccelStamped, topics.ros_name(topics.ACCEL['center']),
                                  on_accel, ACCEL_QOS)
        probe.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, STATUS_QOS)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(probe)
        result: dict = {}
        try:
            deadline = time.monotonic() + 60.0
            first = None
            while time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
                if node.poll() is not None or sim.poll() is not None:
                    raise RuntimeError('a bench process exited early')
                if diagnostics and diagnostics[-1].get('model and clock', {}).get(
                        'outputs', '0') != '0':
                    first = first or time.monotonic()
                    if time.monotonic() - first >= warmup_s:
                        break
            else:
                raise RuntimeError('the node produced no output within 60 s')
            cpu0, t0 = cpu_seconds(node.pid), time.monotonic()
            n_measured = len(diagnostics) + 1
            measuring[0] = True
            while time.monotonic() - t0 < duration_s:
                executor.spin_once(timeout_sec=0.05)
            cpu1, t1 = cpu_seconds(node.pid), time.monotonic()
            measuring[0] = False
            _, sim_out, _ = stop_process(sim)
            sent = {}
            for line in sim_out.splitlines():
                if line.startswith('{'):
                    sent = json.loads(line).get('telemetry_sim_sent', {})
            # The node's counts one diagnostics period after the simulator stopped.
            n_diag = len(diagnostics)
            wait_until = time.monotonic() + 5.0
            while len(diagnostics) < n_diag + 2 and time.monotonic() < wait_until:
                executor.spin_once(timeout_sec=0.05)
            last = diagnostics[-1]
            received_speed = int(last['speed input']['received'])
            received_profile = int(last['track profile input']['received'])
            dropped = (sent.get('speed', 0) - received_speed
                       + sent.get('profile_samples', 0) - received_profile)
            if imu_rate:  # three IMUs: each sent imu_samples messages
                imus = last.get('measured inputs', {})
                dropped += 3 * sent.get('imu_samples', 0) - sum(
                    int(imus.get(f'{point}_received', 0)) for point in topics.IMU)
            lag = np.asarray(lags)
            # The node's own view, per diagnostics period inside the measured window.
            window = [d['model and clock'] for d in diagnostics[n_measured:n_diag]
                      if 'model and clock' in d]
            self_median = [float(v['lag_median_ms']) for v in window] or [math.nan]
            self_p99 = [float(v['lag_p99_ms']) for v in window] or [math.nan]
            result = {
                'node_cpu_percent': round(100.0 * (cpu1 - cpu0) / (t1 - t0), 1),
                'lag_median_ms': round(float(np.median(lag)), 2) if lag.size else None,
                'lag_p99_ms': round(float(np.percentile(lag, 99)), 2) if lag.size else None,
                'inputs_dropped': int(dropped),
                'node_samples_received': int(lag.size),
                'node_self_lag_median_ms': round(float(np.median(self_median)), 2),
                'node_self_lag_p99_ms': round(float(np.max(self_p99)), 2),
                'node_inputs_sent': (sent.get('speed', 0) + sent.get('profile_samples', 0)
                                     + 3 * sent.get('imu_samples', 0)),
                'node_bench_seconds': round(t1 - t0, 1),
                'node_bench_tick_rate_hz': tick_rate,
                'node_bench_load_average': round(os.getloadavg()[0], 2),
            }
            targets = IMU_TARGETS if imu_rate else TARGETS
            result['node_meets_targets'] = bool(
                result['node_cpu_percent'] <= targets['node_cpu_percent']
                and result['lag_p99_ms'] is not None
                and result['lag_p99_ms'] <= targets['lag_p99_ms'] and dropped <= 0)
        finally:
            stop_process(sim)
            stop_process(node)
            executor.shutdown()
            probe.destroy_node()
            rclpy.try_shutdown(context=context)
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
