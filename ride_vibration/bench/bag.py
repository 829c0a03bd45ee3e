"""Bag I/O benchmark: write paths against rosbags' writer, columnar read of an hour of data."""

from __future__ import annotations

import pathlib
import subprocess
import sys
import tempfile
import textwrap
import time

import numpy as np

from ride_vibration.bag.cdr import encode_rows
from ride_vibration.bag.reader import open_bag
from ride_vibration.bag.writer import BagWriter
from ride_vibration.processes import (python_module, requested_domain, ros_domain,
                                      ros_environment, start_process, stop_process)

ACCEL = 'geometry_msgs/msg/AccelStamped'
POINTS = ('/carbody/accel/center', '/carbody/accel/front', '/carbody/accel/rear')
HOUR_MESSAGES = 3 * 3600 * 1000  # 1 kHz at three points
RECORDER_CHUNK = 256 * 1024  # ride_vibration.ros.recorder.CHUNK_SIZE (no rclpy import here)

_PUBLISHER = textwrap.dedent('''
    import sys, time, rclpy
    from geometry_msgs.msg import AccelStamped
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile
    rclpy.init()
    node = rclpy.create_node('bench_bag_publisher')
    pub = node.create_publisher(AccelStamped, '/carbody/accel/center', QoSProfile(depth=5000))
    end = time.monotonic() + 20
    while pub.get_subscription_count() < 1 and time.monotonic() < end:
        time.sleep(0.02)
    msg = AccelStamped()
    count, rate = int(sys.argv[1]), float(sys.argv[2])
    start = time.monotonic()
    for i in range(count):
        msg.accel.linear.z = float(i)
        pub.publish(msg)
        if i % 100 == 99:
            time.sleep(max(0.0, start + (i + 1) / rate - time.monotonic()))
    print(pub.wait_for_all_acked(Duration(seconds=20)), flush=True)
''')


def _messages(count: int) -> tuple[np.ndarray, np.ndarray]:
    stamps = 1_700_000_000_000_000_000 + np.arange(count, dtype=np.int64) * 1_000_000
    rows = encode_rows(ACCEL, stamps, {'accel.linear.z': np.sin(np.arange(count) * 1e-3)},
                       'carbody_center')
    return stamps, rows


def _rate(count: int, seconds: float) -> float:
    return round(count / seconds, 1)


def _recorder_process(directory: pathlib.Path, count: int, rate_hz: float) -> dict:
    """Record ``count`` AccelStamped that another process sends reliably at ``rate_hz``."""
    out = directory / 'recorded'
    with ros_domain(requested_domain()) as domain:
        env = ros_environment(domain, directory / 'log')
        recorder = start_process(python_module('ride_vibration.ros.recorder', '--out', str(out),
                                               '--topics', '/carbody/accel/center'), env)
        try:
            publisher = subprocess.run(
                [sys.executable, '-c', _PUBLISHER, str(count), str(rate_hz)], env=env,
                capture_output=True, text=True, timeout=60)
            acked = publisher.stdout.strip() == 'True'
        finally:
            stop_process(recorder, timeout=30)
    with open_bag(out) as bag:
        stamps = bag.read_arrays('/carbody/accel/center', [])['timestamp']
    span = (stamps[-1] - stamps[0]) / 1e9 if stamps.size > 1 else float('nan')
    return {'record_process_msgs_per_s': _rate(stamps.size - 1, float(span)),
            'record_process_received': int(stamps.size), 'record_process_sent': count,
            'record_process_acked': acked}


