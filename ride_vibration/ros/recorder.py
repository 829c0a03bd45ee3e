"""
``record``: write topics to a rosbag2 MCAP bag until SIGINT or SIGTERM.

By default it records the node's inputs and outputs (and /clock when someone publishes it).
Topics are found in the ROS graph with their types and keep being looked for while recording,
so a publisher that starts later is recorded from its first message. Subscriptions are raw
(CDR bytes, no deserialization), with a QoS that connects to every publisher: reliable when
all publishers offer it, otherwise best effort; transient local when all offer it; the queues
are deep. Every TAKE_PERIOD_S the recorder takes what every subscription holds in one pass,
without the executor (whose wake-up per message cost more than the writes: see
``Recorder.take_pending``); the executor runs only at each discovery, for the middleware's
events (an incompatible QoS is logged). On SIGINT or SIGTERM the recorder keeps taking
what the middleware already received until the queues are empty, then closes the bag
(metadata.yaml included) and exits 0. Chunks reach the disk at least once a second, so a
SIGKILL loses at most about a second; ``ride_vibration.bag.recover_bag`` repairs such a bag.
When the disk refuses a write (full, I/O error) the recorder stops, completes the bag with what
is on disk (last whole chunk, summary, metadata.yaml), says so in one line and exits 1. Topic
names are checked before anything is created (exit 2).

Usage: ``record [--out DIR] [--topics T ...] [--compression zstd] [--split-size MB]
[--split-duration S] [--ros-args ...]``; a status line (messages per topic, size) goes to
stderr about once a second.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Sequence

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.exceptions import InvalidTopicNameException
from rclpy.validate_full_topic_name import validate_full_topic_name
from rclpy.validate_topic_name import validate_topic_name

from ride_vibration import topics as contract
from ride_vibration.bag import BagWriteError, BagWriter, default_bag_name
from ride_vibration.argtypes import positive_float
from ride_vibration.errors import RideVibrationError
from ride_vibration.executable import ends_process
from ride_vibration.ros import init_rclpy, without_ros_args
from ride_vibration.ros.bag_support import bag_qos, message_class
from ride_vibration.stopping import STOP, StopRequest

NODE_NAME = contract.RECORDER_NODE_NAME
#: The node's inputs and outputs, and /clock; relative names follow the recorder's namespace.
DEFAULT_TOPICS = tuple(contract.ros_name(t) for t in (
    *contract.NODE_INPUTS, *contract.NODE_OUTPUTS, contract.CLOCK))
#: Best-effort subscription queue: 10 s of a 1 kHz stream.
QUEUE_DEPTH = 10000
#: Chunk size of the recorder's bag; chunks are also written at least once a second.
CHUNK_SIZE = 256 * 1024
#: Most messages of one topic written per pass over the subscriptions.
TAKE_MAX = 1000
#: Seconds between two passes over the subscriptions: 4 messages of a 200 Hz topic, far
#: within the queues (QUEUE_DEPTH, or keep-all); the pass is the recorder's only wake-up.
TAKE_PERIOD_S = 0.02
DISCOVERY_PERIOD_S = 0.25
STATUS_PERIOD_S = 1.0
#: On a stop signal, keep taking what the middleware holds that was published before the
#: signal: a topic's drain ends at its first later message, or when nothing came for
#: DRAIN_QUIET_S (at most DRAIN_MAX_S; a second SIGINT stops at once).
DRAIN_QUIET_S = 0.3
DRAIN_MAX_S = 10.0


def subscription_qos(offers: Sequence[QoSProfile]) -> QoSProfile:
    """
    Return the QoS that receives from all these publishers and loses nothing it can keep.

    Reliable publishers get a reliable keep-all subscription: a recorder that falls behind
    slows them down (flow control) instead of dropping from its queue. Otherwise best effort
    with a deep keep-last queue.
    """
    reliable = bool(offers) and all(
        o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    transient = bool(offers) and all(
        o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if reliable else HistoryPolicy.KEEP_LAST,
        depth=QUEUE_DEPTH if not reliable else 1000,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient
                    else DurabilityPolicy.VOLATILE))


class Recorder(Node):
    """Subscribe to the chosen topics as they appear and write every message to a bag."""

    def __init__(self, bag: BagWriter, topics: Sequence[str]) -> None:
        """Prepare the recorder; call ``discover()`` to subscribe to what exists."""
        # No parameter services: six fewer entities in every wait of the executor.
        super().__init__(NODE_NAME, start_parameter_services=False)
        self.bag = bag
        self.wanted = list(dict.fromkeys(self.resolve_topic_name(t) for t in topics))
        self.received = 0
        self._recording: dict[str, object] = {}
        self._refused: set[str] = set()

    def discover(self) -> None:
        """Subscribe to each wanted topic that has appeared in the graph since last time."""
        types = dict(self.get_topic_names_and_types())
        for topic in self.wanted:
            if topic in self._recording or topic in self._refused or topic not in types:
                continue
            offers = [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
            if not offers:
                continue  # only subscribers so far: wait for a publisher's offer
            msgtype = types[topic][0]
            if len(types[topic]) > 1:
                self.get_logger().warning(f'{topic} has several types {types[topic]}; '
                                          f'recording {msgtype}')
            try:
                cls = message_class(msgtype)
            except RideVibrationError as err:
                self.get_logger().warning(f'{topic}: {err}; not recorded')
                self._refused.add(topic)
                continue
            self.bag.add_topic(topic, msgtype, [bag_qos(o) for o in offers])
            self._recording[topic] = self.create_subscription(
                cls, topic, self._writer(topic), subscription_qos(offers), raw=True)
            self.get_logger().info(f'recording {topic} ({msgtype})')

    def _writer(self, topic: str):
        bag = self.bag
        clock = self.get_clock()

        def write(data: bytes) -> None:
            bag.write(topic, clock.now().nanoseconds, data)
            self.received += 1
        return write

    def take_pending(self) -> None:
        """
        Write everything the subscriptions hold now, without the executor.

        The executor runs one callback per wake-up, and its wake-up (a wait set of every
        subscription and its events, built in Python) costs more than the write: with one
        coach's topics it took 84 % of the recorder's time, a third of a core. One pass per
        TAKE_PERIOD_S takes the same messages at a fraction of that.
        """
        clock = self.get_clock()
        for topic, sub in self._recording.items():
            with sub.handle:
                for _ in range(TAKE_MAX):  # bounded: the loop still sees a stop in time
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                    if taken is None:
                        break
                    self.bag.write(topic, clock.now().nanoseconds, taken[0])
                    self.received += 1

    def drain(self, published_before_ns: int) -> None:
        """
        Write what the subscriptions still hold that was published before a stop signal.

        Publishers that keep running do not keep the recorder alive: a message published
        after ``published_before_ns`` (system time, the DDS source timestamp) ends the drain
        of its topic and is not written.
        """
        clock = self.get_clock()
        pending = dict(self._recording)
        start = quiet_since = time.monotonic()
        while pending and time.monotonic() - start < DRAIN_MAX_S:
            took = False
            for topic, sub in list(pending.items()):
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                if taken is None:
                    continue
                data, info = taken
                if info['source_timestamp'] > published_before_ns:
                    del pending[topic]
                    continue
                self.bag.write(topic, clock.now().nanoseconds, data)
                self.received += 1
                took = True
            now = time.monotonic()
            if took:
                quiet_since = now
            elif now - quiet_since >= DRAIN_QUIET_S:
                break
            else:
                time.sleep(0.005)

    def status(self) -> str:
        """Return a one-line status: messages per topic and bytes written."""
        counts = self.bag.counts()
        parts = ' '.join(f'{t}={n}' for t, n in counts.items())
        return (f'recording {self.bag.path}: {sum(counts.values())} msgs, '
                f'{self.bag.size_bytes / 2 ** 20:.1f} MiB [{parts or "waiting for topics"}]')


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """Parse the command line (ROS arguments already removed)."""
    parser = argparse.ArgumentParser(prog='record', description=__doc__.splitlines()[0])
    parser.add_argument('--out', '-o', help='bag directory to create (default: '
                        'rosbag2_YYYY_MM_DD-HH_MM_SS)')
    parser.add_argument('--topics', nargs='+', default=list(DEFAULT_TOPICS), metavar='T',
                        help='topics to record (default: the node\'s inputs and outputs)')
    parser.add_argument('--compression', choices=('zstd', 'none'), default='none',
                        help='MCAP chunk compression')
    parser.add_argument('--split-size', type=positive_float, metavar='MB',
                        help='start a new file after this many MB (10^6 bytes)')
    parser.add_argument('--split-duration', type=positive_float, metavar='S',
                        help='start a new file after this many seconds of messages')
    return parser.parse_args(argv)


def _status(line: str, final: bool = False) -> None:
    if sys.stderr.isatty():
        sys.stderr.write('\r\x1b[K' + line + ('\n' if final else ''))
    else:
        sys.stderr.write(line + '\n')
    sys.stderr.flush()


@ends_process('record')
def main(args: Sequence[str] | None = None) -> int:
    """Record until SIGINT or SIGTERM; return the exit code (0 on a clean stop)."""
    argv = list(sys.argv if args is None else ['record', *args])
    try:
        options = parse_args(without_ros_args(argv)[1:])
    except RideVibrationError as err:
        sys.stderr.write(f'record: error: {err}\n')
        return 2
    problem = _bad_topic(options.topics)  # before anything is created
    if problem:
        sys.stderr.write(f'record: error: {problem}\n')
        return 2
    stop = STOP.install()
    stop.running()  # from here on the bag must be closed whatever comes
    try:
        init_rclpy(argv)
    except RideVibrationError as err:
        sys.stderr.write(f'record: error: {err}\n')
        return 2
    try:
        bag = _open_bag(options)
    except RideVibrationError as err:
        rclpy.try_shutdown()
        sys.stderr.write(f'record: error: {err}\n')
        return 2
    _record(bag, Recorder(bag, options.topics), stop)
    if bag.failed is not None:
        sys.stderr.write(f'record: error: {bag.failed}; kept {bag.message_count} messages '
                         f'in {bag.file_count} file(s)\n')
        return 1
    sys.stderr.write(f'record: wrote {bag.path} ({bag.message_count} messages, '
                     f'{bag.file_count} file(s))\n')
    return 0


def _bad_topic(names: Sequence[str]) -> str:
    """Return why the first name that is not a topic name is not one ('' if all are)."""
    for topic in names:
        try:
            validate_topic_name(topic)
            validate_full_topic_name(topic if topic.startswith('/') else '/' + topic.lstrip('~/'))
        except InvalidTopicNameException as err:
            reason = str(err).splitlines()[0].rstrip(':') if str(err) else 'invalid'
            return f'--topics {topic!r} is not a topic name ({reason})'
    return ''


def _open_bag(options: argparse.Namespace) -> BagWriter:
    """Create the bag the command line asks for, open for writing."""
    return BagWriter(
        options.out or default_bag_name(), compression=options.compression,
        split_size_bytes=None if options.split_size is None else int(
            options.split_size * 1e6),
        split_duration_s=options.split_duration, chunk_size=CHUNK_SIZE,
        custom_data={'recorded_by': 'ride_vibration record'}).open()


def _record(bag: BagWriter, node: Recorder, stop: StopRequest) -> None:
    """Spin ``node`` until ``stop``, drain it, then close the bag and shut ROS down."""
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        next_discovery = next_status = time.monotonic()
        while not stop:
            now = time.monotonic()
            if now >= next_discovery:
                node.discover()
                executor.spin_once(timeout_sec=0.0)  # the middleware's events (QoS)
                next_discovery = now + DISCOVERY_PERIOD_S
            if now >= next_status:
                bag.flush()
                _status(node.status())
                next_status = now + STATUS_PERIOD_S
            node.take_pending()
            time.sleep(max(0.0, now + TAKE_PERIOD_S - time.monotonic()))
        node.drain(stop.at_ns)
    except BagWriteError:
        pass  # the disk refused a write: close what is on disk, say so below
    finally:
        bag.close()
        _status(node.status(), final=True)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
