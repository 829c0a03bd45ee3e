"""
A process that floods one of the node's inputs as fast as it can (the floods bench and tests).

``python -m ride_vibration.ros.flooder KIND COUNT [--from M --to M] [--before S] [--after S]``:
KIND ``speed`` sends speed at 50 Hz for ``--before`` s, then COUNT speed messages at once
(stamps 1 µs apart), then 50 Hz again for ``--after`` s; ``points`` sends COUNT single profile
samples at chainages uniform in [--from, --to]; ``clouds`` sends COUNT clouds of 20 000 such
samples, five a second. Messages go out as CDR bytes; it prints what it sent as one JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Sequence

import numpy as np
import rclpy
from geometry_msgs.msg import PointStamped, TwistStamped
from rclpy.publisher import Publisher
from rclpy.serialization import serialize_message
from sensor_msgs.msg import PointCloud2

from ride_vibration.ros.conversions import (INPUT_QOS, cloud_from_profile, point_from_sample,
                                            twist_from_speed)

SPEED = 30.0
TRAILING = 10
TOPICS = {'speed': (TwistStamped, 'speed'), 'points': (PointStamped,
                                                       'track/vertical_irregularity'),
          'clouds': (PointCloud2, 'track/vertical_profile')}


def main(argv: Sequence[str] | None = None) -> int:
    """Flood one input as the command line says; print what was sent."""
    parser = argparse.ArgumentParser()
    parser.add_argument('kind', choices=sorted(TOPICS))
    parser.add_argument('count', type=int)
    parser.add_argument('--from', dest='lo', type=float, default=0.0)
    parser.add_argument('--to', dest='hi', type=float, default=400.0)
    parser.add_argument('--before', type=float, default=0.0)
    parser.add_argument('--after', type=float, default=0.0)
    args = parser.parse_args(argv)
    rclpy.init()
    node = rclpy.create_node('flood_publisher')
    msg_type, topic = TOPICS[args.kind]
    pub = node.create_publisher(msg_type, topic, INPUT_QOS)
    while pub.get_subscription_count() == 0:
        time.sleep(0.05)
    time.sleep(0.5)  # let the subscriber's side match too
    rng = np.random.default_rng(11)
    flood = {'speed': _flood_speed, 'points': _flood_points, 'clouds': _flood_clouds}
    sent, flood_s = flood[args.kind](pub, args, rng)
    sys.stdout.write(json.dumps({'sent': sent, 'flood_s': round(flood_s, 2)}) + '\n')
    node.destroy_node()
    rclpy.shutdown()
    return 0


def _steady(pub: Publisher, seconds: float) -> int:
    """Send speed at 50 Hz for ``seconds``; return how many messages."""
    sent = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pub.publish(serialize_message(twist_from_speed(time.time_ns(), SPEED)))
        sent += 1
        time.sleep(0.02)
    return sent


def _flood_speed(pub: Publisher, args: argparse.Namespace,
                 rng: np.random.Generator) -> tuple[int, float]:
    """Send speed steadily, then ``count`` at once, then steadily; return (sent, flood s)."""
    sent = _steady(pub, args.before)
    start = time.monotonic()
    stamp = time.time_ns()
    for _ in range(args.count):
        stamp += 1000
        pub.publish(serialize_message(twist_from_speed(stamp, SPEED)))
    sent += args.count
    flood_s = time.monotonic() - start
    return sent + _steady(pub, args.after), flood_s


def _flood_points(pub: Publisher, args: argparse.Namespace,
                  rng: np.random.Generator) -> tuple[int, float]:
    """Send ``count`` profile samples at once, then a few more; return (sent, flood s)."""
    start = time.monotonic()
    x = rng.uniform(args.lo, args.hi, args.count)
    for xi, zi in zip(x.tolist(), rng.normal(0.0, 1e-3, args.count).tolist()):
        pub.publish(serialize_message(point_from_sample(0, xi, zi)))
    sent = args.count
    flood_s = time.monotonic() - start
    # A source goes on after a burst: a loss at the burst's end then shows as a gap in
    # the sequence numbers, like any other (the node cannot see a loss nothing follows).
    time.sleep(0.5)
    for xi in np.linspace(args.lo, args.hi, TRAILING).tolist():
        pub.publish(serialize_message(point_from_sample(0, xi, 0.0)))
        sent += 1
        time.sleep(0.02)
    return sent, flood_s


def _flood_clouds(pub: Publisher, args: argparse.Namespace,
                  rng: np.random.Generator) -> tuple[int, float]:
    """Send ``count`` clouds of 20 000 samples, five a second; return (samples, flood s)."""
    start = time.monotonic()
    sent = 0
    for _ in range(args.count):
        x = rng.uniform(args.lo, args.hi, 20000)
        pub.publish(cloud_from_profile(0, x, rng.normal(0.0, 1e-3, x.size)))
        sent += x.size
        time.sleep(0.2)
    return sent, time.monotonic() - start


if __name__ == '__main__':
    sys.exit(main())
