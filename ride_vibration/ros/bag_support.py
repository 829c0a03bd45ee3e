"""What ``record`` and ``replay`` share: message classes and QoS conversions."""

from __future__ import annotations

import dataclasses
import importlib
from typing import Any

from rclpy.duration import Duration
from rclpy.qos import QoSProfile

from ride_vibration.errors import RideVibrationError
from ride_vibration.qos_profile import QosProfile
from ride_vibration.ros import conversions

_INFINITE_NS = 9223372036854775807


def message_class(msgtype: str) -> Any:
    """Import the message class of ``pkg/msg/Name`` (rosidl_runtime_py is not on PyPI)."""
    try:
        package, kind, name = msgtype.split('/')
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ValueError, ImportError, AttributeError):
        raise RideVibrationError(f'message type {msgtype!r} is not installed') from None


def _pair(duration: Duration) -> tuple[int, int]:
    ns = duration.nanoseconds
    if ns >= _INFINITE_NS or ns < 0:
        ns = _INFINITE_NS
    return divmod(ns, 1_000_000_000)


def bag_qos(profile: QoSProfile) -> QosProfile:
    """Return an rclpy QoS profile (a publisher's offer) as the bag records it."""
    return QosProfile(
        history=profile.history.name.lower(), depth=int(profile.depth),
        reliability=profile.reliability.name.lower(),
        durability=profile.durability.name.lower(), deadline=_pair(profile.deadline),
        lifespan=_pair(profile.lifespan), liveliness=profile.liveliness.name.lower(),
        liveliness_lease_duration=_pair(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def rclpy_qos(recorded: list[QosProfile], depth: int) -> QoSProfile:
    """
    Return the QoS to offer when replaying a topic recorded with these offers.

    Like ``ros2 bag play``: the recorded reliability and durability if all publishers agreed
    (else reliable, volatile), keep-last ``depth``; deadline, lifespan and liveliness as
    recorded when the offers agree. Converted by the one conversion, conversions.rclpy_qos.
    """
    offer = QosProfile(depth=depth)
    first = recorded[0] if recorded else None
    if first is not None and all(
            (p.reliability, p.durability, p.deadline, p.liveliness,
             p.liveliness_lease_duration) == (first.reliability, first.durability,
                                              first.deadline, first.liveliness,
                                              first.liveliness_lease_duration)
            for p in recorded):
        offer = dataclasses.replace(
            first, history='keep_last', depth=depth,
            reliability='best_effort' if first.reliability == 'best_effort' else 'reliable',
            durability=('transient_local' if first.durability == 'transient_local'
                        else 'volatile'),
            liveliness=('manual_by_topic' if first.liveliness == 'manual_by_topic'
                        else 'automatic'), avoid_ros_namespace_conventions=False)
    return conversions.rclpy_qos(offer)
