"""
Bench of ``track_server``: its CPU while serving a 100-km survey at 200 km/h.

``bench_track_server()`` starts ``track_server`` on a written 100-km survey and, as the peer,
``telemetry_sim`` publishing segments of its synthetic profile at the same speed and segment
period (the same job without a file), on a private ROS domain; the bench process publishes
the ``chainage`` a node at 200 km/h would (20 Hz). Figures over a steady window:
``track_server_cpu_percent`` (target ≤ 5 % of one core) and ``telemetry_sim_cpu_percent``.
"""

from __future__ import annotations

import os
import pathlib
import tempfile
import time

from ride_vibration.bench.common import cpu_seconds, join_ros_domain
from ride_vibration.bench.track import write_survey
from ride_vibration.processes import (python_module, requested_domain, ros_domain,
                                      ros_environment, start_process, stop_process)

SPEED = 200.0 / 3.6
TARGET_CPU_PERCENT = 5.0


def _start(env: dict[str, str], survey: pathlib.Path) -> tuple:
    """Start track_server on ``survey`` and its peer telemetry_sim; return both processes."""
    server = start_process(python_module(
        'ride_vibration.ros.track_server', '--ros-args', '-p', f'track_file:={survey}',
        '-p', 'chainage_origin:=100.0'), env)
    peer = start_process(python_module(
        'ride_vibration.ros.telemetry_sim', '--ros-args', '-p', f'speed:={SPEED}',
        '-p', 'wait_for_subscriber:=false', '-r', 'speed:=peer/speed',
        '-r', 'track/vertical_profile:=peer/track/vertical_profile'), env)
    return server, peer


def _chainage_source(context):
    """Return a node publishing at 20 Hz the chainage of a train at SPEED, and its publisher."""
    import rclpy
    from geometry_msgs.msg import PointStamped

    from ride_vibration import topics
    from ride_vibration.ros.conversions import point_from_sample

    probe = rclpy.create_node('ride_vibration_bench_track', context=context)
    pub = probe.create_publisher(PointStamped, topics.ros_name(topics.CHAINAGE), 10)
    t_start = time.monotonic()

    def send() -> None:
        now = probe.get_clock().now().nanoseconds
        pub.publish(point_from_sample(now, 100.0 + SPEED * (time.monotonic() - t_start),
                                      0.0))
    probe.create_timer(0.05, send)
    return probe, pub


def _cpu_percent(executor, pub, server, peer, duration_s: float,
                 warmup_s: float) -> tuple[float, float, float]:
    """Spin until the server subscribes, warm up, measure; return both CPU % and the window."""
    deadline = time.monotonic() + 60.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    if pub.get_subscription_count() == 0:
        raise RuntimeError('track_server did not subscribe to chainage within 60 s')
    end = time.monotonic() + warmup_s
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    cpu = (cpu_seconds(server.pid), cpu_seconds(peer.pid))
    t0 = time.monotonic()
    while time.monotonic() - t0 < duration_s:
        executor.spin_once(timeout_sec=0.05)
    elapsed = time.monotonic() - t0
    server_pct = 100.0 * (cpu_seconds(server.pid) - cpu[0]) / elapsed
    peer_pct = 100.0 * (cpu_seconds(peer.pid) - cpu[1]) / elapsed
    return server_pct, peer_pct, elapsed


def bench_track_server(duration_s: float = 10.0, warmup_s: float = 3.0) -> dict:
    """Run the server and its peer and return their CPU (see the module docstring)."""
    import rclpy

    with tempfile.TemporaryDirectory(prefix='ride_vibration_bench_') as tmp, \
            ros_domain(requested_domain()) as domain:
        survey = pathlib.Path(tmp) / 'line.csv'
        write_survey(survey, 100_000.0)
        env = ros_environment(domain, tmp)
        join_ros_domain(env)
        server, peer = _start(env, survey)
        context = rclpy.Context()
        rclpy.init(context=context)
        probe, pub = _chainage_source(context)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(probe)
        try:
            server_pct, peer_pct, elapsed = _cpu_percent(executor, pub, server, peer,
                                                         duration_s, warmup_s)
        finally:
            stop_process(server)
            stop_process(peer)
            executor.shutdown()
            probe.destroy_node()
            rclpy.try_shutdown(context=context)
    return {'track_server_cpu_percent': round(server_pct, 2),
            'telemetry_sim_cpu_percent': round(peer_pct, 2),
            'track_server_bench_seconds': round(elapsed, 1),
            'track_server_bench_load_average': round(os.getloadavg()[0], 2),
            'track_server_meets_target': bool(server_pct <= TARGET_CPU_PERCENT)}


if __name__ == '__main__':
    import json
    print(json.dumps(bench_track_server()))
