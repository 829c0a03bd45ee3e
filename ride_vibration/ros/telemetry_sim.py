"""
``telemetry_sim``: publishes a train's speed and the track profile ahead of it.

Speed (``speed``, geometry_msgs/TwistStamped) is constant, a ramp, or an acceleration to a
target then a cruise; the profile is a seeded synthetic one from a track spectrum, published
ahead of the leading axle (``lookahead``) as single samples (``track/vertical_irregularity``,
geometry_msgs/PointStamped) or segments (``track/vertical_profile``, sensor_msgs/PointCloud2
with FLOAT64 x and z). Chainage uses the node's origin: at the start the carbody centre is at
``chainage_origin`` and the first segment already covers from behind the rear axle. With
``track_file`` the profile is a surveyed line instead (``track_server`` serves one for a real
train, following the node's chainage). With ``imu_rate`` > 0 it also publishes the carbody
IMUs ``carbody/imu/*`` (sensor_msgs/Imu) of a true vehicle (``true_zeta_*``: a worn damper),
with noise, bias and gravity: :mod:`ride_vibration.live.simulated_imu`.
"""

from __future__ import annotations

import sys
from typing import Sequence

import numpy as np
from geometry_msgs.msg import PointStamped, TwistStamped
from sensor_msgs.msg import Imu
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2

from ride_vibration import topics
from ride_vibration.errors import RideVibrationError
from ride_vibration.executable import ends_process
from ride_vibration.live.imu_sensor import IMU_BIAS, IMU_NOISE, ImuOptions
from ride_vibration.live.simulated_imu import LiveImu, true_vehicle
from ride_vibration.params import load_params
from ride_vibration.ros import conversions as conv
from ride_vibration.ros import print_json_line, run_node
from ride_vibration.ros.descriptors import float_range
from ride_vibration.track.profile import (DEFAULT_WAVELENGTH_BAND_M, axle_offsets,
                                          synthesize_profile)
from ride_vibration.track.extension import (DEFAULT_CROSSFADE_M, ExtendedProfile, FixedProfile,
                                            ProfileStream)
from ride_vibration.track.spectra import TRACK_NAMES, track_spectrum
from ride_vibration.track.spatial_psd import band_note, survey_fit
from ride_vibration.track.survey import read_survey

NODE_NAME = topics.SIM_NODE_NAME
SPEED_MODES = ('constant', 'ramp', 'cruise')
PROFILE_FORMS = ('segments', 'samples')
#: Profile published behind the rear axle at the start, m.
BEHIND_M = 10.0
#: Later segments start this far behind the rear axle, m (the node keeps 5 m).
SEGMENT_BEHIND_M = 1.0
#: Wait after the subscribers appear before the first message, s.
DISCOVERY_SETTLE_S = 0.5
#: Highest rate of single-sample messages, Hz (while catching up, e.g. the first look-ahead).
MAX_SAMPLE_RATE = 2500.0


