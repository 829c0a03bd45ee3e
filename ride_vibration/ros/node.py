"""
``ride_vibration_node``: live carbody accelerations and ride comfort from speed and track.

Subscribes ``speed`` (geometry_msgs/TwistStamped), ``track/vertical_irregularity``
(geometry_msgs/PointStamped) and ``track/vertical_profile`` (sensor_msgs/PointCloud2);
publishes ``carbody/accel/{center,front,rear}`` (geometry_msgs/AccelStamped, frames
``carbody_center``, ``carbody_front``, ``carbody_rear``), ``ride_comfort`` and ``/diagnostics``
(diagnostic_msgs/DiagnosticArray). A steady timer ticks at ``tick_rate`` and advances the
model by exactly as many steps as the node's clock (``use_sim_time`` works) has moved; all the
numbers are computed by :mod:`ride_vibration.pipeline` and the core.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, TwistStamped
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointCloud2

from ride_vibration import topics
from ride_vibration.errors import RideVibrationError
from ride_vibration.model.statespace import POINTS
from ride_vibration.params import load_params
from ride_vibration.ros import run_node
from ride_vibration.ros import conversions as conv
from ride_vibration.ros.diagnostics import comfort_factory, comfort_status
from ride_vibration.pipeline import NS, PROFILE_REASONS, Pipeline, PipelineConfig

NODE_NAME = 'ride_vibration_node'
#: A repeated warning is logged at most once per this many seconds (with a count).
WARN_PERIOD_S = 5.0
#: Most profile samples taken from the queue per tick.
MAX_DRAIN = 50000


def _float(description: str, lo: float, hi: float, read_only: bool = True,
           unit: str = '') -> ParameterDescriptor:
    text = f'{description} [{unit}]' if unit else description
    return ParameterDescriptor(description=text, read_only=read_only,
                               floating_point_range=[FloatingPointRange(
                                   from_value=float(lo), to_value=float(hi), step=0.0)])


def _int(description: str, lo: int, hi: int, unit: str = '') -> ParameterDescriptor:
    text = f'{description} [{unit}]' if unit else description
    return ParameterDescriptor(description=text, read_only=True,
                               integer_range=[IntegerRange(from_value=lo, to_value=hi, step=1)])


def _text(description: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, read_only=True)


#: name -> (default, descriptor) of every parameter but the damping ratios (declared after
#: the vehicle file is read, with its values as defaults).
PARAMETERS = {
    'vehicle_params_file': ('', _text(
        'vehicle parameter YAML file; empty: the packaged reference vehicle '
        '(config/reference_vehicle.yaml)')),
    'model_rate': (1000, _int('model rate: exact discrete steps per second', 100, 10000, 'Hz')),
    'output_rate': (200, _int('output rate of carbody/accel/*; must divide model_rate',
                              1, 10000, 'Hz')),
    'tick_rate': (100.0, _float('timer rate at which the model catches up with the clock',
                                10.0, 1000.0, unit='Hz')),
    'chainage_origin': (0.0, _float('carbody-centre chainage at the model start',
                                    -1e9, 1e9, unit='m')),
    'max_speed': (100.0, _float('speeds above this are rejected as absurd', 1.0, 300.0,
                                unit='m/s')),
    'speed_timeout': (0.5, _float('speed older than this is stale (held, flagged ERROR)',
                                  0.01, 3600.0, unit='s')),
    'max_catchup': (1.0, _float('a clock leap ahead longer than this restarts the model '
                                'instead of computing every step', 0.05, 60.0, unit='s')),
    'profile_max_gap': (1.0, _float('widest spacing of profile samples still interpolated; '
                                    'wider is a gap (zero excitation, flagged)',
                                    0.001, 1000.0, unit='m')),
    'profile_max_length': (20000.0, _float('longest profile span kept in memory',
                                           10.0, 1e7, unit='m')),
    'min_lookahead': (10.0, _float('WARN when less profile than this lies ahead of the '
                                   'leading axle', 0.0, 1e5, unit='m')),
    'comfort_window': (5.0, _float('window of the continuous comfort Cc_z and Sperling Wz',
                                   1.0, 600.0, unit='s')),
    'comfort_period': (1.0, _float('period of ride_comfort messages (and comfort updates)',
                                   0.1, 60.0, unit='s')),
    'weighting': ('wb-en12299', _text('vertical comfort weighting of the comfort estimators: '
                                      'wb-en12299 or wb-iso')),
    'diagnostics_period': (1.0, _float('period of /diagnostics messages', 0.1, 60.0,
                                       unit='s')),
}
DAMPING_RANGE = (0.0, 2.0)


class PolledCallbackGroup(CallbackGroup):
    """A callback group the executor never waits on: the node takes its messages itself."""

    def can_execute(self, entity) -> bool:
        """Never: keeps the entity out of the executor's wait set."""
        return False

    def beginning_execution(self, entity) -> bool:
        """Never: the executor must not run these callbacks."""
        return False

    def ending_execution(self, entity) -> None:
        """Do nothing."""


