"""Message <-> number conversions and QoS profiles of the node's topics (no physics here)."""

from __future__ import annotations

import struct

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped, PointStamped, TwistStamped
from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu, PointCloud2, PointField

from ride_vibration import topics
from ride_vibration.qos_profile import INFINITE, QosProfile
from ride_vibration.topics import MessageError, key_value_text


def _duration(pair: tuple[int, int]) -> Duration:
    """Return a QoS duration; infinite or zero is rclpy's default (unspecified)."""
    if tuple(pair) in (INFINITE, (0, 0)):
        return Duration()
    return Duration(seconds=pair[0], nanoseconds=pair[1])


def rclpy_qos(profile: QosProfile) -> QoSProfile:
    """Return the rclpy QoS of a ROS-free description (topics.py, a bag's offered QoS)."""
    return QoSProfile(
        history=HistoryPolicy[profile.history.upper()], depth=int(profile.depth),
        reliability=ReliabilityPolicy[profile.reliability.upper()],
        durability=DurabilityPolicy[profile.durability.upper()],
        liveliness=LivelinessPolicy[profile.liveliness.upper()],
        deadline=_duration(profile.deadline), lifespan=_duration(profile.lifespan),
        liveliness_lease_duration=_duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


#: The contract's QoS (topics.py) as rclpy profiles: inputs best effort with deep queues,
#: outputs reliable (one second of samples can be published in one burst after a stall).
SPEED_QOS = rclpy_qos(topics.SUBSCRIPTION_QOS[topics.SPEED])
PROFILE_QOS = rclpy_qos(topics.SUBSCRIPTION_QOS[topics.PROFILE_SAMPLES])
CLOUD_QOS = rclpy_qos(topics.SUBSCRIPTION_QOS[topics.PROFILE_SEGMENTS])
ACCEL_QOS = rclpy_qos(topics.ACCEL_QOS)
STATUS_QOS = rclpy_qos(topics.STATUS_QOS)
INPUT_QOS = rclpy_qos(topics.INPUT_QOS)


def _after_header(data: bytes | bytearray) -> tuple[bool, int]:
    """
    Return (little-endian, offset of the first float64 after the header) of a Stamped CDR.

    Layout of every ``*Stamped`` message: 4-byte encapsulation (byte 1: 1 little-endian, 0
    big-endian), stamp sec and nanosec (8 bytes), frame_id (uint32 length with the NUL, then
    the bytes); float64 fields follow, aligned to 8 from the end of the encapsulation.
    """
    little = data[1] == 1
    length = int.from_bytes(data[12:16], 'little' if little else 'big')
    return little, 4 + ((12 + length + 7) & ~7)


#: What reading a truncated or garbled CDR message raises here (struct.error is not a
#: ValueError).
CDR_ERRORS = (struct.error, IndexError)

_STAMP = {True: struct.Struct('<iI'), False: struct.Struct('>iI')}
_FIRST_AND_THIRD = {True: struct.Struct('<d8xd'), False: struct.Struct('>d8xd')}
_FIRST = {True: struct.Struct('<d'), False: struct.Struct('>d')}


def point_from_cdr(data: bytes) -> tuple[float, float]:
    """
    Return (point.x, point.z) of a raw PointStamped (CDR bytes): chainage and η, m.

    Four times cheaper than taking a deserialized message (raw subscriptions).
    """
    little, offset = _after_header(data)
    return _FIRST_AND_THIRD[little].unpack_from(data, offset)


#: linear_acceleration.z of a sensor_msgs/Imu: after the header, 27 float64 before it
#: (orientation 4, orientation_covariance 9, angular_velocity 3,
#: angular_velocity_covariance 9, linear_acceleration.x and .y).
_IMU_Z_OFFSET = 27 * 8


def imu_from_cdr(data: bytes) -> tuple[int, str, float]:
    """
    Return (stamp ns, header.frame_id, linear_acceleration.z m/s²) of a raw sensor_msgs/Imu.

    About 15 times cheaper than taking a deserialized Imu (measured: 31 µs each, three
    covariance arrays built for one number), and the node takes hundreds a second. A frame
    that is not UTF-8 comes back with replacement characters (it then fails the frame check).
    """
    little, offset = _after_header(data)
    sec, nanosec = _STAMP[little].unpack_from(data, 4)
    length = int.from_bytes(data[12:16], 'little' if little else 'big')
    z, = _FIRST[little].unpack_from(data, offset + _IMU_Z_OFFSET)
    frame = bytes(data[16:15 + length]).decode('utf-8', 'replace') if length else ''
    return sec * 1_000_000_000 + nanosec, frame, z


def speed_from_cdr(data: bytes) -> tuple[int, float]:
    """Return (stamp ns, twist.linear.x m/s) of a raw TwistStamped (CDR bytes)."""
    little, offset = _after_header(data)
    sec, nanosec = _STAMP[little].unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec, _FIRST[little].unpack_from(data, offset)[0]


class StampedCdr:
    """
    The CDR bytes of one stamped message, refilled with a stamp and one float64 field.

    Publishing bytes skips rclpy's conversion of a Python message (about 15 µs of the 35 µs
    an AccelStamped publish costs here, more for an Imu and its covariances), and hundreds go
    out each second.
    """

    def __init__(self, template: object, value_offset: int) -> None:
        """Serialize ``template`` once; the field is ``value_offset`` bytes after the header."""
        self._buf = bytearray(serialize_message(template))
        self._little, first = _after_header(self._buf)
        self._value = first + value_offset

    def fill(self, stamp_ns: int, value: float) -> bytes:
        """Return the bytes of the message stamped ``stamp_ns`` with the field ``value``."""
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        _STAMP[self._little].pack_into(self._buf, 4, sec, nanosec)
        _FIRST[self._little].pack_into(self._buf, self._value, value)
        return bytes(self._buf)


def accel_cdr(frame_id: str) -> StampedCdr:
    """Return the AccelStamped of ``frame_id`` to fill with accel.linear.z (m/s²)."""
    return StampedCdr(accel_from_sample(0, frame_id, 0.0), 2 * 8)  # after linear x, y


def imu_cdr(frame_id: str, variance: float) -> StampedCdr:
    """
    Return the Imu of ``frame_id`` to fill with linear_acceleration.z (m/s²).

    Only z is measured (its variance in m²/s⁴); orientation and angular velocity are unknown
    (covariance element 0 = −1, sensor_msgs/Imu).
    """
    msg = Imu()
    msg.header.frame_id = frame_id
    msg.orientation_covariance[0] = -1.0
    msg.angular_velocity_covariance[0] = -1.0
    msg.linear_acceleration_covariance[8] = float(variance)
    return StampedCdr(msg, _IMU_Z_OFFSET)


def stamp_to_ns(stamp: Time) -> int:
    """Convert a ``builtin_interfaces/Time`` to integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    """Convert integer nanoseconds to a ``builtin_interfaces/Time``."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def speed_from_twist(msg: TwistStamped) -> tuple[int, float]:
    """Return (stamp ns, forward speed m/s) of a ``speed`` message."""
    return stamp_to_ns(msg.header.stamp), float(msg.twist.linear.x)


def twist_from_speed(stamp_ns: int, speed: float, frame_id: str = topics.SPEED_FRAME
                     ) -> TwistStamped:
    """Build a ``speed`` message: ``twist.linear.x`` is the forward speed in m/s."""
    msg = TwistStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.twist.linear.x = float(speed)
    return msg


def sample_from_point(msg: PointStamped) -> tuple[float, float]:
    """Return (chainage m, irregularity m) of a ``track/vertical_irregularity`` message."""
    return float(msg.point.x), float(msg.point.z)


def point_from_sample(stamp_ns: int, chainage: float, eta: float,
                      frame_id: str = topics.TRACK_FRAME) -> PointStamped:
    """Build a ``track/vertical_irregularity`` message (x chainage, z irregularity, m)."""
    msg = PointStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.point.x = float(chainage)
    msg.point.z = float(eta)
    return msg


def cloud_from_profile(stamp_ns: int, chainage: np.ndarray, eta: np.ndarray,
                       frame_id: str = topics.TRACK_FRAME) -> PointCloud2:
    """Build a ``track/vertical_profile`` cloud with FLOAT64 fields x (chainage) and z (η)."""
    chainage = np.asarray(chainage, dtype='<f8').ravel()
    eta = np.asarray(eta, dtype='<f8').ravel()
    if chainage.shape != eta.shape:
        raise MessageError('chainage and irregularity must have the same length')
    points = np.empty(chainage.size, dtype=[('x', '<f8'), ('z', '<f8')])
    points['x'] = chainage
    points['z'] = eta
    msg = PointCloud2()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.height = 1
    msg.width = int(chainage.size)
    msg.fields = [PointField(name='x', offset=0, datatype=PointField.FLOAT64, count=1),
                  PointField(name='z', offset=8, datatype=PointField.FLOAT64, count=1)]
    msg.is_bigendian = False
    msg.point_step = 16
    msg.row_step = 16 * msg.width
    msg.is_dense = bool(np.all(np.isfinite(points['x'])) and np.all(np.isfinite(points['z'])))
    msg.data = points.tobytes()
    return msg


def accel_from_sample(stamp_ns: int, frame_id: str, accel_z: float) -> AccelStamped:
    """Build an ``AccelStamped``: ``accel.linear.z`` the vertical acceleration in m/s²."""
    msg = AccelStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.accel.linear.z = float(accel_z)
    return msg


def key_values(values: dict) -> list[KeyValue]:
    """Convert a mapping to diagnostic KeyValues (formatted as topics.key_value_text)."""
    return [KeyValue(key=str(key), value=key_value_text(value)) for key, value in values.items()]


def diagnostic_status(name: str, level: int, message: str, values: dict,
                      hardware_id: str = '') -> DiagnosticStatus:
    """Build a ``DiagnosticStatus`` (level 0 OK, 1 WARN, 2 ERROR, 3 STALE)."""
    return DiagnosticStatus(level=bytes([int(level)]), name=name, message=message,
                            hardware_id=hardware_id, values=key_values(values))


def values_of(status: DiagnosticStatus) -> dict[str, str]:
    """Return a status's KeyValues as a dict (for subscribers and tests)."""
    return {kv.key: kv.value for kv in status.values}


def level_of(status: DiagnosticStatus) -> int:
    """Return a status's level as an int (rclpy gives the ``byte`` field as bytes)."""
    level = status.level
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)
