"""
The node's contract, ROS-free: topic names, types, QoS, node names, frames, comfort keys.

One source for what ``telemetry_sim`` and ``ride_vibration_node`` publish and subscribe
(docs/node.md, "Topics of ride_vibration_node"), what ``record`` records by default, and what
the offline tools read and write without rclpy: ``simulate`` writes these and ``analyze``
reads them, from a simulated bag and a live recording alike; the ROS shell (``ros/conversions.py``,
``ros/diagnostics.py``) builds its messages and QoS profiles from the same tables (one
conversion, ``conversions.rclpy_qos``). Names here are as ``ros2 bag record`` stores them
(absolute); a node creates them relative (:func:`ros_name`), so that remapping and a namespace
work, except the global ones (``/diagnostics``, ``/clock``). Lookups also accept a namespaced
node (``/train1/carbody/accel/center``) when the match is unique.
"""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np

from ride_vibration.errors import RideVibrationError
from ride_vibration.params import POINTS
from ride_vibration.qos_profile import QosProfile

ACCEL_TYPE = 'geometry_msgs/msg/AccelStamped'
TWIST_TYPE = 'geometry_msgs/msg/TwistStamped'
POINT_TYPE = 'geometry_msgs/msg/PointStamped'
CLOUD_TYPE = 'sensor_msgs/msg/PointCloud2'
DIAGNOSTIC_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'

SPEED = '/speed'
PROFILE_SAMPLES = '/track/vertical_irregularity'
PROFILE_SEGMENTS = '/track/vertical_profile'
ACCEL = {point: f'/carbody/accel/{point}' for point in POINTS}
#: One message per output sample predicted without profile under an axle (zero excitation
#: there): header.stamp = that sample's stamp on carbody/accel/*, point.x = its
#: carbody-centre chainage (m), frame ``track``. Published (so recorded) even when empty: a
#: bag that has the topic and no message on it was covered throughout.
UNCOVERED = '/carbody/accel/uncovered'
#: Measured carbody accelerometers (optional inputs): vertical is
#: ``linear_acceleration.z``, z up, and it includes gravity, as REP 145 says an accelerometer
#: reports it (``GRAVITY`` is removed unless the sensor already removes it).
IMU_TYPE = 'sensor_msgs/msg/Imu'
IMU = {point: f'/carbody/imu/{point}' for point in POINTS}
IMU_FRAMES = {point: f'carbody_{point}_imu' for point in POINTS}
GRAVITY = 9.80665
#: The node's chainage estimate of the carbody centre: ``point.x`` in m, stamped
#: with the model time of the step, frame ``track``, every 1/``chainage_rate`` s (≥ 10 Hz).
#: ``track_server`` follows it; ``record`` stores it, so a bag knows where each sample was.
CHAINAGE = '/chainage'
#: Position fixes (input): ``point.x`` = carbody-centre chainage (m) at the stamp.
POSITION_FIX = '/position_fix'
RIDE_COMFORT = '/ride_comfort'
DIAGNOSTICS = '/diagnostics'
#: The node's suspension_health status alone (also on /diagnostics).
SUSPENSION_HEALTH = '/suspension_health'
#: The line's level from the IMUs, one status per section once the carbody centre left it.
TRACK_QUALITY = '/track_quality'
CLOCK = '/clock'
#: Topics that stay absolute under a namespace (ROS conventions).
GLOBAL_TOPICS = (DIAGNOSTICS, CLOCK)
#: The node's inputs and outputs (what ``record`` records by default, with /clock).
NODE_INPUTS = (SPEED, PROFILE_SAMPLES, PROFILE_SEGMENTS, POSITION_FIX, *IMU.values())
NODE_OUTPUTS = (*ACCEL.values(), UNCOVERED, CHAINAGE, RIDE_COMFORT, DIAGNOSTICS,
                SUSPENSION_HEALTH, TRACK_QUALITY)