class RideVibrationNode(Node):
    """The node of DESIGN.md's contract: converts messages and calls the pipeline."""

    def __init__(self) -> None:
        """Declare parameters, build the pipeline, create subscriptions, publishers, timers."""
        # No type-description service and no QoS-event waitables: every entity in the wait
        # set costs the Python executor time at each wake-up (hundreds per second here).
        super().__init__(NODE_NAME, parameter_overrides=[
            Parameter('start_type_description_service', value=False)])
        for name, (default, descriptor) in PARAMETERS.items():
            self.declare_parameter(name, default, descriptor)
        get = self._param
        path = get('vehicle_params_file') or None
        params = load_params(path)
        for name, value in (('zeta_b', params.zeta_b), ('zeta_c', params.zeta_c)):
            level = 'primary (bogie)' if name == 'zeta_b' else 'secondary (carbody)'
            self.declare_parameter(name, float(value), _float(
                f'{level} vertical damping ratio, eq 46; changeable while running '
                '(re-discretises without a jump)', *DAMPING_RANGE, read_only=False, unit='1'))
        zeta_b, zeta_c = get('zeta_b'), get('zeta_c')
        if (zeta_b, zeta_c) != (params.zeta_b, params.zeta_c):
            params = params.with_damping(zeta_b=zeta_b, zeta_c=zeta_c)
        self.config = PipelineConfig(
            model_rate=get('model_rate'), output_rate=get('output_rate'),
            chainage_origin=get('chainage_origin'), max_speed=get('max_speed'),
            speed_timeout=get('speed_timeout'), max_catchup=get('max_catchup'),
            profile_max_gap=get('profile_max_gap'),
            profile_max_length=get('profile_max_length'), min_lookahead=get('min_lookahead'),
            comfort_window=get('comfort_window'), comfort_period=get('comfort_period'),
            weighting=get('weighting'))
        self.pipeline = Pipeline(params, self.config, comfort_factory(self.config))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        pub_events = PublisherEventCallbacks(use_default_callbacks=False)
        sub_events = SubscriptionEventCallbacks(use_default_callbacks=False)
        self._frames = [topics.FRAMES[point] for point in POINTS]
        self._accel_pubs = [self.create_publisher(
            conv.AccelStamped, f'carbody/accel/{point}', conv.ACCEL_QOS,
            event_callbacks=pub_events) for point in POINTS]
        # One message per publisher, refilled for each sample (publish copies it out).
        self._accel_msgs = [conv.accel_from_sample(0, frame, 0.0) for frame in self._frames]
        self._comfort_pub = self.create_publisher(DiagnosticArray, 'ride_comfort',
                                                  conv.STATUS_QOS, event_callbacks=pub_events)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics',
                                               conv.STATUS_QOS, event_callbacks=pub_events)
        self.create_subscription(TwistStamped, 'speed', self._on_speed, conv.SPEED_QOS,
                                 event_callbacks=sub_events)
        # Single profile samples come at hundreds per second: a wake-up of the Python
        # executor per message would cost more than the model. They are drained at each tick.
        self._point_sub = self.create_subscription(
            PointStamped, 'track/vertical_irregularity', lambda msg: None, conv.PROFILE_QOS,
            event_callbacks=sub_events, callback_group=PolledCallbackGroup())
        self.create_subscription(PointCloud2, 'track/vertical_profile', self._on_cloud,
                                 conv.CLOUD_QOS, event_callbacks=sub_events)
        # One timer on the steady clock: it only prompts; the node's clock (ROS or sim time)
        # says how far the model advances, so a paused or looping /clock is harmless. The
        # comfort and diagnostics messages are due on the same steady clock.
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._comfort_ns = int(get('comfort_period') * NS)
        self._diag_ns = int(get('diagnostics_period') * NS)
        start = self._steady.now().nanoseconds
        self._comfort_due = start + self._comfort_ns
        self._diag_due = start + self._diag_ns
        self.create_timer(1.0 / get('tick_rate'), self._tick, clock=self._steady)
        self._warned: dict[str, tuple[float, int]] = {}
        self._warned_counts: dict[str, int] = {}
        self.get_logger().info(
            f'{params.name}: model {self.config.model_rate} Hz, output '
            f'{self.config.output_rate} Hz, zeta_b {params.zeta_b:.3g}, '
            f'zeta_c {params.zeta_c:.3g}, chainage origin {self.config.chainage_origin:g} m')

    def _param(self, name: str):
        return self.get_parameter(name).value

    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    # -- warnings ---------------------------------------------------------------------------
    def _warn(self, key: str, text: str, count: int = 1) -> None:
        """Log ``text`` at most once per WARN_PERIOD_S per ``key``, with the count since."""
        now = time.monotonic()
        last, pending = self._warned.get(key, (-math.inf, 0))
        pending += count
        if now - last >= WARN_PERIOD_S:
            suffix = f' ({pending} times since the last report)' if pending > 1 else ''
            self.get_logger().warning(text + suffix)
            self._warned[key] = (now, 0)
        else:
            self._warned[key] = (last, pending)

    def _warn_new(self, key: str, text: str) -> None:
        """Warn if the pipeline counter ``key`` grew since the last check."""
        total = self.pipeline.counts[key]
        grown = total - self._warned_counts.get(key, 0)
        self._warned_counts[key] = total
        if grown > 0:
            self._warn(key, text, grown)

    # -- inputs -----------------------------------------------------------------------------
    def _on_speed(self, msg: TwistStamped) -> None:
        stamp, speed = conv.speed_from_twist(msg)
        reason = self.pipeline.offer_speed(stamp, speed, self._now())
        if reason is not None:
            self._warned_counts['speed_rejected_' + reason] = \
                self.pipeline.counts['speed_rejected_' + reason]
            self._warn('speed_' + reason, f'speed sample rejected ({reason}): {speed!r} m/s '
                       f'stamped {stamp / NS:.6f} s')

    def _drain_points(self) -> None:
        """Take every queued ``track/vertical_irregularity`` sample (at most MAX_DRAIN)."""
        sub = self._point_sub
        chainage, eta = [], []
        try:
            with sub.handle:
                for _ in range(MAX_DRAIN):
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                    if taken is None:
                        break
                    point = taken[0].point
                    chainage.append(point.x)
                    eta.append(point.z)
        except InvalidHandle:  # shutting down
            return
        if chainage:
            self.pipeline.offer_profile(np.array(chainage), np.array(eta), self._now())

    def _on_cloud(self, msg: PointCloud2) -> None:
        try:
            chainage, eta = topics.profile_from_cloud(msg)
        except topics.MessageError as exc:
            self.pipeline.reject_profile_message()
            self._warn('profile_malformed', f'track/vertical_profile message rejected: {exc}')
            return
        self.pipeline.offer_profile(chainage, eta, self._now())

    # -- model ------------------------------------------------------------------------------
    def _tick(self) -> None:
        self._drain_points()
        now = self._now()
        block = self.pipeline.advance(now)
        if block is not None:
            stamps = [divmod(stamp, NS) for stamp in block.stamps.tolist()]
            for i, (pub, msg) in enumerate(zip(self._accel_pubs, self._accel_msgs)):
                header, linear = msg.header.stamp, msg.accel.linear
                for (sec, nanosec), value in zip(stamps, block.accel[:, i].tolist()):
                    header.sec, header.nanosec = sec, nanosec
                    linear.z = value
                    pub.publish(msg)
            self.pipeline.note_lag(self._now())
        self._log_events(now)
        steady = self._steady.now().nanoseconds
        if steady >= self._comfort_due:
            self._comfort_due = max(self._comfort_due + self._comfort_ns, steady)
            self._publish_comfort()
        if steady >= self._diag_due:
            self._diag_due = max(self._diag_due + self._diag_ns, steady)
            self._publish_diagnostics()

    def _log_events(self, now: int) -> None:
        pipeline = self.pipeline
        for reason in PROFILE_REASONS:
            self._warn_new(f'profile_rejected_{reason}',
                           f'profile samples rejected ({reason})')
        self._warn_new('steps_uncovered', 'profile gap or no profile under the axles: zero '
                       'excitation assumed there (flagged in /diagnostics)')
        for key in ('clock_jump_back', 'clock_jump_forward'):
            self._warn_new(key, pipeline.last_reset)
        self._warn_new('speed_stamp_restart', 'speed stamps restarted after a stale period: '
                       'following the new sequence')
        if pipeline.speed is not None and pipeline.speed_stale(now):
            self._warn('speed_stale', f'speed stale: holding {pipeline.speed:.2f} m/s')

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        damping = {p.name: p.value for p in parameters if p.name in ('zeta_b', 'zeta_c')}
        if not damping:
            return SetParametersResult(successful=True)
        current = self.pipeline.stepper.params
        zeta_b = float(damping.get('zeta_b', current.zeta_b))
        zeta_c = float(damping.get('zeta_c', current.zeta_c))
        for name, value in (('zeta_b', zeta_b), ('zeta_c', zeta_c)):
            if not (math.isfinite(value) and DAMPING_RANGE[0] <= value <= DAMPING_RANGE[1]):
                return SetParametersResult(
                    successful=False, reason=f'{name} must be in {DAMPING_RANGE}, got {value}')
        try:
            since = self.pipeline.set_damping(zeta_b, zeta_c)
        except RideVibrationError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        when = f'from model time {since / NS:.6f} s' if since is not None else 'from the start'
        self.get_logger().info(f'damping changed: zeta_b {zeta_b:.4g}, zeta_c {zeta_c:.4g} '
                               f'{when} (re-discretised, state kept)')
        return SetParametersResult(successful=True)

    # -- status -----------------------------------------------------------------------------
    def _publish_comfort(self) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = conv.ns_to_stamp(self.pipeline.model_time_ns() or self._now())
        for point, frame in zip(POINTS, self._frames):
            monitor = self.pipeline.comfort.get(point)
            msg.status.append(comfort_status(frame, monitor, self.pipeline.started))
        self._comfort_pub.publish(msg)

    def _publish_diagnostics(self) -> None:
        now = self._now()
        msg = DiagnosticArray()
        msg.header.stamp = conv.ns_to_stamp(now)
        for health in self.pipeline.health(now):
            msg.status.append(conv.diagnostic_status(
                f'{self.get_name()}: {health.name}', health.level, health.message,
                health.values, hardware_id='carbody'))
        self._diag_pub.publish(msg)


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM; return 0 on a clean stop, 2 on a bad setup."""
    return run_node(RideVibrationNode, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
