"""
``ride_vibration_node``: live carbody accelerations and ride comfort from speed and track.

Subscribes ``speed`` (geometry_msgs/TwistStamped), ``track/vertical_irregularity``
(geometry_msgs/PointStamped), ``track/vertical_profile`` (sensor_msgs/PointCloud2) and
``position_fix`` (geometry_msgs/PointStamped); publishes ``carbody/accel/{center,front,rear}``
(geometry_msgs/AccelStamped, frames ``carbody_center``, ``carbody_front``, ``carbody_rear``),
``chainage`` (geometry_msgs/PointStamped), ``ride_comfort`` and ``/diagnostics``
(diagnostic_msgs/DiagnosticArray). Optional measured inputs
``carbody/imu/{center,front,rear}`` (sensor_msgs/Imu) add measured comfort on ``ride_comfort``
and the ``suspension_health`` status (also alone on ``suspension_health``), and each track
section's level on ``track_quality`` once the carbody centre has left it:
:mod:`ride_vibration.live.imu_stage`. A steady timer ticks at ``tick_rate`` and advances the
model by exactly as many steps as the node's clock (``use_sim_time`` works) has moved; all the
numbers are computed by :mod:`ride_vibration.live.pipeline` and the core.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, PointCloud2

from ride_vibration import topics
from ride_vibration.errors import RideVibrationError
from ride_vibration.executable import ends_process
from ride_vibration.events import Event, RateLimitedLog
from ride_vibration.live.estimation_worker import stop_resource_tracker_at_exit
from ride_vibration.live.imu_stage import MeasuredConfig, MeasuredInputs
from ride_vibration.live.node_parameters import BY_NAME, NODE_PARAMETERS, RUNTIME_NAMES
from ride_vibration.live.pipeline import Pipeline, PipelineConfig
from ride_vibration.live.suspension_health import HealthConfig
from ride_vibration.live.track_quality import section_status
from ride_vibration.model.statespace import POINTS
from ride_vibration.params import load_params
from ride_vibration.ros import conversions as conv, run_node
from ride_vibration.ros.descriptors import describe
from ride_vibration.ros.diagnostics import comfort_factory, comfort_status
from ride_vibration.ros.polled_input import PolledInput
from ride_vibration.stopping import STOP
from ride_vibration.units import NS

NODE_NAME = topics.NODE_NAME
#: A repeated warning is logged at most once per this many seconds (with a count).
WARN_PERIOD_S = 5.0
#: Most messages taken from each input's queue per tick (the middleware's history keeps the
#: newest beyond it; what it overwrote is counted from the publisher's sequence numbers).
MAX_TAKE = {topics.SPEED: 200, topics.PROFILE_SAMPLES: 1000, topics.PROFILE_SEGMENTS: 20,
            topics.POSITION_FIX: 20, **{topic: 500 for topic in topics.IMU.values()}}
#: Most profile samples (of clouds) taken per tick: one buffer update of this many per tick.
MAX_CLOUD_SAMPLES = 50000
#: The IMUs are taken in batches this far apart (steady clock), ns, not at every tick: their
#: products (measured comfort, health, track quality) are of seconds, and each batch costs
#: the IMU stage about the same whatever its size (checks, resampler, comfort filters).
IMU_TAKE_PERIOD_NS = 100_000_000
#: Rate at which the node serves its parameter services between ticks, Hz.
SERVICE_RATE_HZ = 10.0
#: At a stop, the longest the node waits for its reliable subscribers to acknowledge what it
#: published last (a recorder still running gets it rather than losing it with the node), ns.
DELIVER_TIMEOUT_NS = 500_000_000
#: A tick on the system clock comes this long after an output sample's time, ns.
TICK_MARGIN_NS = 300_000
#: Parameters that may change while the node runs.
RUNTIME_PARAMETERS = RUNTIME_NAMES
TYPE_DESCRIPTION_PARAM = 'start_type_description_service'
#: name -> descriptor of every parameter the node declares (node_parameters.py).
DESCRIPTORS = {parameter.name: describe(parameter) for parameter in NODE_PARAMETERS}


def user_type_description_setting(args: Sequence[str] | None) -> bool | None:
    """
    Return the user's explicit ``start_type_description_service`` (None if not given).

    rclpy resolves parameter overrides (command line and params files, node-name and ``/**``
    sections) only inside a node; a short-lived node of the same name, without services,
    reads them: a value declared from the overrides has no description, rclpy's own
    declaration (the default) has one.
    """
    from rclpy.node import Node as _Node
    probe = _Node(NODE_NAME, start_parameter_services=False, enable_rosout=False,
                  automatically_declare_parameters_from_overrides=True,
                  parameter_overrides=[])
    try:
        descriptor = probe.describe_parameter(TYPE_DESCRIPTION_PARAM)
        if descriptor.description:
            return None
        value = probe.get_parameter(TYPE_DESCRIPTION_PARAM).value
        return bool(value)
    finally:
        probe.destroy_node()


class RideVibrationNode(Node):
    """The node of the contract of docs/node.md: converts messages and calls the pipeline."""

    def __init__(self, type_description: bool | None = None, **options) -> None:
        """
        Declare and check parameters, build the pipeline, then its inputs and outputs.

        ``options`` go to rclpy's Node (a context, parameter overrides: tests).
        """
        # No type-description service unless the user asks for it: every entity in the wait
        # set costs the Python executor time at each wake-up.
        overrides = [*options.pop('parameter_overrides', []),
                     Parameter(TYPE_DESCRIPTION_PARAM, value=bool(type_description))]
        super().__init__(NODE_NAME, parameter_overrides=overrides, **options)
        params = self._declare_parameters()
        self.config = self._config()
        self.pipeline = Pipeline(params, self.config, comfort_factory(self.config))
        self.measured = MeasuredInputs(params, self.config, self._measured_config(),
                                       self.pipeline.note)
        self._log = RateLimitedLog(self.get_logger().warning, WARN_PERIOD_S)
        self._hardware_id = self._param('hardware_id') or topics.hardware_id(
            self.get_namespace())
        self._clock = self.get_clock()
        self._create_outputs()
        self._create_inputs()
        self._create_timer()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f'{params.name}: model {self.config.model_rate} Hz, output '
            f'{self.config.output_rate} Hz, zeta_b {params.zeta_b:.3g}, '
            f'zeta_c {params.zeta_c:.3g}, chainage origin {self.config.chainage_origin:g} m, '
            f'profile memory <= {self.config.max_profile_samples() * 16 / 2 ** 20:.0f} MiB')

    # -- set-up -----------------------------------------------------------------------------
    def _declare_parameters(self):
        """Declare every parameter; return the vehicle (damping from zeta_b, zeta_c)."""
        for parameter in NODE_PARAMETERS:
            if parameter.default is not None:
                self.declare_parameter(parameter.name, parameter.default,
                                       DESCRIPTORS[parameter.name])
        params = load_params(self._param('vehicle_params_file') or None)
        for parameter in NODE_PARAMETERS:  # no default: the vehicle file's value
            if parameter.default is None:
                self.declare_parameter(parameter.name, float(getattr(params, parameter.name)),
                                       DESCRIPTORS[parameter.name])
        zeta_b, zeta_c = self._param('zeta_b'), self._param('zeta_c')
        if (zeta_b, zeta_c) != (params.zeta_b, params.zeta_c):
            params = params.with_damping(zeta_b=zeta_b, zeta_c=zeta_c)
        return params

    def _config(self) -> PipelineConfig:
        """Return the pipeline's settings from the parameters of the same names."""
        names = [name for name in PipelineConfig.__dataclass_fields__ if self.has_parameter(name)]
        return PipelineConfig(**{name: self._param(name) for name in names})

    def _measured_config(self) -> MeasuredConfig:
        """Return the IMUs' settings and the health monitor's times from the parameters."""
        health = HealthConfig(window_s=self._param('health_window'),
                              min_observation_s=self._param('health_min_observation'),
                              hold_s=self._param('health_hold'))
        return MeasuredConfig(gravity_removed=bool(self._param('imu_gravity_removed')),
                              saturation=self._param('imu_saturation'), health=health,
                              track_section_m=self._param('track_section_m'))

    def _create_outputs(self) -> None:
        """Create the publishers of the contract (topics.PUBLISHER_QOS)."""
        events = PublisherEventCallbacks(use_default_callbacks=False)

        def publisher(msg_type: type, topic: str):
            return self.create_publisher(msg_type, topics.ros_name(topic), conv.rclpy_qos(
                topics.PUBLISHER_QOS[topic]), event_callbacks=events)
        self._frames = [topics.FRAMES[point] for point in POINTS]
        self._accel_pubs = [publisher(conv.AccelStamped, topics.ACCEL[point])
                            for point in POINTS]
        # One CDR template per publisher, refilled for each sample.
        self._accel_cdr = [conv.accel_cdr(frame) for frame in self._frames]
        self._uncovered_pub = publisher(PointStamped, topics.UNCOVERED)
        self._chainage_pub = publisher(PointStamped, topics.CHAINAGE)
        self._comfort_pub = publisher(DiagnosticArray, topics.RIDE_COMFORT)
        self._diag_pub = publisher(DiagnosticArray, topics.DIAGNOSTICS)
        self._health_pub = publisher(DiagnosticArray, topics.SUSPENSION_HEALTH)
        self._track_pub = publisher(DiagnosticArray, topics.TRACK_QUALITY)

    def _create_inputs(self) -> None:
        """Create the polled subscriptions of the contract (topics.SUBSCRIPTION_QOS)."""
        def polled(msg_type: type, topic: str, raw: bool = False) -> PolledInput:
            return PolledInput(self, msg_type, topics.ros_name(topic), conv.rclpy_qos(
                topics.SUBSCRIPTION_QOS[topic]), MAX_TAKE[topic], raw)
        self._speed_in = polled(TwistStamped, topics.SPEED, raw=True)
        self._point_in = polled(PointStamped, topics.PROFILE_SAMPLES, raw=True)
        self._cloud_in = polled(PointCloud2, topics.PROFILE_SEGMENTS)
        self._fix_in = polled(PointStamped, topics.POSITION_FIX)
        self._imu_in = {point: polled(Imu, topics.IMU[point], raw=True) for point in POINTS}

    def _create_timer(self) -> None:
        """
        Set the tick period and when comfort and diagnostics messages are due (steady clock).

        The tick only prompts: the node's clock (ROS or sim time) says how far the model
        advances, so a paused or looping /clock is harmless.
        """
        self._tick_ns = int(NS / self._param('tick_rate'))
        self._comfort_ns = int(self._param('comfort_period') * NS)
        self._diag_ns = int(self._param('diagnostics_period') * NS)
        self._chainage_ns = int(NS / self._param('chainage_rate'))
        start = time.monotonic_ns()
        self._chainage_due = start
        self._comfort_due = start + self._comfort_ns
        self._diag_due = start + self._diag_ns
        self._imu_due = start

    def spin(self) -> None:
        """
        Tick at ``tick_rate`` until a stop request, serving the node's services between ticks.

        The node's own loop, not an rclpy timer: one executor wake-up (a wait set rebuilt
        over every entity) costs more than a tick's work, so the executor runs only at
        SERVICE_RATE_HZ, for the parameter services (the inputs are polled by the tick).
        On sim time it runs before every tick instead: rclpy's time source takes /clock in
        the executor, and at SERVICE_RATE_HZ the node's clock would lag /clock by up to
        1/SERVICE_RATE_HZ (the model started and published up to 100 ms late on a replay).
        On the system clock a tick comes just after an output sample is due, so that each
        sample is published within one tick period of its time.
        """
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self)
        every = max(1, round(self._param('tick_rate') / SERVICE_RATE_HZ))
        count = 0
        try:
            while not STOP and self.context.ok():
                if self._clock.ros_time_is_active or count % every == 0:
                    executor.spin_once(timeout_sec=0.0)
                self._tick()
                count += 1
                time.sleep(self._until_next_tick() / NS)
        except ExternalShutdownException:
            pass
        finally:
            self._deliver_outputs()
            self.measured.close()
            stop_resource_tracker_at_exit()
            executor.remove_node(self)
            executor.shutdown(timeout_sec=0.0)

    def _deliver_outputs(self) -> None:
        """Wait, at most DELIVER_TIMEOUT_NS in all, until every output was acknowledged."""
        deadline = time.monotonic_ns() + DELIVER_TIMEOUT_NS
        for pub in (*self._accel_pubs, self._uncovered_pub, self._chainage_pub,
                    self._comfort_pub, self._diag_pub, self._health_pub, self._track_pub):
            left = deadline - time.monotonic_ns()
            if left <= 0 or not pub.wait_for_all_acked(Duration(nanoseconds=left)):
                return

    def _until_next_tick(self) -> int:
        """Return the ns to sleep: to the next tick on the model grid, else one period."""
        start = self.pipeline.model_start_ns
        period = self._tick_ns
        if start is None or self._clock.ros_time_is_active:
            return period
        return period - (self._now() - start - TICK_MARGIN_NS) % period

    def _param(self, name: str):
        return self.get_parameter(name).value

    def _now(self) -> int:
        """
        Return the node's clock, ns: sim time when ``use_sim_time``, else the system time.

        ``time.time_ns()`` is the ROS clock without sim time (rcl reads the same system
        clock) at a tenth of the cost of ``Clock.now()``, which the tick calls several times.
        """
        clock = self._clock
        return clock.now().nanoseconds if clock.ros_time_is_active else time.time_ns()

    # -- inputs -----------------------------------------------------------------------------
    def _take_inputs(self) -> None:
        """Take what came on the three inputs since the last tick (bounded per tick)."""
        pipeline = self.pipeline
        now = self._now()
        msgs, lost = self._speed_in.take()
        pipeline.shed(Event.SPEED_SHED, lost)
        for data in msgs:
            try:
                stamp, speed = conv.speed_from_cdr(data)
            except conv.CDR_ERRORS:
                pipeline.note(Event.SPEED_MALFORMED)
                continue
            pipeline.offer_speed(stamp, speed, now)
        msgs, lost = self._point_in.take()
        pipeline.shed(Event.PROFILE_SHED, lost)
        if msgs:
            try:
                samples = np.array([conv.point_from_cdr(data) for data in msgs])
            except conv.CDR_ERRORS:
                pipeline.reject_profile_message(len(msgs), 'truncated PointStamped')
            else:
                pipeline.offer_profile(samples[:, 0], samples[:, 1], now)
        msgs, lost = self._fix_in.take()
        for msg in msgs:  # a zero stamp (hand-made message) is a fix of now
            stamp = conv.stamp_to_ns(msg.header.stamp) or now
            before = pipeline.last_step_chainage()
            reanchored = pipeline.counts[Event.FIX_REANCHORED]
            pipeline.offer_fix(stamp, float(msg.point.x), now)
            if pipeline.counts[Event.FIX_REANCHORED] > reanchored:
                self._bracket_jump(before)
        budget = MAX_CLOUD_SAMPLES
        while budget > 0:
            msgs, lost = self._cloud_in.take(limit=1)
            pipeline.shed(Event.PROFILE_CLOUDS_SHED, lost)
            if not msgs:
                break
            try:
                chainage, eta = topics.profile_from_cloud(msgs[0])
            except topics.MessageError as exc:
                pipeline.reject_profile_message(1, str(exc))
                continue
            budget -= chainage.size
            pipeline.offer_profile(chainage, eta, now)
        steady = time.monotonic_ns()
        if steady >= self._imu_due:
            self._imu_due = max(self._imu_due + IMU_TAKE_PERIOD_NS, steady)
            self._take_imus(now)

    def _take_imus(self, now: int) -> None:
        """Take the measured accelerations (linear_acceleration.z) of each IMU, and frames."""
        for point, polled in self._imu_in.items():
            msgs, lost = polled.take()
            self.measured.shed(point, lost)
            samples = []
            for data in msgs:
                try:
                    samples.append(conv.imu_from_cdr(data))
                except conv.CDR_ERRORS:
                    self.measured.malformed(point, 1)
            if samples:
                stamps, frames, values = zip(*samples)
                self.measured.offer(point, np.array(stamps, np.int64), np.array(values), now,
                                    frames)

    # -- model ------------------------------------------------------------------------------
    def _tick(self) -> None:
        self._take_inputs()
        now = self._now()
        steady = time.monotonic_ns()
        block = self.pipeline.advance(now, steady)
        if block is not None:
            self._publish_block(block)
            self.pipeline.note_lag(self._now())
        self.measured.follow(self.pipeline.model_start_ns)
        self.measured.take_block(block, self.pipeline.speed, now)
        sections = self.measured.take_track_sections()
        if sections:
            self._publish_statuses(self._track_pub, [section_status(s) for s in sections], now)
        for notice in self.pipeline.take_notices():
            self._log.report(notice)
        if steady >= self._comfort_due:
            self._comfort_due = max(self._comfort_due + self._comfort_ns, steady)
            self._publish_comfort()
        if steady >= self._chainage_due:
            self._chainage_due = max(self._chainage_due + self._chainage_ns, steady)
            last = self.pipeline.last_step_chainage()
            if last is not None:
                self._chainage_pub.publish(conv.point_from_sample(last[0], last[1], 0.0))
        if steady >= self._diag_due:
            self._diag_due = max(self._diag_due + self._diag_ns, steady)
            self._publish_diagnostics()

    def _bracket_jump(self, before: tuple[int, float] | None) -> None:
        """
        Publish the chainage of the last step before a re-anchor, and the next after it.

        A recording then holds the jump between two adjacent ticks, so a resimulation finds
        the step where the chainage jumped and the model restarted (analysis/track_file.py).
        """
        if before is not None:
            self._chainage_pub.publish(conv.point_from_sample(before[0], before[1], 0.0))
        self._chainage_due = time.monotonic_ns()

    def _publish_block(self, block) -> None:
        """Publish a block's samples on carbody/accel/* (CDR bytes from one template each)."""
        stamps = block.stamps.tolist()
        for i, (pub, cdr) in enumerate(zip(self._accel_pubs, self._accel_cdr)):
            for stamp, value in zip(stamps, block.accel[:, i].tolist()):
                pub.publish(cdr.fill(stamp, value))
        gap = ~block.covered
        if gap.any():  # say which samples had no profile under an axle
            for stamp, chainage in zip(block.stamps[gap].tolist(), block.chainage[gap].tolist()):
                self._uncovered_pub.publish(conv.point_from_sample(stamp, chainage, 0.0))

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        """Accept new damping ratios; refuse every other run-time change, saying why."""
        fixed = [p.name for p in parameters if p.name not in RUNTIME_PARAMETERS]
        if fixed:
            why = {'use_sim_time': 'switching the time source mid-run would jump the model '
                                   'clock'}
            reasons = [why.get(name, 'it is read at start-up only') for name in fixed]
            return SetParametersResult(successful=False, reason=(
                f'{", ".join(fixed)} cannot change while the node runs '
                f'({"; ".join(dict.fromkeys(reasons))}): restart the node with the new '
                f'value; only {" and ".join(RUNTIME_PARAMETERS)} change at run time'))
        damping = {p.name: p.value for p in parameters}
        if not damping:
            return SetParametersResult(successful=True)
        current = self.pipeline.stepper.params
        zeta_b = float(damping.get('zeta_b', current.zeta_b))
        zeta_c = float(damping.get('zeta_c', current.zeta_c))
        for name, value in (('zeta_b', zeta_b), ('zeta_c', zeta_c)):
            bounds = (BY_NAME[name].minimum, BY_NAME[name].maximum)
            if not (math.isfinite(value) and bounds[0] <= value <= bounds[1]):
                return SetParametersResult(
                    successful=False, reason=f'{name} must be in {bounds}, got {value}')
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
        for point, monitor in self.measured.comfort_points():
            msg.status.append(conv.diagnostic_status(
                topics.measured_comfort_status_name(topics.FRAMES[point]),
                *topics.comfort_content(monitor.snapshot()), topics.IMU_FRAMES[point]))
        self._comfort_pub.publish(msg)

    def _publish_statuses(self, pub, statuses, now: int) -> DiagnosticArray:
        """Publish statuses named and identified as the node's (``node: status``); return it."""
        msg = DiagnosticArray()
        msg.header.stamp = conv.ns_to_stamp(now)
        name = self.get_fully_qualified_name()
        for health in statuses:
            msg.status.append(conv.diagnostic_status(
                topics.node_status_name(name, health.name), health.level, health.message,
                health.values, hardware_id=self._hardware_id))
        pub.publish(msg)
        return msg

    def _publish_diagnostics(self) -> None:
        now = self._now()
        msg = self._publish_statuses(
            self._diag_pub, [*self.pipeline.health(now), *self.measured.statuses(now)], now)
        own = [s for s in msg.status if s.name.endswith(': suspension_health')]
        if own:
            alone = DiagnosticArray(header=msg.header, status=own)
            self._health_pub.publish(alone)


@ends_process('ride_vibration_node')
def main(args: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM; return 0 on a clean stop, 2 on a bad setup."""
    return run_node(lambda: RideVibrationNode(user_type_description_setting(args)),
                    NODE_NAME, args, spin=RideVibrationNode.spin)


if __name__ == '__main__':
    sys.exit(main())
