"""
``replay``: publish a bag's messages with their original timing, optionally with /clock.

Each message is published (as its CDR bytes, no deserialization) when the wall clock since
the start, times ``--rate``, reaches its log time since the bag's first message plus
``--start-offset``. Publishers offer the QoS the bag recorded (as ``ros2 bag play``). With
``--clock`` a ``rosgraph_msgs/Clock`` on /clock follows the bag's time at the given rate
(100 Hz by default), so a node with ``use_sim_time`` re-runs the session; a recorded /clock
is then not replayed. ``--inputs-only`` replays only the node's inputs (speed, profile,
position fixes), for a live node re-running the session: replaying its recorded outputs too
would put a second publisher beside it on ``carbody/accel/*``. Exits 0 at the end of the bag
(never with ``--loop``) and on SIGINT or SIGTERM.

Usage: ``replay BAG [--rate R] [--loop] [--topics T ... | --inputs-only] [--start-offset S]
[--clock [HZ]] [--delay S] [--wait-for-subscribers S] [--ros-args ...]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Sequence

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock

from ride_vibration import topics as contract
from ride_vibration.bag import open_bag
from ride_vibration.bag.reader import BagReader
from ride_vibration.argtypes import OneLineParser, non_negative_float, positive_float
from ride_vibration.errors import LimitError, RideVibrationError
from ride_vibration.executable import ends_process
from ride_vibration.limits import CLOCK_RATE, require
from ride_vibration.ros import init_rclpy, without_ros_args
from ride_vibration.ros.bag_support import message_class, rclpy_qos
from ride_vibration.stopping import STOP, StopRequest

NODE_NAME = contract.PLAYER_NODE_NAME
PUBLISHER_DEPTH = 1000
#: Longest single sleep, so that a stop signal is seen quickly.
MAX_SLEEP_S = 0.05


class Player(Node):
    """Publishers for a bag's topics, and the loop that replays it."""

    def __init__(self, bag: BagReader, topics: Sequence[str] | None, clock_hz: float | None
                 ) -> None:
        """Create a publisher per replayed topic (and /clock if ``clock_hz``)."""
        super().__init__(NODE_NAME)
        self.bag = bag
        chosen = list(bag.topics) if topics is None else list(topics)
        missing = [t for t in chosen if t not in bag.topics]
        if missing:
            raise RideVibrationError(f'{bag.path}: no topic(s) {missing} in the bag')
        self.clock_hz = clock_hz
        self.publishers_by_topic = {}
        for topic in chosen:
            info = bag.topics[topic]
            if clock_hz and topic == '/clock':
                continue
            try:
                cls = message_class(info.msgtype)
            except RideVibrationError as err:
                self.get_logger().warning(f'{topic}: {err}; not replayed')
                continue
            self.publishers_by_topic[topic] = self.create_publisher(
                cls, topic, rclpy_qos(info.qos, PUBLISHER_DEPTH))
        self.clock_publisher = (self.create_publisher(Clock, '/clock', QoSProfile(depth=10))
                                if clock_hz else None)
        self.published = 0
        self.clock_published = 0

    def wait_for_subscribers(self, timeout_s: float, stop: StopRequest) -> bool:
        """Wait until every publisher has a subscriber (or the timeout); True if all have."""
        end = time.monotonic() + timeout_s
        publishers = list(self.publishers_by_topic.values())
        if self.clock_publisher is not None:
            publishers.append(self.clock_publisher)
        while not stop and time.monotonic() < end:
            if all(p.get_subscription_count() > 0 for p in publishers):
                return True
            time.sleep(0.02)
        return False

    def _publish_clock(self, bag_ns: int) -> None:
        sec, nanosec = divmod(bag_ns, 1_000_000_000)
        msg = Clock()
        msg.clock.sec = sec
        msg.clock.nanosec = nanosec
        self.clock_publisher.publish(msg)
        self.clock_published += 1

    def play_once(self, rate: float, start_offset_s: float, stop: StopRequest) -> bool:
        """Replay the bag once; return False if a stop signal ended it early."""
        origin = self.bag.start_ns + int(round(start_offset_s * 1e9))
        wall0 = time.monotonic_ns()
        # Clock ticks at clock_hz of wall time: that many bag ns apart.
        clock_step = int(rate * 1e9 / self.clock_hz) if self.clock_publisher else None
        next_clock = origin

        def wall_of(bag_ns: int) -> int:
            return wall0 + int((bag_ns - origin) / rate)

        def wait_until(bag_ns: int) -> bool:
            nonlocal next_clock
            while True:
                if stop:
                    return False
                if clock_step is not None and next_clock <= bag_ns:
                    target = wall_of(next_clock)
                else:
                    target = wall_of(bag_ns)
                delay = (target - time.monotonic_ns()) / 1e9
                if delay > 0:
                    time.sleep(min(delay, MAX_SLEEP_S))
                    continue
                if clock_step is not None and next_clock <= bag_ns:
                    self._publish_clock(next_clock)
                    next_clock += clock_step
                    continue
                return True

        for topic, t, data in self.bag.raw_messages(list(self.publishers_by_topic)):
            if t < origin:
                continue
            if not wait_until(t):
                return False
            self.publishers_by_topic[topic].publish(bytes(data))
            self.published += 1
        if clock_step is not None:
            if not wait_until(self.bag.end_ns):
                return False
            self._publish_clock(self.bag.end_ns)
        return True

    def wait_for_acks(self, timeout_s: float) -> None:
        """Give reliable subscribers a moment to acknowledge the last messages."""
        for publisher in self.publishers_by_topic.values():
            publisher.wait_for_all_acked(Duration(seconds=timeout_s))


