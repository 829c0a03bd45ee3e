"""
One contract (topics.py): the node, the simulator, the recorder and the offline tools agree.

The ROS entities are read from real rclpy nodes built in this process (no spinning): what
they subscribe and publish, with which type, must be what topics.py says, what telemetry_sim
publishes must be what the node takes, what ``record`` records by default must cover both,
and the documented ride_comfort keys must be the ones published. The CDR shortcuts of the
node (raw takes, byte publishing) are checked against rclpy's own (de)serialization.
"""

from __future__ import annotations

import pathlib
import re

import numpy as np
import pytest

from ride_vibration import topics
from ride_vibration.comfort import ComfortMonitor

rclpy = pytest.importorskip('rclpy')
from geometry_msgs.msg import AccelStamped  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from ride_vibration.ros import conversions as conv  # noqa: E402
from ride_vibration.ros.diagnostics import comfort_status  # noqa: E402

NODE_DOC = pathlib.Path(__file__).resolve().parents[1] / 'docs' / 'node.md'


def _type_name(cls: type) -> str:
    module = cls.__module__.split('.')
    return f'{module[0]}/{module[1]}/{cls.__name__}'


def _entities(node) -> tuple[dict[str, str], dict[str, str]]:
    """Return (subscribed, published): absolute topic name -> message type of ``node``."""
    subs = {s.topic_name: _type_name(s.msg_type) for s in node.subscriptions}
    pubs = {p.topic_name: _type_name(p.msg_type) for p in node.publishers}
    for ros_default in ('/rosout', '/parameter_events'):
        subs.pop(ros_default, None)
        pubs.pop(ros_default, None)
    return subs, pubs


@pytest.fixture
def built_nodes(ros_context):
    """Build the node and the simulator (both profile forms), not spun."""
    from ride_vibration.ros.node import RideVibrationNode
    from ride_vibration.ros.telemetry_sim import TelemetrySim
    from rclpy.parameter import Parameter
    made = [RideVibrationNode(context=ros_context)]
    for form in ('samples', 'segments'):
        sim = TelemetrySim(context=ros_context, parameter_overrides=[
            Parameter('profile_form', value=form)])
        made.append(sim)
    yield made
    for node in made:
        node.destroy_node()


def test_node_simulator_recorder_and_offline_tools_agree(built_nodes):
    from ride_vibration.ros.recorder import DEFAULT_TOPICS
    node, *sims = built_nodes
    subs, pubs = _entities(node)
    assert subs == {topic: topics.TYPES[topic] for topic in topics.NODE_INPUTS}
    assert {topic: pubs[topic] for topic in topics.NODE_OUTPUTS} == {
        topic: topics.TYPES[topic] for topic in topics.NODE_OUTPUTS}
    assert set(pubs) == set(topics.NODE_OUTPUTS)
    for sim in sims:
        _, sim_pubs = _entities(sim)
        assert sim_pubs and all(subs[topic] == msgtype for topic, msgtype in sim_pubs.items())
    recorded = {topic if topic.startswith('/') else '/' + topic for topic in DEFAULT_TOPICS}
    assert recorded == set(subs) | set(pubs) | {topics.CLOCK}
    # The offline tools read and write the same table (simulate's bag, analyze's reader).
    assert all(topics.TYPES[topic] for topic in (*topics.ACCEL.values(), topics.SPEED,
                                                 topics.RIDE_COMFORT, topics.DIAGNOSTICS))


def test_node_qos_comes_from_the_contract(built_nodes):
    node = built_nodes[0]
    for sub in node.subscriptions:
        if sub.topic_name in topics.SUBSCRIPTION_QOS:
            assert sub.qos_profile == conv.rclpy_qos(topics.SUBSCRIPTION_QOS[sub.topic_name])
    for pub in node.publishers:
        if pub.topic_name in topics.PUBLISHER_QOS:
            assert pub.qos_profile == conv.rclpy_qos(topics.PUBLISHER_QOS[pub.topic_name])


def test_documented_ride_comfort_keys_are_the_published_ones():
    row = next(line for line in NODE_DOC.read_text().splitlines()
               if line.startswith('| `ride_comfort` | out'))
    documented = set(re.findall(r'`(\w+)`', row.split('keys', 1)[1]))
    monitor = ComfortMonitor(200.0)
    monitor.update(np.random.default_rng(3).normal(0.0, 0.3, 200 * 12))
    published = set(conv.values_of(comfort_status('carbody_center', monitor, True)))
    assert documented == published
    assert 'N_MV_z_blocks' in published


@pytest.mark.parametrize('frame', ['', 'a', 'track', 'carbody_center', 'x' * 33])
def test_cdr_shortcuts_match_rclpy_serialization(frame):
    point = serialize_message(conv.point_from_sample(5, 12.5, -0.003, frame))
    assert conv.point_from_cdr(point) == (12.5, -0.003)
    twist = serialize_message(conv.twist_from_speed(7_000_000_001, 33.3, frame))
    assert conv.speed_from_cdr(twist) == (7_000_000_001, 33.3)
    accel = deserialize_message(conv.accel_cdr(frame).fill(1_234_567_890_123, -0.25),
                                AccelStamped)
    assert accel.header.frame_id == frame
    assert (accel.header.stamp.sec, accel.header.stamp.nanosec) == (1234, 567_890_123)
    assert (accel.accel.linear.x, accel.accel.linear.z, accel.accel.angular.z) == (0, -0.25, 0)