PARAMETERS = {
    'speed_mode': ('constant', ParameterDescriptor(
        description='constant: speed; ramp: initial_speed + acceleration*t (>= 0); '
                    'cruise: from initial_speed towards speed at |acceleration|, then hold',
        read_only=True)),
    'speed': (200.0 / 3.6, float_range('constant or target speed [m/s]', 0.0, 150.0)),
    'initial_speed': (0.0, float_range('speed at the start (ramp, cruise) [m/s]', 0.0, 150.0)),
    'acceleration': (0.5, float_range('ramp slope / cruise acceleration [m/s^2]', -10.0, 10.0)),
    'speed_rate': (50.0, float_range('speed messages per second [Hz]', 1.0, 1000.0)),
    'track': ('ore-good', ParameterDescriptor(
        description=f'track spectrum: one of {", ".join(TRACK_NAMES)}', read_only=True)),
    'track_file': ('', ParameterDescriptor(
        description='a surveyed line instead of the synthetic one: survey CSV or bag '
                    '(track/survey.py); chainage_origin is then a chainage on it',
        read_only=True)),
    'seed': (1, ParameterDescriptor(description='seed of the synthetic profile',
                                    read_only=True, integer_range=[
                                        IntegerRange(from_value=0, to_value=2**31 - 1,
                                                     step=1)])),
    'profile_spacing': (0.25, float_range('chainage spacing of profile samples [m]', 0.01, 10.0)),
    'profile_length': (20000.0, float_range('length of one synthetic realisation [m]; the track '
                                            'goes on beyond it unless profile_extend is false',
                                            100.0, 1e6)),
    'profile_extend': (True, ParameterDescriptor(
        description='true: the synthetic track never ends (further realisations of the same '
                    'spectrum and seed, cross-faded: track/extension.py); false: it ends '
                    'after profile_length (warned). A track_file always ends', read_only=True)),
    'lookahead': (100.0, float_range('profile published ahead of the leading axle [m]',
                                     0.0, 10000.0)),
    'profile_form': ('segments', ParameterDescriptor(
        description='segments: PointCloud2 on track/vertical_profile; samples: one '
                    'PointStamped per sample on track/vertical_irregularity', read_only=True)),
    'segment_period': (0.5, float_range('period of profile segments [s]', 0.01, 60.0)),
    'chainage_origin': (0.0, float_range('carbody-centre chainage at the start [m]', -1e9, 1e9)),
    'vehicle_params_file': ('', ParameterDescriptor(
        description='vehicle parameter file for the axle positions; empty: the packaged '
                    'reference vehicle', read_only=True)),
    'profile_preload': (1.0, float_range('time between the first profile (behind the rear axle to '
                                         'the look-ahead) and the first speed message [s]',
                                         0.0, 60.0)),
    'wait_for_subscriber': (True, ParameterDescriptor(
        description='start the run only once speed and the profile topic have a subscriber',
        read_only=True)),
    'imu_rate': (0, ParameterDescriptor(
        description='carbody/imu/* rate [Hz], dividing 1000 (100..1000); 0: no IMUs',
        read_only=True, integer_range=[IntegerRange(from_value=0, to_value=1000, step=1)])),
    'imu_points': ('center,front,rear', ParameterDescriptor(
        description='comma-separated points with an IMU', read_only=True)),
    'imu_noise': (IMU_NOISE, float_range('IMU white noise r.m.s. [m/s^2]', 0.0, 10.0)),
    'imu_bias': (IMU_BIAS, float_range('r.m.s. of each IMU\'s constant bias [m/s^2]', 0.0, 10.0)),
    'imu_seed': (1, ParameterDescriptor(description='seed of the IMU noise and bias',
                                        read_only=True)),
    'imu_gravity': (True, ParameterDescriptor(
        description='true: the IMUs report gravity (REP 145); false: removed', read_only=True)),
    **{f'true_zeta_{kind}_{side}': (-1.0, float_range(
        f'true vehicle\'s {side} {"secondary" if kind == "c" else "primary"} damping ratio '
        '(eq 46) behind the IMUs; negative: the nominal one', -1.0, 2.0))
       for kind in ('c', 'b') for side in ('front', 'rear')},
}


class SpeedProfile:
    """Speed and carbody-centre chainage of the simulated train against time since start."""

    def __init__(self, mode: str, speed: float, initial_speed: float,
                 acceleration: float) -> None:
        """Check the mode; speeds in m/s, acceleration in m/s²."""
        if mode not in SPEED_MODES:
            raise RideVibrationError(f'speed_mode must be one of {SPEED_MODES}, got {mode!r}')
        self.mode, self.target, self.v0, self.a = mode, speed, initial_speed, acceleration

    def speed(self, t: float) -> float:
        """Speed at ``t`` s after the start, m/s."""
        if self.mode == 'constant':
            return self.target
        if self.mode == 'ramp':
            return max(0.0, self.v0 + self.a * t)
        step = abs(self.a) * t
        if self.target >= self.v0:
            return min(self.target, self.v0 + step)
        return max(self.target, self.v0 - step)

    def distance(self, t: float) -> float:
        """Distance run in ``t`` s, m (exact for these piecewise-linear speeds)."""
        if self.mode == 'constant':
            return self.target * t
        if self.mode == 'ramp':
            if self.a >= 0 or self.v0 + self.a * t >= 0:
                return self.v0 * t + 0.5 * self.a * t * t
            t_stop = -self.v0 / self.a
            return self.v0 * t_stop + 0.5 * self.a * t_stop ** 2
        rate = abs(self.a)
        if rate == 0 or self.target == self.v0:
            return self.v0 * t
        t_end = abs(self.target - self.v0) / rate
        sign = 1.0 if self.target > self.v0 else -1.0
        tau = min(t, t_end)
        return self.v0 * tau + 0.5 * sign * rate * tau * tau + self.target * max(0.0, t - t_end)


