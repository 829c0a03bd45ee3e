"""Helpers for the node and telemetry_sim tests: an in-test rclpy probe node and references."""

from __future__ import annotations

import time
from typing import Callable

import numpy as np
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped

from ride_vibration.model.statespace import POINTS
from ride_vibration.ros.conversions import level_of, stamp_to_ns, values_of


#: The probe's output subscriptions: reliable like the node's publishers, and deep enough to
#: hold 100 s of samples it has not yet taken. A keep-last reader drops its oldest untaken
#: sample when full: with the contract's depth (500, 2.5 s at 200 Hz) a probe that falls
#: behind on a loaded machine loses samples the node did publish (holes in the grid).
COLLECT_QOS = QoSProfile(depth=20_000, reliability=ReliabilityPolicy.RELIABLE)


class Probe:
    """A node in the test process: collects the node's outputs, publishes inputs, spins."""

    def __init__(self, context, name: str = 'probe') -> None:
        """Create the node and its executor on ``context``."""
        self.node = rclpy.create_node(name, context=context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.accel: dict[str, list[tuple[int, float]]] = {point: [] for point in POINTS}
        self.accel_subs = {}
        self.diagnostics: list[dict[str, tuple[int, str, dict[str, str]]]] = []
        self.comfort: list[DiagnosticArray] = []

    def subscribe_outputs(self) -> None:
        """Collect carbody/accel/* (stamp ns, m/s²), /diagnostics and ride_comfort."""
        for point in POINTS:
            self.accel_subs[point] = self.node.create_subscription(
                AccelStamped, f'carbody/accel/{point}', self._collector(point), COLLECT_QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 50)
        self.node.create_subscription(DiagnosticArray, 'ride_comfort', self.comfort.append, 50)

    def _collector(self, point: str) -> Callable[[AccelStamped], None]:
        samples = self.accel[point]

        def collect(msg: AccelStamped) -> None:
            samples.append((stamp_to_ns(msg.header.stamp), msg.accel.linear.z))
        return collect

    def _on_diag(self, msg: DiagnosticArray) -> None:
        entry = {}
        for status in msg.status:
            name = status.name.split(': ', 1)[-1]
            entry[name] = (level_of(status), status.message, values_of(status))
        self.diagnostics.append(entry)

    def status(self, name: str) -> tuple[int, str, dict[str, str]] | None:
        """Return the latest /diagnostics status named ``name`` (e.g. 'speed input')."""
        for entry in reversed(self.diagnostics):
            if name in entry:
                return entry[name]
        return None

    def spin_until(self, condition: Callable[[], bool], timeout: float,
                   what: str = 'condition') -> None:
        """Spin until ``condition()`` holds; fail the test after ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out after {timeout} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.02)

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds`` (to let a stream run, never to wait for a match)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def wait_matched(self, publishers=(), timeout: float = 30.0) -> None:
        """Wait until each publisher has a subscriber and each output sub a publisher."""
        def matched() -> bool:
            return (all(pub.get_subscription_count() > 0 for pub in publishers)
                    and all(sub.get_publisher_count() > 0
                            for sub in self.accel_subs.values()))
        self.spin_until(matched, timeout, 'publishers and subscribers to match')

    def store_profile(self, publisher, cloud, n_samples: int, timeout: float = 20.0) -> None:
        """
        Publish ``cloud`` until the node's /diagnostics count it stored.

        The node's inputs are best effort (topics.SUBSCRIPTION_QOS): a message sent while the
        node has not yet matched this publisher is lost, so a one-off segment is re-sent (the
        profile buffer replaces identical samples).
        """
        def stored() -> bool:
            status = self.status('track profile input')
            return status is not None and int(status[2].get('accepted', 0)) >= n_samples
        deadline = time.monotonic() + timeout
        while not stored():
            if time.monotonic() > deadline:
                raise AssertionError('the node did not store the profile')
            publisher.publish(cloud)
            resend = time.monotonic() + 1.0
            self.spin_until(lambda: stored() or time.monotonic() > resend, 5.0)

    def close(self) -> None:
        """Destroy the node and the executor."""
        self.executor.shutdown()
        self.node.destroy_node()


def accel_arrays(samples: list[tuple[int, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Return (stamps ns int64, values) of collected samples."""
    if not samples:
        return np.empty(0, dtype=np.int64), np.empty(0)
    stamps, values = zip(*samples)
    return np.asarray(stamps, dtype=np.int64), np.asarray(values, dtype=float)


def relative_rms(actual: np.ndarray, reference: np.ndarray) -> float:
    """Return the r.m.s. of the difference over the r.m.s. of the reference."""
    return float(np.sqrt(np.mean((actual - reference) ** 2)) / np.sqrt(np.mean(reference ** 2)))
