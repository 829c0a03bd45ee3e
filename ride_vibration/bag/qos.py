"""
QoS profiles as rosbag2 stores them, parsed and dumped by ``rosbags`` (both forms).

rosbag2 writes a topic's offered profiles as a list of mappings in metadata.yaml version 9
(policy names) and as YAML text in older versions and in MCAP channel metadata (policy
numbers before Jazzy, names since). ``rosbags.rosbag2.metadata`` parses both forms and dumps
version 9; this module only converts its ``Qos`` to the project's ``QosProfile`` (policies as
the lower-case names that metadata.yaml uses) and parses channel text with the limited YAML
loader first (the text comes from an untrusted file).
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import yaml
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.rosbag2.metadata import parse_qos as rosbags_parse_qos

from ride_vibration import safe_yaml
from ride_vibration.errors import RideVibrationError
from ride_vibration.qos_profile import INFINITE, QosProfile

# The Foxy-era "infinities" rosbag2 maps to RMW_DURATION_INFINITE.
_OLD_INFINITES = {(2147483647, 4294967295), (2147483647, 2147483647)}


def _to_rosbags(profile: QosProfile) -> Qos:
    """Return the profile as rosbags' ``Qos``."""
    return Qos(QosHistory[profile.history.upper()], profile.depth,
               QosReliability[profile.reliability.upper()],
               QosDurability[profile.durability.upper()], QosTime(*profile.deadline),
               QosTime(*profile.lifespan), QosLiveliness[profile.liveliness.upper()],
               QosTime(*profile.liveliness_lease_duration),
               profile.avoid_ros_namespace_conventions)


def _from_rosbags(qos: Qos) -> QosProfile:
    """Return rosbags' ``Qos`` as a profile (durations checked, old infinities mapped)."""
    def duration(value: QosTime, what: str) -> tuple[int, int]:
        pair = (safe_yaml.finite_int(value.sec, f'QoS {what} sec', -2 ** 63),
                safe_yaml.finite_int(value.nsec, f'QoS {what} nsec', -2 ** 63))
        return INFINITE if pair in _OLD_INFINITES else pair

    return QosProfile(qos.history.name.lower(),
                      safe_yaml.finite_int(qos.depth, 'QoS depth', 0, 2 ** 31 - 1),
                      qos.reliability.name.lower(), qos.durability.name.lower(),
                      duration(qos.deadline, 'deadline'), duration(qos.lifespan, 'lifespan'),
                      qos.liveliness.name.lower(),
                      duration(qos.liveliness_lease_duration, 'liveliness lease'),
                      bool(qos.avoid_ros_namespace_conventions))


RELIABLE = QosProfile()
SENSOR_DATA = QosProfile(depth=5, reliability='best_effort')


def dump_qos(profiles: Sequence[QosProfile]) -> list[dict[str, Any]]:
    """Return profiles as the list that metadata.yaml version 9 holds."""
    return dump_qos_v9([_to_rosbags(p) for p in profiles])


def qos_yaml(profiles: Sequence[QosProfile]) -> str:
    """Return profiles as the YAML text of an MCAP channel's ``offered_qos_profiles``."""
    if not profiles:
        return ''
    return yaml.safe_dump(dump_qos(profiles), default_flow_style=False, sort_keys=False).strip()


def parse_qos(value: str | Iterable[Any] | None) -> list[QosProfile]:
    """Parse offered QoS profiles in any form rosbag2 wrote (v9 list, YAML text, '')."""
    if value is None or value == '':
        return []
    if isinstance(value, str):
        value = safe_yaml.load(value, 'offered_qos_profiles')
        if value is None:
            return []
    if isinstance(value, dict):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise RideVibrationError('QoS profiles are not a list of mappings')
    try:
        parsed = rosbags_parse_qos(value)
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise RideVibrationError(f'QoS profile is malformed ({type(err).__name__}: '
                                 f'{str(err)[:80]})') from None
    return [_from_rosbags(q) for q in parsed]
