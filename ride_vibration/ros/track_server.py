"""
``track_server``: serves a surveyed line to the node, following the node's chainage.

Loads ``track_file`` (a survey CSV or a bag of profile messages, :mod:`ride_vibration.track.
survey`), subscribes ``chainage`` (geometry_msgs/PointStamped, the node's estimate) and every
``segment_period`` publishes on ``track/vertical_profile`` (sensor_msgs/PointCloud2, FLOAT64
x and z, reliable) the survey from behind the rear axle to ``lookahead`` ahead of the leading
one (:class:`SegmentServer`). Before the node reports a chainage it serves the start
(``chainage_origin``, as the node's). A band-limited survey (e.g. EN 13848-1 D1) is said at
start-up and in its /diagnostics status, with what it cannot predict.
"""

from __future__ import annotations

import math
import sys
from typing import Sequence

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2

from ride_vibration import topics
from ride_vibration.errors import RideVibrationError
from ride_vibration.executable import ends_process
from ride_vibration.params import load_params
from ride_vibration.ros import conversions as conv
from ride_vibration.ros import print_json_line, run_node
from ride_vibration.ros.descriptors import float_range
from ride_vibration.track.profile import axle_offsets
from ride_vibration.track.serving import LineMap, SegmentServer
from ride_vibration.track.spatial_psd import band_note, survey_fit
from ride_vibration.track.survey import read_survey

NODE_NAME = 'track_server'
#: Segments start this far behind the rear axle, m (the node keeps 5 m: one re-covers it).
SEGMENT_BEHIND_M = 10.0
#: Status period on /diagnostics, s.
DIAGNOSTICS_PERIOD_S = 1.0
#: A chainage older than this is stale (the node stopped?), s.
CHAINAGE_TIMEOUT_S = 2.0


PARAMETERS = {
    'track_file': ('', ParameterDescriptor(
        description='survey CSV (chainage_m|chainage_km, eta_m|eta_mm or left_*/right_*) or '
                    'a bag of track/vertical_profile; required', read_only=True)),
    'lookahead': (100.0, float_range('profile published ahead of the leading axle [m]',
                                     1.0, 10000.0)),
    'segment_period': (0.5, float_range('period of profile segments [s]', 0.01, 60.0)),
    'chainage_origin': (0.0, float_range('the node\'s chainage_origin: its carbody-centre '
                                         'chainage at the start [m]', -1e9, 1e9)),
    'line_chainage_origin': (math.nan, ParameterDescriptor(
        description='line chainage of the carbody centre at the start [m]; NaN (default): '
                    'chainage_origin', read_only=True)),
    'direction': (1, ParameterDescriptor(
        description='1: the train runs towards increasing line chainage; -1: decreasing '
                    '(line chainage = line_chainage_origin - (node chainage - '
                    'chainage_origin))', read_only=True,
        integer_range=[IntegerRange(from_value=-1, to_value=1, step=2)])),
    'profile_max_gap': (1.0, float_range('the node\'s profile_max_gap: gaps excluded from the '
                                         'spectrum that detects the survey band [m]',
                                         0.001, 1000.0)),
    'vehicle_params_file': ('', ParameterDescriptor(
        description='vehicle parameter file for the axle positions; empty: the packaged '
                    'reference vehicle', read_only=True)),
}