def _survey_from(path: str, start: float,
                 speed: float) -> tuple[np.ndarray, np.ndarray, str | None]:
    """
    Return the survey's samples from ``start`` (m) on, as views, and its band-limit note.

    A start off the survey is refused; the note (None for a full-band survey) says what the
    node cannot predict on it at ``speed`` (m/s; track/spatial_psd.py).
    """
    survey = read_survey(path)
    if not survey.start_m <= start + BEHIND_M < survey.end_m:
        raise RideVibrationError(f'chainage_origin puts the train off the survey {path} '
                                 f'({survey.start_m:g}-{survey.end_m:g} m)')
    return (*survey.window(start, survey.end_m), band_note(survey_fit(survey).band, speed))


class TelemetrySim(Node):
    """Publish speed and the profile ahead of the train on the node's chainage origin."""

    def __init__(self, **options) -> None:
        """Declare parameters, synthesise the profile, create publishers and timers."""
        super().__init__(NODE_NAME, **options)
        for name, (default, descriptor) in PARAMETERS.items():
            self.declare_parameter(name, default, descriptor)
        get = self._param
        self.motion = SpeedProfile(get('speed_mode'), get('speed'), get('initial_speed'),
                                   get('acceleration'))
        form = get('profile_form')
        if form not in PROFILE_FORMS:
            raise RideVibrationError(f'profile_form must be one of {PROFILE_FORMS}, '
                                     f'got {form!r}')
        self.form = form
        params = load_params(get('vehicle_params_file') or None)
        offsets = axle_offsets(params.a_c, params.a_b)
        self.lead = float(offsets[0]) + get('lookahead')
        self.lookahead = get('lookahead')
        self.track_name = get('track_file') or f'{get("track")} seed {get("seed")}, ' \
            f'profile_length {get("profile_length"):g} m'
        self.rear = float(offsets[-1])
        self.origin = get('chainage_origin')
        source, note = self._profile_source(self.origin + float(offsets[-1]) - BEHIND_M)
        self.profile = ProfileStream(source)
        self.end_warned = 0
        self.next_index = 0
        self.t_start: int | None = None
        self.t_preload: int | None = None
        self.t_seen: int | None = None
        self.preload_ns = int(get('profile_preload') * 1e9)
        self.preloaded = 0
        # Single samples go out at most at MAX_SAMPLE_RATE: a best-effort reader (shared
        # memory) loses a burst of many hundred messages.
        self.max_per_tick = max(1, int(MAX_SAMPLE_RATE / get('speed_rate')))
        self.sent = {'speed': 0, 'profile_samples': 0, 'profile_messages': 0}
        self._create_publishers(form)
        self.wait = bool(get('wait_for_subscriber'))
        self.imu = self._live_imu(params)
        self.create_timer(1.0 / get('speed_rate'), self._tick)
        extent = (f'to {source.end_m:.2f} m' if self.profile.bounded else
                  f'every {get("profile_spacing"):g} m, extended as the run needs')
        self.get_logger().info(
            f'{get("track_file") or get("track")} seed {get("seed")}: profile from '
            f'{source.start_m:.2f} m {extent}, {form}; speed '
            f'{self.motion.mode} {self.motion.target:.3f} m/s')
        if note:
            self.get_logger().warning(note)

    def _profile_source(self, start: float) -> tuple[FixedProfile | ExtendedProfile, str | None]:
        """Return the profile from ``start`` (m) on and what the node cannot predict on it."""
        get = self._param
        # The default wavelength band, narrowed to what the spacing and length can carry.
        spacing, length = get('profile_spacing'), get('profile_length')
        band = (max(DEFAULT_WAVELENGTH_BAND_M[0], 2.0 * spacing),
                min(DEFAULT_WAVELENGTH_BAND_M[1], length))
        if get('track_file'):  # views of the survey from behind the rear axle on
            x, z, note = _survey_from(get('track_file'), start, get('speed'))
            return FixedProfile(x, z), note
        if get('profile_extend'):
            return ExtendedProfile(track_spectrum(get('track')), length, spacing, get('seed'),
                                   wavelength_band_m=band, start_m=start,
                                   crossfade_m=min(DEFAULT_CROSSFADE_M, 0.25 * length)), None
        return FixedProfile(*synthesize_profile(
            track_spectrum(get('track')), length, spacing, get('seed'),
            wavelength_band_m=band, start_m=start)), None

    def _create_publishers(self, form: str) -> None:
        """Create the speed and profile publishers (and the segment timer)."""
        self.speed_pub = self.create_publisher(
            TwistStamped, topics.ros_name(topics.SPEED), conv.INPUT_QOS)
        if form == 'samples':
            self.profile_pub = self.create_publisher(
                PointStamped, topics.ros_name(topics.PROFILE_SAMPLES), conv.INPUT_QOS)
        else:
            self.profile_pub = self.create_publisher(
                PointCloud2, topics.ros_name(topics.PROFILE_SEGMENTS), conv.INPUT_QOS)
            self.create_timer(self._param('segment_period'), self._publish_profile)

    def _param(self, name: str):
        return self.get_parameter(name).value

    def _live_imu(self, params) -> LiveImu | None:
        """Return the true vehicle's IMUs and create their publishers (None: imu_rate 0)."""
        get = self._param
        if get('imu_rate') == 0:
            return None
        points = tuple(p.strip() for p in get('imu_points').split(',') if p.strip())
        options = ImuOptions(rate_hz=get('imu_rate'), noise_rms=get('imu_noise'),
                             bias_rms=get('imu_bias'), seed=get('imu_seed'), points=points)
        true = true_vehicle(params, (get('true_zeta_c_front'), get('true_zeta_c_rear')),
                            (get('true_zeta_b_front'), get('true_zeta_b_rear')))
        imu = LiveImu(true, options, self.origin, gravity=bool(get('imu_gravity')))
        self.imu_pubs = {point: self.create_publisher(Imu, topics.ros_name(topics.IMU[point]),
                                                      conv.INPUT_QOS) for point in points}
        self._imu_cdr = {point: conv.imu_cdr(topics.IMU_FRAMES[point], options.noise_rms ** 2)
                         for point in points}
        self.sent['imu_samples'] = 0
        (front_b, front_c), (rear_b, rear_c) = true.bogie_zeta(1), true.bogie_zeta(2)
        self.get_logger().info(
            f'IMUs at {options.rate_hz} Hz on {", ".join(points)}: true zeta_c front '
            f'{front_c:.3g} rear {rear_c:.3g}, zeta_b front {front_b:.3g} rear {rear_b:.3g}, '
            f'noise {options.noise_rms:g} m/s^2')
        return imu

    def _publish_imu(self, now: int) -> None:
        """Step the true vehicle to now; publish each IMU sample (only z measured)."""
        stamps, accel = self.imu.advance(now - self.t_start, self.motion.distance)
        stamps = (self.t_start + stamps).tolist()
        for i, (point, pub) in enumerate(self.imu_pubs.items()):
            cdr = self._imu_cdr[point]
            for stamp, value in zip(stamps, accel[:, i].tolist()):
                pub.publish(cdr.fill(stamp, value))
        self.sent['imu_samples'] += len(stamps)

    def _elapsed(self, now: int) -> float | None:
        """Seconds since the train started; None while waiting or preloading the profile."""
        if self.t_preload is None:
            ready = (self.speed_pub.get_subscription_count() > 0
                     and self.profile_pub.get_subscription_count() > 0)
            if self.wait and not ready:
                return None
            # Our side sees the subscriber first; give its side time to match us, or it drops
            # the first (best-effort) messages.
            self.t_seen = now if self.t_seen is None else self.t_seen
            if self.wait and now - self.t_seen < DISCOVERY_SETTLE_S * 1e9:
                return None
            self.t_preload = now
            front = self.origin + self.lead
            self.preloaded = self.profile.index_after(front)
            self._publish_profile()
        if self.t_start is None:
            if self.form == 'samples':
                self._publish_profile()
            if self.next_index < self.preloaded or now - self.t_preload < self.preload_ns:
                return None
            self.t_start = now
            self.get_logger().info('run started')
        return (now - self.t_start) / 1e9

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        t = self._elapsed(now)
        if t is None:
            return
        self.speed_pub.publish(conv.twist_from_speed(now, self.motion.speed(t)))
        self.sent['speed'] += 1
        if self.form == 'samples':
            self._publish_profile()
        if self.imu is not None:
            self._publish_imu(now)

    def _publish_profile(self) -> None:
        """Publish the profile up to the look-ahead (segments re-cover from the rear axle)."""
        if self.t_preload is None:
            return
        now = self.get_clock().now().nanoseconds
        run = 0.0 if self.t_start is None else self.motion.distance((now - self.t_start) / 1e9)
        self._warn_track_end(run)
        end = self.profile.index_after(self.origin + run + self.lead)
        if self.form == 'samples':
            end = min(end, self.next_index + self.max_per_tick)
            if end <= self.next_index:
                return
            x, z = self.profile.samples(self.next_index, end)
            for chainage, eta in zip(x.tolist(), z.tolist()):
                self.profile_pub.publish(conv.point_from_sample(now, chainage, eta))
            self.sent['profile_messages'] += int(x.size)
        else:
            # Each segment spans from just behind the rear axle to the look-ahead: a lost
            # segment (best-effort readers) or a late subscriber is covered by the next one,
            # and the node's buffer replaces the samples it already has.
            rear = self.origin + run + self.rear - SEGMENT_BEHIND_M
            start = min(self.profile.index_from(rear), self.next_index)
            if end <= start:
                return
            x, z = self.profile.samples(start, end)
            self.profile_pub.publish(conv.cloud_from_profile(now, x, z))
            self.sent['profile_messages'] += 1
        if self.imu is not None:
            self.imu.add_profile(x, z)
        self.sent['profile_samples'] += int(x.size)
        self.next_index = max(self.next_index, end)
        self.profile.discard_before(self.origin + run + self.rear - BEHIND_M)

    def _warn_track_end(self, run: float) -> None:
        """Warn when the look-ahead, then the leading axle, reach the end of a bounded track."""
        if not self.profile.bounded or self.end_warned == 2:
            return
        end = self.profile.end_m
        lead = self.origin + run + self.lead - self.lookahead
        if self.end_warned == 0 and self.origin + run + self.lead > end:
            self.end_warned = 1
            self.sent['track_end_m'] = end
            self.get_logger().warning(
                f'the track ends at {end:.1f} m ({self.track_name}): nothing more to publish; '
                f'{end - lead:.0f} m on, the node predicts without profile (zero excitation, '
                'flagged on ride_comfort and carbody/accel/uncovered)')
        if self.end_warned == 1 and lead > end:
            self.end_warned = 2
            self.get_logger().warning(f'the leading axle has run off the end of the track at '
                                      f'{end:.1f} m: the node now sees no profile')


@ends_process('telemetry_sim')
def main(args: Sequence[str] | None = None) -> int:
    """Run the simulator until SIGINT or SIGTERM; print what it sent as one JSON line."""
    return run_node(TelemetrySim, NODE_NAME, args,
                    on_exit=lambda node: print_json_line({'telemetry_sim_sent': node.sent}))


if __name__ == '__main__':
    sys.exit(main())