#: topic -> message type, every topic of a session.
TYPES = {SPEED: TWIST_TYPE, PROFILE_SAMPLES: POINT_TYPE, PROFILE_SEGMENTS: CLOUD_TYPE,
         **{topic: ACCEL_TYPE for topic in ACCEL.values()},
         **{topic: IMU_TYPE for topic in IMU.values()},
         UNCOVERED: POINT_TYPE, CHAINAGE: POINT_TYPE, POSITION_FIX: POINT_TYPE,
         RIDE_COMFORT: DIAGNOSTIC_TYPE, DIAGNOSTICS: DIAGNOSTIC_TYPE,
         SUSPENSION_HEALTH: DIAGNOSTIC_TYPE, TRACK_QUALITY: DIAGNOSTIC_TYPE}

#: Frame ids (ros/conversions.py): speed, profile, and the AccelStamped of each point.
SPEED_FRAME = 'base_link'
TRACK_FRAME = 'track'
FRAMES = {'center': 'carbody_center', 'front': 'carbody_front', 'rear': 'carbody_rear'}

#: QoS the publishers offer (telemetry_sim: reliable 5000; node: accel 500, status 10).
INPUT_QOS = QosProfile(depth=5000)
ACCEL_QOS = QosProfile(depth=500)
STATUS_QOS = QosProfile(depth=10)
#: QoS the node subscribes with: best effort (so that reliable and best-effort publishers
#: both connect, like sensor-data QoS) with deep queues (the profile comes in bursts, ahead).
SUBSCRIPTION_QOS = {SPEED: QosProfile(depth=100, reliability='best_effort'),
                    PROFILE_SAMPLES: QosProfile(depth=5000, reliability='best_effort'),
                    PROFILE_SEGMENTS: QosProfile(depth=50, reliability='best_effort'),
                    POSITION_FIX: QosProfile(depth=10, reliability='best_effort'),
                    **{topic: QosProfile(depth=1000, reliability='best_effort')
                       for topic in IMU.values()}}
#: QoS the node's publishers offer.
PUBLISHER_QOS = {**{topic: ACCEL_QOS for topic in ACCEL.values()}, UNCOVERED: ACCEL_QOS,
                 CHAINAGE: QosProfile(depth=50), RIDE_COMFORT: STATUS_QOS,
                 DIAGNOSTICS: STATUS_QOS, SUSPENSION_HEALTH: STATUS_QOS,
                 TRACK_QUALITY: QosProfile(depth=50)}

#: Diagnostic levels (diagnostic_msgs/DiagnosticStatus).
OK, WARN, ERROR, STALE = 0, 1, 2, 3
#: ComfortSnapshot field -> ride_comfort KeyValue key (ros/diagnostics.py FIELDS).
COMFORT_FIELDS = (('cc_z', 'Cc_z'), ('n_mv_z', 'N_MV_z'), ('n_mv_z_partial', 'N_MV_z_partial'),
                  ('sperling_wz', 'Sperling_Wz'), ('weighted_rms', 'rms_weighted'),
                  ('n_mv_z_blocks', 'N_MV_z_blocks'),
                  ('duration_s', 'duration_s'), ('warming_up', 'warming_up'),
                  ('en12299_class', 'en12299_class'), ('sperling_class', 'sperling_class'),
                  ('covered_fraction', 'covered_fraction'), ('uncovered_s', 'uncovered_s'))
#: Below this share of the comfort window predicted with profile under every axle: STALE.
MOSTLY_UNCOVERED = 0.5
#: EN 12299 class -> diagnostic level of a ride_comfort status.
CLASS_LEVELS = {'very comfortable': OK, 'comfortable': OK, 'medium': WARN,
                'uncomfortable': ERROR, 'very uncomfortable': ERROR}