def input_topics(bag: BagReader) -> list[str]:
    """Return the bag's topics that are the node's inputs (also under a namespace)."""
    found = [contract.find_topic(bag.topics, topic) for topic in contract.NODE_INPUTS]
    found = [topic for topic in found if topic is not None]
    if not found:
        raise RideVibrationError(f'{bag.path}: none of the node\'s inputs '
                                 f'({", ".join(contract.NODE_INPUTS)}) is in the bag')
    return found


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """Parse the command line (ROS arguments already removed)."""
    parser = OneLineParser(prog='replay', description=__doc__.splitlines()[0])
    parser.add_argument('bag', help='bag directory (or .mcap file)')
    parser.add_argument('--rate', '-r', type=positive_float, default=1.0,
                        help='playback speed factor (default 1)')
    parser.add_argument('--loop', '-l', action='store_true', help='play again and again')
    chosen = parser.add_mutually_exclusive_group()
    chosen.add_argument('--topics', nargs='+', metavar='T', help='topics to replay '
                        '(default: all)')
    chosen.add_argument('--inputs-only', action='store_true',
                        help="replay only the node's inputs (speed, track profile, position "
                        'fixes), e.g. for a live node re-running the session')
    parser.add_argument('--start-offset', type=non_negative_float, default=0.0, metavar='S',
                        help='start this many seconds into the bag')
    parser.add_argument('--clock', nargs='?', type=positive_float, const=100.0, metavar='HZ',
                        help='publish /clock following the bag time, HZ times a second of wall '
                        f'time (default 100, at most {CLOCK_RATE.maximum:g})')
    parser.add_argument('--delay', '-d', type=non_negative_float, default=0.0, metavar='S',
                        help='sleep this long after creating the publishers')
    parser.add_argument('--wait-for-subscribers', type=non_negative_float, default=0.0,
                        metavar='S',
                        help='wait up to S seconds until every topic has a subscriber')
    options = parser.parse_args(argv)
    if options.clock is not None:
        try:
            require(CLOCK_RATE, options.clock, '--clock')
        except LimitError as err:
            parser.error(str(err))
    return options


@ends_process('replay')
def main(args: Sequence[str] | None = None) -> int:
    """Replay a bag; return the exit code (0 at its end or on SIGINT/SIGTERM)."""
    argv = list(sys.argv if args is None else ['replay', *args])
    try:
        options = parse_args(without_ros_args(argv)[1:])
    except RideVibrationError as err:
        sys.stderr.write(f'replay: error: {err}\n')
        return 2
    stop = STOP.install()
    try:
        bag = open_bag(options.bag)
    except RideVibrationError as err:
        sys.stderr.write(f'replay: error: {err}\n')
        return 2
    stop.running()
    try:
        init_rclpy(argv)
    except RideVibrationError as err:
        bag.close()
        sys.stderr.write(f'replay: error: {err}\n')
        return 2
    node = None
    try:
        node = Player(bag, input_topics(bag) if options.inputs_only else options.topics,
                      options.clock)
        if options.wait_for_subscribers:
            node.wait_for_subscribers(options.wait_for_subscribers, stop)
        end = time.monotonic() + options.delay
        while not stop and time.monotonic() < end:
            time.sleep(min(MAX_SLEEP_S, max(0.0, end - time.monotonic())))
        while node.play_once(options.rate, options.start_offset, stop) and options.loop \
                and not stop:
            pass  # (a bag with nothing to play loops at once: the stop is checked here too)
        if not stop:
            node.wait_for_acks(2.0)
        sys.stderr.write(f'replay: published {node.published} messages'
                         + (f' and {node.clock_published} clock ticks' if options.clock
                            else '') + '\n')
    except RideVibrationError as err:
        sys.stderr.write(f'replay: error: {err}\n')
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        bag.close()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
