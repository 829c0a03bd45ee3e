"""QoS profiles as rosbag2 stores them: metadata v9 lists, and the older string forms."""

from __future__ import annotations

import dataclasses
from typing import Any, Iterable, Sequence

import yaml

from ride_vibration.errors import RideVibrationError

# rmw's enum values, the form of metadata versions 4 to 8 (strings since version 9).
HISTORY = ('system_default', 'keep_last', 'keep_all', 'unknown')
RELIABILITY = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
DURABILITY = ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available')
LIVELINESS = ('system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown',
              'best_available')

# RMW_DURATION_INFINITE as rmw reports it, and the Foxy-era "infinities" rosbag2 maps to it.
INFINITE = (9223372036, 854775807)
_OLD_INFINITES = {(2147483647, 4294967295), (2147483647, 2147483647), (9223372036, 854775807)}


@dataclasses.dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile of a topic's publisher, as rosbag2 records it."""

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline: tuple[int, int] = INFINITE
    lifespan: tuple[int, int] = INFINITE
    liveliness: str = 'automatic'
    liveliness_lease_duration: tuple[int, int] = INFINITE
    avoid_ros_namespace_conventions: bool = False

    def to_dict(self) -> dict[str, Any]:
        """Return the profile as a metadata v9 mapping (policy names, sec/nsec durations)."""
        return {
            'history': self.history,
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': {'sec': self.deadline[0], 'nsec': self.deadline[1]},
            'lifespan': {'sec': self.lifespan[0], 'nsec': self.lifespan[1]},
            'liveliness': self.liveliness,
            'liveliness_lease_duration': {'sec': self.liveliness_lease_duration[0],
                                          'nsec': self.liveliness_lease_duration[1]},
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }


RELIABLE = QosProfile()
SENSOR_DATA = QosProfile(depth=5, reliability='best_effort')


def dump_qos(profiles: Sequence[QosProfile]) -> list[dict[str, Any]]:
    """Return profiles as the list that metadata.yaml version 9 holds."""
    return [p.to_dict() for p in profiles]


def qos_yaml(profiles: Sequence[QosProfile]) -> str:
    """Return profiles as the YAML text of an MCAP channel's ``offered_qos_profiles``."""
    if not profiles:
        return ''
    return yaml.safe_dump(dump_qos(profiles), default_flow_style=False, sort_keys=False).strip()


def _policy(value: Any, names: tuple[str, ...], what: str) -> str:
    if isinstance(value, bool):
        raise RideVibrationError(f'QoS {what} {value!r} is not a policy')
    if isinstance(value, int):
        if 0 <= value < len(names):
            return names[value]
        raise RideVibrationError(f'QoS {what} {value} is out of range')
    text = str(value).lower()
    if text not in names:
        raise RideVibrationError(f'QoS {what} {value!r} is unknown')
    return text


def _duration(value: Any) -> tuple[int, int]:
    if not isinstance(value, dict):
        return INFINITE
    pair = (int(value.get('sec', 0)), int(value.get('nsec', 0)))
    return INFINITE if pair in _OLD_INFINITES else pair


def _profile(node: Any) -> QosProfile:
    if not isinstance(node, dict):
        raise RideVibrationError(f'QoS profile {node!r} is not a mapping')
    return QosProfile(
        history=_policy(node.get('history', 1), HISTORY, 'history'),
        depth=int(node.get('depth', 0)),
        reliability=_policy(node.get('reliability', 1), RELIABILITY, 'reliability'),
        durability=_policy(node.get('durability', 2), DURABILITY, 'durability'),
        deadline=_duration(node.get('deadline')),
        lifespan=_duration(node.get('lifespan')),
        liveliness=_policy(node.get('liveliness', 1), LIVELINESS, 'liveliness'),
        liveliness_lease_duration=_duration(node.get('liveliness_lease_duration')),
        avoid_ros_namespace_conventions=bool(node.get('avoid_ros_namespace_conventions', False)),
    )


def parse_qos(value: str | Iterable[Any] | None) -> list[QosProfile]:
    """Parse offered QoS profiles in any form rosbag2 wrote (v9 list, YAML text, '')."""
    if value is None or value == '':
        return []
    if isinstance(value, str):
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError as err:
            raise RideVibrationError(f'QoS profiles are not valid YAML: {err}') from None
        if value is None:
            return []
    if isinstance(value, dict):
        value = [value]
    if not isinstance(value, list):
        raise RideVibrationError(f'QoS profiles {value!r} are not a list')
    return [_profile(node) for node in value]