#: Node names (``-r __node:=`` renames, ``-r __ns:=`` places them).
NODE_NAME = 'ride_vibration_node'
SIM_NODE_NAME = 'telemetry_sim'
RECORDER_NODE_NAME = 'ride_vibration_recorder'
PLAYER_NODE_NAME = 'ride_vibration_player'
#: Hardware id of the node's /diagnostics statuses in the root namespace.
MODEL_HARDWARE = 'carbody'


def ros_name(topic: str) -> str:
    """Return the name a node creates ``topic`` under: relative, unless it is global."""
    return topic if topic in GLOBAL_TOPICS else topic.lstrip('/')


def node_status_name(node_fqn: str, part: str) -> str:
    """
    Return the name of one of the node's /diagnostics statuses, e.g. ``/coach7/node: speed``.

    Prefixed by the fully qualified node name, so that nodes in different namespaces (one per
    coach) never publish statuses of the same name to a diagnostics aggregator.
    """
    return f'{node_fqn}: {part}'


def hardware_id(namespace: str) -> str:
    """Return the node's hardware id in ``namespace``: ``carbody``, or ``coach7/carbody``."""
    space = namespace.strip('/')
    return f'{space}/{MODEL_HARDWARE}' if space else MODEL_HARDWARE


#: The model status of a node in the root namespace (as simulate writes it).
MODEL_STATUS = node_status_name('/' + NODE_NAME, 'model and clock')


def key_value_text(value: object) -> str:
    """Format a KeyValue value as the node does (floats to 9 digits, true/false, none, nan)."""
    if value is None:
        return 'none'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return 'nan' if math.isnan(value) else f'{value:.9g}'
    return str(value)


def status(name: str, level: int, message: str, values: dict, hardware_id: str) -> dict:
    """Return a DiagnosticStatus as the nested dict the bag writer serializes."""
    return {'level': int(level), 'name': name, 'message': message, 'hardware_id': hardware_id,
            'values': [{'key': str(k), 'value': key_value_text(v)} for k, v in values.items()]}


def comfort_status_name(frame: str) -> str:
    """Return the name of the ride_comfort status of the point with this frame_id."""
    return f'ride comfort: {frame}'


def measured_comfort_status_name(frame: str) -> str:
    """
    Return the name of the ride_comfort status measured at the point with this frame_id.

    Beside the predicted ``ride comfort: <frame>`` (unchanged), from that point's IMU.
    """
    return f'ride comfort measured: {frame}'


def comfort_content(snapshot: object) -> tuple[int, str, dict]:
    """
    Return (level, message, values) of a ride_comfort status from a ComfortSnapshot.

    Level by the EN 12299 class of the snapshot (N_MV,z, partial while warming up): OK below
    N = 2, WARN for 'medium' (2 <= N < 4), ERROR from N = 4. While the comfort window holds
    samples predicted without profile under an axle (``covered_fraction`` < 1) at least WARN,
    and STALE when less than MOSTLY_UNCOVERED of it is covered: the indices then describe
    only the covered stretch since the gap, or are withheld (CoveredComfortMonitor).
    """
    values = {key: getattr(snapshot, field) for field, key in COMFORT_FIELDS}
    cls = snapshot.en12299_class
    parts = [cls if cls else 'no comfort class yet']
    covered = snapshot.covered_fraction
    if covered < 1.0:
        parts.insert(0, f'{100 * (1 - covered):.0f} % of the last {snapshot.window_s:g} s '
                        'predicted without track profile under an axle: comfort '
                        + ('withheld' if math.isnan(snapshot.cc_z) else
                           'over the covered stretch since the gap only'))
    if not math.isnan(snapshot.cc_z):
        parts.append(f'Cc_z {snapshot.cc_z:.3f} m/s^2')
    if not math.isnan(snapshot.sperling_wz):
        parts.append(f'Wz {snapshot.sperling_wz:.2f}')
    if snapshot.warming_up:
        parts.append('warming up')
    level = CLASS_LEVELS.get(cls, OK)
    if covered < 1.0:
        level = STALE if covered < MOSTLY_UNCOVERED else max(level, WARN)
    return level, ', '.join(parts), values