class TrackServer(Node):
    """Publish look-ahead segments of a survey around the node's chainage."""

    def __init__(self) -> None:
        """Declare parameters, load the survey, create the publisher, subscription, timers."""
        super().__init__(NODE_NAME)
        for name, (default, descriptor) in PARAMETERS.items():
            self.declare_parameter(name, default, descriptor)
        get = self._param
        path = get('track_file')
        if not path:
            raise RideVibrationError('track_file is required (a survey CSV or a bag)')
        self.survey = read_survey(path)
        line_origin = get('line_chainage_origin')
        origin = get('chainage_origin')
        self.line = LineMap(origin, origin if math.isnan(line_origin) else line_origin,
                            int(get('direction')))
        params = load_params(get('vehicle_params_file') or None)
        self.server = SegmentServer(self.survey, axle_offsets(params.a_c, params.a_b),
                                    get('lookahead'), SEGMENT_BEHIND_M, self.line)
        self.band = survey_fit(self.survey, get('profile_max_gap')).band
        self.band_note = band_note(self.band)
        self.followed: float | None = None
        self.followed_at: int | None = None
        self.sent = {'segments': 0, 'samples': 0, 'chainage_received': 0}
        self.profile_pub = self.create_publisher(
            PointCloud2, topics.ros_name(topics.PROFILE_SEGMENTS), conv.INPUT_QOS)
        self.diag_pub = self.create_publisher(
            DiagnosticArray, topics.ros_name(topics.DIAGNOSTICS),
            conv.rclpy_qos(topics.STATUS_QOS))
        self.create_subscription(PointStamped, topics.ros_name(topics.CHAINAGE),
                                 self._on_chainage, conv.PROFILE_QOS)
        self.create_timer(get('segment_period'), self._publish_segment)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_status)
        self.get_logger().info(
            f'{path}: {self.survey.chainage_m.size} samples, {self.survey.start_m:.1f}-'
            f'{self.survey.end_m:.1f} m ({self.survey.form}); start at line chainage '
            f'{self.line.to_line(origin):.1f} m, direction {self.line.direction:+d}')
        if self.band_note:
            self.get_logger().warning(self.band_note)

    def _param(self, name: str):
        return self.get_parameter(name).value

    def _on_chainage(self, msg: PointStamped) -> None:
        self.sent['chainage_received'] += 1
        x = float(msg.point.x)
        if math.isfinite(x):
            self.followed = x
            self.followed_at = self.get_clock().now().nanoseconds

    def _centre(self) -> float:
        return self.line.chainage_origin if self.followed is None else self.followed

    def _publish_segment(self) -> None:
        x, z = self.server.segment(self._centre())
        if x.size == 0:
            return
        self.profile_pub.publish(conv.cloud_from_profile(
            self.get_clock().now().nanoseconds, x, z))
        self.sent['segments'] += 1
        self.sent['samples'] += int(x.size)

    def _publish_status(self) -> None:
        now = self.get_clock().now().nanoseconds
        centre = self._centre()
        age = (now - self.followed_at) / 1e9 if self.followed_at is not None else math.nan
        values = {'track_file': self.survey.source, 'survey_start_m': self.survey.start_m,
                  'survey_end_m': self.survey.end_m, 'samples': self.survey.chainage_m.size,
                  'band_shortest_m': self.band.shortest_m,
                  'band_longest_m': self.band.longest_m, 'band_source': self.band.how,
                  'chainage_m': centre, 'line_chainage_m': self.line.to_line(centre),
                  'chainage_age_s': age, 'segments_sent': self.sent['segments'],
                  # Matched on the server's side: the readers its next segment reaches.
                  'profile_subscribers': self.profile_pub.get_subscription_count()}
        level, parts = topics.OK, [f'serving at line chainage {self.line.to_line(centre):.1f} m']
        if self.followed is None:
            parts = ['waiting for chainage: serving the start']
        elif age > CHAINAGE_TIMEOUT_S:
            level = topics.WARN
            parts.append(f'chainage {age:.1f} s old')
        if not self.server.on_line(centre):
            level = topics.WARN
            parts.append('off the end of the survey: the node sees a gap')
        if self.band_note:
            level = max(level, topics.WARN)
            parts.append(self.band_note)
        msg = DiagnosticArray()
        msg.header.stamp = conv.ns_to_stamp(now)
        msg.status.append(conv.diagnostic_status(
            topics.node_status_name(self.get_fully_qualified_name(), 'track file'), level,
            '; '.join(parts), values, hardware_id=topics.hardware_id(self.get_namespace())))
        self.diag_pub.publish(msg)


@ends_process('track_server')
def main(args: Sequence[str] | None = None) -> int:
    """Run the server until SIGINT or SIGTERM; print what it sent as one JSON line."""
    return run_node(TrackServer, NODE_NAME, args,
                    on_exit=lambda node: print_json_line({'track_server_sent': node.sent}))


if __name__ == '__main__':
    sys.exit(main())
