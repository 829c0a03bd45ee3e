"""telemetry_sim: its speed laws, and the profile it publishes ahead of the train over DDS."""

from __future__ import annotations

import signal

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, TwistStamped
from sensor_msgs.msg import PointCloud2

from node_testing import Probe
from ride_vibration.params import load_params
from ride_vibration.ros.conversions import sample_from_point, speed_from_twist, stamp_to_ns
from ride_vibration.ros.telemetry_sim import SpeedProfile
from ride_vibration.topics import profile_from_cloud
from ros_testing import python_module, start_process, stop_process

ORIGIN, SPACING, LOOKAHEAD = 1000.0, 0.5, 30.0
#: How late a tick of telemetry_sim may come on a loaded machine (three test workers and
#: their ROS processes on two cores: 57 ms was seen) with the look-ahead still holding the
#: leading axle covered: at 20 m/s, 1 s late leaves 6 m of the 30 m look-ahead.
LATE_TICK_S = 1.0


@pytest.mark.parametrize('mode, v0, target, accel', [
    ('constant', 0.0, 20.0, 0.0), ('ramp', 5.0, 0.0, 1.5), ('ramp', 6.0, 0.0, -2.0),
    ('cruise', 10.0, 20.0, 2.0), ('cruise', 30.0, 12.0, 1.0)])
def test_speed_laws_and_their_distance(mode, v0, target, accel):
    law = SpeedProfile(mode, target, v0, accel)
    t = np.linspace(0.0, 20.0, 200001)
    v = np.array([law.speed(x) for x in t])
    assert np.all(v >= 0.0)
    if mode == 'constant':
        assert np.all(v == target)
    if mode == 'cruise':
        assert v[0] == v0 and v[-1] == target
        assert np.all(np.diff(v) * np.sign(target - v0) >= 0)
    if mode == 'ramp':
        assert v[0] == v0 and np.allclose(v[:100], np.maximum(0.0, v0 + accel * t[:100]))
    # distance() is the exact integral of speed()
    numeric = np.concatenate([[0.0], np.cumsum((v[1:] + v[:-1]) / 2 * np.diff(t))])
    for i in (1000, 50000, 200000):
        assert law.distance(t[i]) == pytest.approx(numeric[i], abs=1e-6)


def test_unknown_speed_mode_is_refused():
    with pytest.raises(ValueError, match='speed_mode'):
        SpeedProfile('warp', 1.0, 0.0, 0.0)


@pytest.mark.parametrize('form', ['samples', 'segments'])
def test_profile_covers_the_train_from_the_start(form, ros_env, ros_context):
    sim = start_process(python_module(
        'ride_vibration.ros.telemetry_sim', '--ros-args', '-p', f'profile_form:={form}',
        '-p', 'speed_mode:=cruise', '-p', 'initial_speed:=10.0', '-p', 'speed:=20.0',
        '-p', 'acceleration:=2.0', '-p', f'chainage_origin:={ORIGIN}',
        '-p', f'profile_spacing:={SPACING}', '-p', f'lookahead:={LOOKAHEAD}',
        '-p', 'segment_period:=0.2', '-p', 'profile_preload:=0.3'), ros_env)
    probe = Probe(ros_context)
    # Speed and profile messages in the order telemetry_sim published them: by header stamp
    # (each is stamped when published). Their arrival order across two topics is not that:
    # a probe that comes late to both takes the speed first (its subscription is first).
    events: list[tuple[int, str, object]] = []
    node = probe.node

    def collect(kind: str, parse):
        return lambda m: events.append((stamp_to_ns(m.header.stamp), kind, parse(m)))
    node.create_subscription(TwistStamped, 'speed', collect('speed', speed_from_twist), 100)
    node.create_subscription(PointStamped, 'track/vertical_irregularity',
                             collect('profile', sample_from_point), 5000)
    node.create_subscription(PointCloud2, 'track/vertical_profile',
                             collect('profile', profile_from_cloud), 100)
    try:
        def six_seconds() -> bool:
            assert sim.poll() is None, 'telemetry_sim exited early'
            return sum(kind == 'speed' for _, kind, _ in events) >= 300
        probe.spin_until(six_seconds, 40.0, '6 s of speed')
    finally:
        code, out, err = stop_process(sim, signal.SIGINT)
        probe.close()
    assert code == 0, err

    params = load_params()
    lead = params.a_c + params.a_b
    chainage, front, speeds = [], [], []
    events.sort(key=lambda event: event[0])  # stable: a topic's own order kept
    for _, kind, data in events:
        if kind == 'profile':
            x = np.atleast_1d(np.asarray(data[0]))
            assert np.allclose(np.diff(x), SPACING)  # each segment contiguous
            # Samples never repeat; a segment re-covers from behind the rear axle.
            assert not chainage or (x[0] > chainage[-1] if form == 'samples'
                                    else x[0] <= chainage[-1] + SPACING * 1.01)
            chainage.extend(x.tolist())
        else:
            speeds.append(data)
            front.append(max(chainage) if chainage else -np.inf)
    chainage = np.unique(np.round(np.asarray(chainage), 9))
    # Together: contiguous, no gaps, starting behind the rear axle.
    assert np.allclose(np.diff(chainage), SPACING)
    assert chainage[0] <= ORIGIN - lead
    # Before the train moves, the profile reaches the look-ahead ahead of the leading axle.
    assert front[0] >= ORIGIN + lead + LOOKAHEAD - SPACING
    # Speed follows the cruise law; the profile stays ahead of the leading axle.
    law = SpeedProfile('cruise', 20.0, 10.0, 2.0)
    t0 = speeds[0][0]
    margins = []
    for (stamp, speed), ahead in zip(speeds, front):
        t = (stamp - t0) / 1e9
        assert speed == pytest.approx(law.speed(t), abs=1e-9)
        # Samples follow the speed message of their tick; allow the travel in a late tick
        # and, for segments, in one segment period (0.2 s).
        slack = SPACING + 20.0 * (LATE_TICK_S + (0.2 if form == 'segments' else 0.0))
        margins.append(ahead - (ORIGIN + law.distance(t) + lead))
        assert margins[-1] >= LOOKAHEAD - slack > 0.0, (t, margins[-1])
    print(f'{form}: profile ahead of the leading axle by {min(margins):.2f} m at least '
          f'(look-ahead {LOOKAHEAD} m)')
    assert speeds[-1][1] == 20.0
