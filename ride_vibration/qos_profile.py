"""
A topic's QoS profile as rosbag2 records it, below every layer that uses it.

One type for the bag files (``bag/qos.py`` parses and dumps it), the node's contract
(``topics``) and the rclpy conversions (``ros/conversions.py``).
"""

from __future__ import annotations

import dataclasses

#: RMW_DURATION_INFINITE as rmw reports it, (sec, nsec).
INFINITE = (9223372036, 854775807)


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