@pytest.mark.parametrize('frame', ['', 'a', 'carbody_rear_imu', 'x' * 33])
def test_imu_shortcut_reads_what_rclpy_serialized(frame):
    imu = Imu()
    imu.header.frame_id = frame
    imu.header.stamp.sec, imu.header.stamp.nanosec = 1234, 567_890_123
    imu.orientation.w = 1.0
    imu.orientation_covariance[8] = imu.angular_velocity_covariance[8] = -1.0
    imu.angular_velocity.z = 0.5
    imu.linear_acceleration.x, imu.linear_acceleration.y = 0.25, -0.5
    imu.linear_acceleration.z = 9.875
    imu.linear_acceleration_covariance[0] = 4e-4
    data = serialize_message(imu)
    assert conv.imu_from_cdr(data) == (1_234_567_890_123, frame, 9.875)
    with pytest.raises(conv.CDR_ERRORS):  # truncated inside linear_acceleration.z
        conv.imu_from_cdr(data[:-76])
    filled = conv.imu_cdr(frame, 4e-4).fill(1_234_567_890_123, 9.875)
    assert conv.imu_from_cdr(filled) == (1_234_567_890_123, frame, 9.875)
    back = deserialize_message(filled, Imu)
    assert (back.orientation_covariance[0], back.angular_velocity_covariance[0],
            back.linear_acceleration_covariance[8]) == (-1.0, -1.0, 4e-4)
    assert (back.linear_acceleration.x, back.linear_acceleration.y, back.orientation.w) == (
        0.0, 0.0, 1.0)


def test_imu_shortcut_keeps_a_frame_that_is_not_utf8_as_a_wrong_frame():
    imu = Imu()
    imu.header.frame_id = 'abc'
    data = bytearray(serialize_message(imu))
    data[16] = 0xFF
    stamp, frame, z = conv.imu_from_cdr(bytes(data))
    assert frame == '\ufffdbc' and z == 0.0


def test_replay_offers_what_was_recorded_through_the_one_conversion():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    from ride_vibration.qos_profile import QosProfile
    from ride_vibration.ros.bag_support import bag_qos, rclpy_qos
    best_effort = QosProfile(depth=5, reliability='best_effort', deadline=(1, 500))
    latched = QosProfile(durability='transient_local')
    offered = rclpy_qos([best_effort, best_effort], 1000)
    assert (offered.history, offered.depth, offered.reliability) == (
        HistoryPolicy.KEEP_LAST, 1000, ReliabilityPolicy.BEST_EFFORT)
    assert offered.deadline.nanoseconds == 1_000_000_500
    assert rclpy_qos([latched], 10).durability == DurabilityPolicy.TRANSIENT_LOCAL
    mixed = rclpy_qos([best_effort, latched], 10)  # publishers disagree: the safe default
    assert (mixed.reliability, mixed.durability) == (ReliabilityPolicy.RELIABLE,
                                                     DurabilityPolicy.VOLATILE)
    assert rclpy_qos([], 7).depth == 7
    back = bag_qos(conv.rclpy_qos(best_effort))  # the two directions agree (an unspecified
    assert (back.history, back.depth, back.reliability, back.durability, back.deadline) == (
        'keep_last', 5, 'best_effort', 'volatile', (1, 500))  # lifespan reads back as 0)


def test_a_truncated_message_on_a_raw_input_is_counted_not_fatal(ros_context):
    """The node reads speed, profile samples and IMUs from CDR bytes: a short one is refused."""
    import time

    from rclpy.node import Node

    from geometry_msgs.msg import PointStamped, TwistStamped
    from ride_vibration.events import Event
    from ride_vibration.ros.node import RideVibrationNode
    node = RideVibrationNode(context=ros_context)
    peer = Node('truncating_peer', context=ros_context)
    try:
        pubs = {Event.SPEED_MALFORMED: peer.create_publisher(
                    TwistStamped, topics.ros_name(topics.SPEED), conv.SPEED_QOS),
                Event.PROFILE_MALFORMED: peer.create_publisher(
                    PointStamped, topics.ros_name(topics.PROFILE_SAMPLES), conv.PROFILE_QOS),
                Event.IMU_MALFORMED: peer.create_publisher(
                    Imu, topics.ros_name(topics.IMU['rear']), conv.INPUT_QOS)}
        short = bytes([0, 1, 0, 0]) + bytes(12)  # a stamp and an empty frame_id, no payload

        def counted():
            sensor = node.measured.sensors.get('rear')
            return {Event.SPEED_MALFORMED: node.pipeline.counts[Event.SPEED_MALFORMED],
                    Event.PROFILE_MALFORMED: node.pipeline.counts[Event.PROFILE_MALFORMED],
                    Event.IMU_MALFORMED: sensor.counts['malformed'] if sensor else 0}
        deadline = time.monotonic() + 30.0
        while min(counted().values()) == 0 and time.monotonic() < deadline:
            for pub in pubs.values():  # best effort: sent until the node has taken one
                pub.publish(short)
            time.sleep(0.02)
            node._take_inputs()
        assert all(counted().values()), counted()
        assert node.pipeline.counts['profile_received'] >= 1
    finally:
        peer.destroy_node()
        node.destroy_node()