def comfort_status(point: str, snapshot: object) -> dict:
    """Return the ride_comfort status of one point from a ComfortSnapshot, as the node does."""
    frame = FRAMES[point]
    return status(comfort_status_name(frame), *comfort_content(snapshot), frame)


class MessageError(RideVibrationError):
    """A message that cannot be read as the node's contract says (e.g. a cloud without x, z)."""


#: PointField datatypes of the profile cloud's fields.
FLOAT32, FLOAT64 = 7, 8
_FLOAT_KINDS = {FLOAT32: 'f4', FLOAT64: 'f8'}


def profile_from_cloud(msg: object) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (chainage m, irregularity m) arrays of a ``track/vertical_profile`` cloud.

    ``msg`` is a sensor_msgs/PointCloud2, from rclpy or decoded from a bag (the same
    attributes). The float fields ``x`` and ``z`` may be FLOAT32 or FLOAT64, either byte order.
    """
    fields = {field.name: field for field in msg.fields}
    missing = [name for name in ('x', 'z') if name not in fields]
    if missing:
        raise MessageError(f'PointCloud2 without field(s) {missing}')
    count = int(msg.width) * int(msg.height)
    step = int(msg.point_step)
    data = msg.data if isinstance(msg.data, (bytes, bytearray, memoryview)) else \
        np.asarray(msg.data, dtype=np.uint8).tobytes()
    if count == 0:
        return np.empty(0), np.empty(0)
    if step <= 0 or len(data) < count * step:
        raise MessageError(f'PointCloud2 data too short: {len(data)} bytes for {count} points '
                           f'of {step} bytes')
    order = '>' if msg.is_bigendian else '<'
    columns = []
    for name in ('x', 'z'):
        field = fields[name]
        kind = _FLOAT_KINDS.get(field.datatype)
        if kind is None or field.count != 1:
            raise MessageError(f'PointCloud2 field {name!r} must be one FLOAT32 or FLOAT64')
        if field.offset + int(kind[1]) > step:
            raise MessageError(f'PointCloud2 field {name!r} lies outside the point')
        dtype = np.dtype({'names': [name], 'formats': [order + kind],
                          'offsets': [field.offset], 'itemsize': step})
        columns.append(np.frombuffer(data, dtype=dtype, count=count)[name].astype(np.float64))
    return columns[0], columns[1]


def find_topic(names: Iterable[str], wanted: str) -> str | None:
    """Return the bag topic that is ``wanted``: exact, without the slash, or a unique suffix."""
    names = list(names)
    bare = wanted.lstrip('/')
    for name in names:
        if name.lstrip('/') == bare:
            return name
    suffix = [name for name in names if name.endswith('/' + bare)]
    return suffix[0] if len(suffix) == 1 else None


def require_topics(topics: dict[str, str], wanted: dict[str, str], path: object) -> dict[str, str]:
    """
    Map each wanted topic (name -> type) to the bag's name; raise naming what is missing.

    ``topics`` is the bag's name -> type. The error is one line: what is missing (or has the
    wrong type) and what the bag holds.
    """
    found, problems = {}, []
    for name, msgtype in wanted.items():
        actual = find_topic(topics, name)
        if actual is None:
            problems.append(f'{name} ({msgtype.replace("/msg/", "/")})')
        elif topics[actual] != msgtype:
            problems.append(f'{name} as {msgtype} (it is {topics[actual]})')
        else:
            found[name] = actual
    if problems:
        held = ', '.join(f'{n} ({t.replace("/msg/", "/")})' for n, t in sorted(topics.items()))
        raise RideVibrationError(f'{path}: missing topic(s) {", ".join(problems)}; the bag has '
                                 f'{held or "no topics"}')
    return found