def _write_paths(directory: pathlib.Path, count: int) -> dict:
    """Time the recorder's write path, rosbags' writer and ``write_rows`` on ``count``."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from ride_vibration.bag.msgdefs import jazzy_typestore
    results: dict = {}
    stamps, rows = _messages(count)
    payloads = [row.tobytes() for row in rows]
    times = stamps.tolist()
    start = time.perf_counter()
    with BagWriter(directory / 'ours', chunk_size=RECORDER_CHUNK) as bag:
        bag.add_topic(POINTS[0], ACCEL)
        write = bag.write
        for stamp, data in zip(times, payloads):
            write(POINTS[0], stamp, data)
    results['record_msgs_per_s'] = _rate(count, time.perf_counter() - start)

    start = time.perf_counter()
    with Writer(directory / 'rosbags', version=9,
                storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection(POINTS[0], ACCEL, typestore=jazzy_typestore())
        for stamp, data in zip(times, payloads):
            writer.write(connection, stamp, data)
    results['rosbags_writer_msgs_per_s'] = _rate(count, time.perf_counter() - start)

    start = time.perf_counter()
    _, fresh = _messages(count)
    with BagWriter(directory / 'rows') as bag:
        bag.add_topic(POINTS[0], ACCEL)
        bag.write_rows(POINTS[0], stamps, fresh)
    results['write_rows_msgs_per_s'] = _rate(count, time.perf_counter() - start)
    return results


def _read_hour(directory: pathlib.Path, hour_fraction: float) -> dict:
    """Time ``read_arrays`` of ``hour_fraction`` of an hour at three points, scaled to 1 h."""
    per_point = int(HOUR_MESSAGES * hour_fraction) // len(POINTS)
    stamps, rows = _messages(per_point)
    with BagWriter(directory / 'hour') as bag:
        for topic in POINTS:
            bag.add_topic(topic, ACCEL)
        block = 100_000
        for i in range(0, per_point, block):
            for topic in POINTS:
                bag.write_rows(topic, stamps[i:i + block], rows[i:i + block])
    del rows
    start = time.perf_counter()
    with open_bag(directory / 'hour') as bag:
        read = sum(bag.read_arrays(topic, ['header.stamp', 'accel.linear.z'])[
            'accel.linear.z'].size for topic in POINTS)
    elapsed = time.perf_counter() - start
    return {'read_accel_hour_measured_messages': read,
            'read_accel_hour_s': round(elapsed * HOUR_MESSAGES / read, 2)}


def bench_bag(count: int = 1_000_000, hour_fraction: float = 0.1,
              process_count: int = 15_000, process_rate_hz: float = 3000.0) -> dict:
    """
    Measure bag write and read speeds; return a flat dict of figures.

    - ``record_msgs_per_s``: the recorder's write path (``BagWriter.write`` of CDR bytes,
      one call a message, its chunk size) for ``count`` AccelStamped, no middleware.
    - ``rosbags_writer_msgs_per_s``: rosbags' rosbag2 MCAP writer on the same messages.
    - ``write_rows_msgs_per_s``: the vectorized path (``encode_rows`` + ``write_rows``).
    - ``read_accel_hour_s``: ``read_arrays`` of stamps and ``accel.linear.z`` for an hour of
      1 kHz AccelStamped at three points (10.8 M messages), measured on ``hour_fraction`` of
      an hour and scaled linearly (``read_accel_hour_measured_messages`` says how many).
    - ``record_process_msgs_per_s``: a real ``record`` process receiving ``process_count``
      messages that a publisher process sends reliably at ``process_rate_hz`` (0 skips it),
      from the bag's log times; ``record_process_received`` tells whether it kept up.
    """
    results: dict = {'bag_messages': count}
    with tempfile.TemporaryDirectory(prefix='ride_vibration_bench_bag_') as tmp:
        directory = pathlib.Path(tmp)
        results.update(_write_paths(directory, count))
        results.update(_read_hour(directory, hour_fraction))
        if process_count:
            try:
                results.update(_recorder_process(directory, process_count, process_rate_hz))
            except Exception as err:  # the bench reports, it does not fail the others
                results['record_process_error'] = f'{type(err).__name__}: {err}'
    return results


if __name__ == '__main__':
    print(bench_bag())
