"""The ``record`` executable: nothing received is lost on SIGINT/SIGTERM; SIGKILL recovers."""

from __future__ import annotations

import signal
import threading
import time

import numpy as np
import pytest

from ride_vibration.bag import BagRecoveryWarning, open_bag, recover_bag
from ros_testing import python_module, start_process, stop_process

rclpy = pytest.importorskip('rclpy')
from geometry_msgs.msg import AccelStamped, TwistStamped  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402

TOPIC = 'carbody/accel/center'
#: Reliable, with a writer history deeper than anything a test publishes: delivery never
#: overwrites a sample the recorder has not acknowledged yet, however slow the machine makes
#: it, so every message published reaches the recorder.
WRITER_QOS = QoSProfile(depth=200_000)


def wait_for(predicate, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError(f'timed out waiting for {what}')
        time.sleep(0.02)


def start_recorder(ros_env, out, *args):
    return start_process(python_module('ride_vibration.ros.recorder', '--out', str(out),
                                       *args), ros_env)


def publish(publisher, start: int, count: int, rate_hz: float) -> None:
    """Publish ``count`` messages, z = start, start+1, ..., at about ``rate_hz``."""
    msg = AccelStamped()
    t0 = time.monotonic()
    for i in range(count):
        msg.accel.linear.z = float(start + i)
        msg.header.stamp.sec = start + i
        publisher.publish(msg)
        if i % 50 == 49:
            delay = t0 + (i + 1) / rate_hz - time.monotonic()
            if delay > 0:
                time.sleep(delay)


def test_stop_is_prompt_while_publishers_run(ros_env, ros_context, tmp_path):
    """
    A live 500 Hz publisher does not keep the recorder running after SIGINT.

    Everything published before the signal is in the bag (a gap-free prefix), and the
    recorder exits within two seconds although the publisher never stops.
    """
    out = tmp_path / 'bag'
    proc = start_recorder(ros_env, out, '--topics', TOPIC)
    node = rclpy.create_node('record_live_publisher', context=ros_context)
    running, sent = threading.Event(), [0]
    running.set()

    def publish_forever(publisher) -> None:
        msg = AccelStamped()
        while running.is_set():
            msg.accel.linear.z = float(sent[0])
            publisher.publish(msg)
            sent[0] += 1
            time.sleep(0.002)

    try:
        accel = node.create_publisher(AccelStamped, TOPIC, WRITER_QOS)
        wait_for(lambda: accel.get_subscription_count() > 0, 20, 'the recorder to subscribe')
        thread = threading.Thread(target=publish_forever, args=(accel,), daemon=True)
        thread.start()
        wait_for(lambda: sent[0] > 1000, 20, '1000 messages')
        before = sent[0]
        start = time.monotonic()
        code, _, err = stop_process(proc, signal.SIGINT)
        took = time.monotonic() - start
    finally:
        running.clear()
        node.destroy_node()
        if proc.poll() is None:
            stop_process(proc, signal.SIGKILL)
    assert code == 0, err
    assert took < 2.0, f'the recorder took {took:.1f} s to stop'
    with open_bag(out, recover=False) as bag:
        z = bag.read_arrays('/' + TOPIC, ['accel.linear.z'])['accel.linear.z']
    assert z.size >= before
    np.testing.assert_array_equal(z, np.arange(z.size))  # a gap-free prefix


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_stop_signal_loses_nothing(ros_env, ros_context, tmp_path, sig):
    out = tmp_path / 'bag'
    proc = start_recorder(ros_env, out, '--topics', TOPIC, 'speed', '--compression', 'zstd')
    node = rclpy.create_node('record_test_publisher', context=ros_context)
    try:
        accel = node.create_publisher(AccelStamped, TOPIC, WRITER_QOS)
        wait_for(lambda: accel.get_subscription_count() > 0, 20, 'the recorder to subscribe')
        publish(accel, 0, 1500, 1000.0)
        # A topic that appears while recording, best effort: it is recorded as well.
        speed = node.create_publisher(TwistStamped, 'speed', QoSProfile(
            depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
        wait_for(lambda: speed.get_subscription_count() > 0, 20, 'the recorder to find speed')
        publish(accel, 1500, 1500, 1000.0)
        assert accel.wait_for_all_acked(Duration(seconds=10))
        code, _, err = stop_process(proc, sig)
    finally:
        node.destroy_node()
        if proc.poll() is None:
            stop_process(proc, signal.SIGKILL)
    assert code == 0, err
    assert 'Traceback' not in err
    assert 'recording' in err and 'MiB' in err  # the status line
    with open_bag(out, recover=False) as bag:
        assert bag.metadata is not None and bag.metadata.version == 9
        topics = bag.topics
        z = bag.read_arrays('/' + TOPIC, ['accel.linear.z'])['accel.linear.z']
    np.testing.assert_array_equal(z, np.arange(3000.0))  # every message, in order
    assert topics['/' + TOPIC].count == 3000
    assert topics['/' + TOPIC].qos[0].reliability == 'reliable'
    assert topics['/speed'].qos[0].reliability == 'best_effort'
    assert topics['/speed'].msgtype == 'geometry_msgs/msg/TwistStamped'


def test_sigkill_leaves_a_recoverable_bag(ros_env, ros_context, tmp_path):
    out = tmp_path / 'bag'
    proc = start_recorder(ros_env, out, '--topics', TOPIC)
    node = rclpy.create_node('record_test_publisher', context=ros_context)
    try:
        accel = node.create_publisher(AccelStamped, TOPIC, WRITER_QOS)
        wait_for(lambda: accel.get_subscription_count() > 0, 20, 'the recorder to subscribe')
        publish(accel, 0, 2500, 1000.0)  # 2.5 s: chunks reach the disk at least each second
        assert accel.wait_for_all_acked(Duration(seconds=10))
        wait_for(lambda: (out / 'bag_0.mcap').stat().st_size > 100_000, 5, 'written chunks')
        code, _, _ = stop_process(proc, signal.SIGKILL)
    finally:
        node.destroy_node()
    assert code == -signal.SIGKILL
    assert not (out / 'metadata.yaml').exists()
    with pytest.warns(BagRecoveryWarning):
        with open_bag(out) as bag:
            z = bag.read_arrays('/' + TOPIC, ['accel.linear.z'])['accel.linear.z']
    assert z.size > 1000
    np.testing.assert_array_equal(z, np.arange(z.size))
    report = recover_bag(out)
    assert report.messages == z.size
    with open_bag(out, recover=False) as bag:
        assert bag.topics['/' + TOPIC].count == z.size


def test_bad_arguments_are_one_line(ros_env, tmp_path):
    (tmp_path / 'bag').mkdir()
    proc = start_recorder(ros_env, tmp_path / 'bag')
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and 'exists already' in err and 'Traceback' not in err


@pytest.mark.parametrize('topic', ['bad topic', '', '/x//y', '1abc'])
def test_bad_topic_names_are_one_line_before_anything_is_created(ros_env, tmp_path, topic):
    proc = start_recorder(ros_env, tmp_path / 'bag', '--topics', 'speed', topic)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and 'not a topic name' in err and 'Traceback' not in err
    assert len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / 'bag').exists()


def test_full_disk_stops_with_a_bag_every_reader_opens(ros_env, ros_context, small_disk):
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader
    out = small_disk / 'bag'
    proc = start_recorder(ros_env, out, '--topics', TOPIC)
    node = rclpy.create_node('record_full_disk_publisher', context=ros_context)
    try:
        accel = node.create_publisher(AccelStamped, TOPIC, WRITER_QOS)
        wait_for(lambda: accel.get_subscription_count() > 0, 20, 'the recorder to subscribe')
        start = 0
        while proc.poll() is None and start < 200_000:  # ~1 MiB free after the reserve
            publish(accel, start, 2000, 5000.0)
            start += 2000
        code, _, err = stop_process(proc, signal.SIGINT)
    finally:
        node.destroy_node()
        if proc.poll() is None:
            stop_process(proc, signal.SIGKILL)
    assert code == 1, err
    errors = [line for line in err.splitlines() if 'error' in line]
    assert len(errors) == 1 and 'No space left' in errors[0] and 'Traceback' not in err, err
    with open_bag(out, recover=False) as bag:
        z = bag.read_arrays('/' + TOPIC, ['accel.linear.z'])['accel.linear.z']
        assert bag.metadata is not None and bag.metadata.count == z.size > 1000
    np.testing.assert_array_equal(z, np.arange(z.size))  # a gap-free prefix
    with open(out / 'bag_0.mcap', 'rb') as f:
        assert sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages()) == z.size
    with Reader(out) as reader:
        assert reader.message_count == z.size
