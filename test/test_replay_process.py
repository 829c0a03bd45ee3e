"""The ``replay`` executable: every message, original timing scaled by --rate, and /clock."""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest

from bag_builders import write_message
from ride_vibration.bag import BagWriter, encode_rows
from ros_testing import StallWitness, python_module, start_process, stop_process

rclpy = pytest.importorskip('rclpy')
from geometry_msgs.msg import AccelStamped, TwistStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

T0 = 1_750_000_000_000_000_000
ACCEL_COUNT = 300  # 3 s at 100 Hz
SPEED_COUNT = 30


def make_bag(path) -> None:
    stamps = T0 + np.arange(ACCEL_COUNT, dtype=np.int64) * 10_000_000
    with BagWriter(path) as bag:
        bag.add_topic('/carbody/accel/center', 'geometry_msgs/msg/AccelStamped')
        bag.add_topic('/speed', 'geometry_msgs/msg/TwistStamped')
        bag.write_rows('/carbody/accel/center', stamps, encode_rows(
            'geometry_msgs/msg/AccelStamped', stamps,
            {'accel.linear.z': np.arange(ACCEL_COUNT, dtype=float)}, 'carbody_center'))
        for i in range(SPEED_COUNT):
            write_message(bag, '/speed', int(stamps[10 * i]), {'twist': {'linear': {'x': i}}})


class Listener:
    """Subscriptions in the test process that note what arrives and when."""

    def __init__(self, context) -> None:
        self.node = rclpy.create_node('replay_test_listener', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.accel: list[tuple[float, float]] = []  # (published at, s; value)
        self.speed: list[float] = []
        self.clock: list[int] = []
        qos = QoSProfile(depth=1000)
        # When the player published each sample (the writer's source timestamp, s): a
        # listener that falls behind on a loaded machine does not bend the player's timing.
        self.node.create_subscription(AccelStamped, '/carbody/accel/center', lambda m, info: (
            self.accel.append((info['source_timestamp'] / 1e9, m.accel.linear.z))), qos)
        self.node.create_subscription(TwistStamped, '/speed', lambda m: (
            self.speed.append(m.twist.linear.x)), qos)
        self.node.create_subscription(Clock, '/clock', lambda m: (
            self.clock.append(m.clock.sec * 1_000_000_000 + m.clock.nanosec)), qos)

    def run(self, proc, expected_accel: int, timeout: float = 30.0) -> tuple[int, str]:
        """Spin while the player runs and until ``expected_accel`` arrived; return rc, stderr."""
        end = time.monotonic() + timeout
        while proc.poll() is None and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)
        while len(self.accel) < expected_accel and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)
        code, _, err = stop_process(proc, signal.SIGINT)
        return code, err

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def replay(ros_env, bag, *args):
    return start_process(python_module('ride_vibration.ros.player', str(bag),
                                       '--wait-for-subscribers', '20', *args), ros_env)


def test_replay_publishes_everything_with_its_timing(ros_env, ros_context, tmp_path):
    make_bag(tmp_path / 'bag')
    listener = Listener(ros_context)
    witness = StallWitness(ros_env)
    try:
        code, err = listener.run(replay(ros_env, tmp_path / 'bag', '--rate', '2'), ACCEL_COUNT)
    finally:
        listener.close()
        stall = witness.stop()
    assert code == 0 and 'Traceback' not in err, err
    assert 'published 330 messages' in err
    arrived = np.array(listener.accel)
    np.testing.assert_array_equal(arrived[:, 1], np.arange(ACCEL_COUNT))
    assert listener.speed == list(range(SPEED_COUNT))
    bag_s = np.arange(ACCEL_COUNT) * 0.01
    slope, offset = np.polyfit(bag_s, arrived[:, 0], 1)
    assert slope == pytest.approx(0.5, abs=0.03)  # --rate 2: half the bag's time
    # 50 ms, plus what the whole machine stopped for meanwhile (a VM pause delays them all).
    assert np.abs(arrived[:, 0] - (slope * bag_s + offset)).max() < 0.05 + stall


def test_replay_clock_topics_and_start_offset(ros_env, ros_context, tmp_path):
    make_bag(tmp_path / 'bag')
    listener = Listener(ros_context)
    try:
        proc = replay(ros_env, tmp_path / 'bag', '--clock', '50', '--topics',
                      '/carbody/accel/center', '--start-offset', '1.0', '--rate', '1.5')
        code, err = listener.run(proc, ACCEL_COUNT - 100)
    finally:
        listener.close()
    assert code == 0 and 'Traceback' not in err, err
    z = [value for _, value in listener.accel]
    assert z == list(range(100, ACCEL_COUNT))
    assert listener.speed == []
    clock = np.array(listener.clock)
    assert clock.size > 30  # 2 s of bag at rate 1.5 is 1.33 s of wall time at 50 Hz
    assert np.all(np.diff(clock) > 0)
    assert clock[0] == T0 + 1_000_000_000 and clock[-1] == T0 + (ACCEL_COUNT - 1) * 10_000_000
    assert np.median(np.diff(clock)) == pytest.approx(1.5 / 50 * 1e9, rel=0.01)


def test_replay_inputs_only_leaves_the_outputs_to_a_live_node(ros_env, ros_context, tmp_path):
    """--inputs-only: speed is replayed, the recorded carbody/accel/* are not (issue 11)."""
    make_bag(tmp_path / 'bag')
    listener = Listener(ros_context)
    try:
        code, err = listener.run(replay(ros_env, tmp_path / 'bag', '--inputs-only'), 0)
    finally:
        listener.close()
    assert code == 0 and 'Traceback' not in err, err
    assert f'published {SPEED_COUNT} messages' in err
    assert listener.speed == list(range(SPEED_COUNT)) and listener.accel == []


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_replay_stops_cleanly_on_a_signal(ros_env, ros_context, tmp_path, sig):
    make_bag(tmp_path / 'bag')
    listener = Listener(ros_context)
    proc = replay(ros_env, tmp_path / 'bag', '--loop', '--clock')
    try:
        end = time.monotonic() + 30
        while len(listener.clock) < 5 and time.monotonic() < end and proc.poll() is None:
            listener.executor.spin_once(timeout_sec=0.01)
        assert len(listener.clock) >= 5, 'replay published no /clock'
        code, _, err = stop_process(proc, sig, timeout=20)
    finally:
        listener.close()
        if proc.poll() is None:
            stop_process(proc, signal.SIGKILL)
    assert code == 0 and 'Traceback' not in err, err


def test_replay_of_a_missing_bag_is_one_line(ros_env, tmp_path):
    proc = start_process(python_module('ride_vibration.ros.player', str(tmp_path / 'x')),
                         ros_env)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and 'no such bag' in err and 'Traceback' not in err


@pytest.mark.parametrize('argv, message', [
    (['--clock', '1e9'], '--clock asks for 1e+09 clock messages a second; the limit is 1e+03'),
    (['--clock', '1000.5'], 'the limit is 1e+03'),
    (['--clock', 'abc'], "argument --clock: not a number: 'abc'"),
])
def test_replay_options_out_of_bounds_are_one_line(capsys, tmp_path, argv, message):
    from ride_vibration.ros.player import parse_args
    with pytest.raises(SystemExit) as stop:
        parse_args([str(tmp_path / 'bag'), *argv])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert parse_args([str(tmp_path / 'bag'), '--clock', '1000']).clock == 1000.0
