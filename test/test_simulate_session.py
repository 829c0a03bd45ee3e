"""
``simulate``: the bag holds what telemetry_sim + the node publish, with the node's numbers.

The strongest check runs the node's own ROS-free pipeline (streaming stepper, its chainage
and decimation rules) on the simulated inputs and asks for the same stamps and samples.
"""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

from ride_vibration import topics as tp
from ride_vibration.analysis.session import SessionOptions, SpeedProfile, generate_session
from ride_vibration.analysis.session_bag import write_session
from ride_vibration.bag import open_bag
from ride_vibration.cli import main
from ride_vibration.live.pipeline import Pipeline
from ride_vibration.params import POINTS, load_params
from ride_vibration.track.profile import axle_offsets
from ride_vibration.units import NS

V = 200 / 3.6


@pytest.fixture(scope='module')
def bag(tmp_path_factory) -> pathlib.Path:
    """Write a 30 s session at 200 km/h with the command line."""
    path = tmp_path_factory.mktemp('sim') / 'session'
    assert main(['simulate', '--speed-kmh', '200', '--duration', '30', '--seed', '4',
                 '--out', str(path)]) == 0
    return path


def test_topics_types_counts(bag):
    with open_bag(bag) as reader:
        types = {name: info.msgtype for name, info in reader.topics.items()}
        counts = {name: info.count for name, info in reader.topics.items()}
    assert types == {name: tp.TYPES[name] for name in (
        tp.SPEED, tp.PROFILE_SEGMENTS, *tp.ACCEL.values(), tp.UNCOVERED, tp.CHAINAGE,
        tp.RIDE_COMFORT,
        tp.DIAGNOSTICS)}
    assert counts[tp.UNCOVERED] == 0   # the topic is there: profile under every axle throughout
    assert counts[tp.CHAINAGE] == 30 * 20                           # the node's 20 Hz
    assert types['/carbody/accel/center'] == 'geometry_msgs/msg/AccelStamped'
    for topic in tp.ACCEL.values():
        assert counts[topic] == 30 * 200
    assert counts[tp.SPEED] == 30 * 50
    assert counts[tp.RIDE_COMFORT] == counts[tp.DIAGNOSTICS] == 29   # 1 Hz, after 1 s
    assert 55 <= counts[tp.PROFILE_SEGMENTS] <= 62                   # 0.5 s segments + preload


def test_stamps_rates_and_frames(bag):
    with open_bag(bag) as reader:
        for point in POINTS:
            cols = reader.read_arrays(tp.ACCEL[point], ['header.stamp', 'accel.linear.z'])
            stamps = cols['header.stamp']
            assert np.all(np.diff(stamps) == NS // 200)                  # exactly 200 Hz
            assert np.array_equal(cols['timestamp'], stamps)             # log time = stamp
            assert np.all(np.isfinite(cols['accel.linear.z']))
        speed = reader.read_arrays(tp.SPEED, ['header.stamp', 'twist.linear.x'])
        assert np.all(np.diff(speed['header.stamp']) == NS // 50)
        assert np.allclose(speed['twist.linear.x'], V)
        assert speed['header.stamp'][0] == stamps[0]                     # model t0 = 1st speed
        frames, comfort, first_cloud = {}, [], None
        for topic, t, msg in reader.messages():
            if topic in tp.ACCEL.values() or topic == tp.SPEED:
                frames[topic] = msg.header.frame_id
            elif topic == tp.PROFILE_SEGMENTS and first_cloud is None:
                first_cloud = (t, msg)
            elif topic == tp.RIDE_COMFORT:
                comfort.append(msg)
    assert frames == {tp.SPEED: 'base_link', tp.ACCEL['center']: 'carbody_center',
                      tp.ACCEL['front']: 'carbody_front', tp.ACCEL['rear']: 'carbody_rear'}
    t, cloud = first_cloud
    assert t == speed['header.stamp'][0] - NS                           # preloaded 1 s before
    assert cloud.header.frame_id == 'track'
    assert [(f.name, f.offset, f.datatype) for f in cloud.fields] == [('x', 0, 8), ('z', 8, 8)]
    x = np.frombuffer(cloud.data.tobytes(), '<f8').reshape(-1, 2)[:, 0]
    params = load_params()
    offsets = axle_offsets(params.a_c, params.a_b)
    assert x[0] == pytest.approx(offsets[-1] - 10.0)                    # 10 m behind rear axle
    assert x[-1] == pytest.approx(offsets[0] + 100.0, abs=0.25)         # 100 m look-ahead
    names = [st.name for st in comfort[0].status]
    assert names == [f'ride comfort: {tp.FRAMES[p]}' for p in POINTS]
    keys = [kv.key for kv in comfort[-1].status[0].values]
    assert keys == [key for _, key in tp.COMFORT_FIELDS]
    assert comfort[-1].header.stamp.sec - comfort[0].header.stamp.sec == 28


@pytest.mark.slow  # 7 s in a loaded 2-core run
def test_matches_the_node_pipeline():
    """The node's streaming pipeline on the same messages gives the same stamps and samples."""
    params = load_params()
    ramp = SpeedProfile(np.array([0.0, 10.0]), np.array([30.0, 60.0]))
    opt = SessionOptions(duration_s=10.0, speed=ramp, seed=7, output_rate=250)
    session = generate_session(params, opt)
    pipe = Pipeline(params, opt.config())
    pipe.offer_profile(session.profile_x, session.profile_z, int(session.speed_ns[0]))
    stamps, accel = [], []
    ticks = np.append(session.speed_ns, session.speed_ns[-1] + NS // 50)
    for i, (t, v) in enumerate(zip(session.speed_ns.tolist(), session.speed_mps.tolist())):
        assert pipe.offer_speed(t, v, t) is None
        for now in (t, int(ticks[i + 1]) - 1):                          # every step once
            block = pipe.advance(now)
            if block is not None:
                stamps.append(block.stamps)
                accel.append(block.accel)
    stamps, accel = np.concatenate(stamps), np.concatenate(accel)
    assert np.array_equal(stamps, session.accel_ns)
    scale = np.sqrt(np.mean(accel ** 2))
    assert np.max(np.abs(accel - session.accel)) < 1e-9 * scale
    assert pipe.counts['steps_uncovered'] == session.uncovered_steps == 0


def test_ramp_chainage_is_the_integral_of_speed():
    """Chainage after a 0 -> 100 km/h ramp: the area under the profile (v²/2a)."""
    ramp = SpeedProfile(np.array([0.0, 20.0]), np.array([0.0, 100 / 3.6]))
    session = generate_session(load_params(), SessionOptions(duration_s=25.0, speed=ramp))
    t = (session.comfort_ns - session.speed_ns[0]) / NS
    exact = np.where(t <= 20, 0.5 * (100 / 3.6 / 20) * t ** 2,
                     0.5 * 100 / 3.6 * 20 + 100 / 3.6 * (t - 20))
    assert np.max(np.abs(session.chainage_at_comfort - exact)) < 0.5      # ZOH of 50 Hz speed


def test_samples_form(tmp_path):
    session = generate_session(load_params(), SessionOptions(
        duration_s=3.0, speed=SpeedProfile.constant(V), profile_form='samples'))
    counts = write_session(session, tmp_path / 'bag', compression=None)
    assert tp.PROFILE_SEGMENTS not in counts
    assert counts[tp.PROFILE_SAMPLES] == session.profile_x.size
    with open_bag(tmp_path / 'bag') as reader:
        cols = reader.read_arrays(tp.PROFILE_SAMPLES, ['header.stamp', 'point.x', 'point.z'])
        _, _, first = next(reader.messages([tp.PROFILE_SAMPLES]))
    assert first.header.frame_id == 'track'
    assert np.array_equal(cols['point.x'], session.profile_x)
    assert np.all(np.diff(cols['header.stamp']) >= 0)


def test_comfort_status_mirrors_the_node():
    """The bag form of a ride_comfort status (simulate) equals the node's message."""
    diagnostics = pytest.importorskip('ride_vibration.ros.diagnostics')
    conversions = pytest.importorskip('ride_vibration.ros.conversions')
    from ride_vibration.comfort import ComfortMonitor
    monitor = ComfortMonitor(200.0)
    monitor.update(np.random.default_rng(1).normal(0.0, 0.3, 200 * 12))
    ours = tp.comfort_status('front', monitor.snapshot())
    theirs = diagnostics.comfort_status('carbody_front', monitor, True)
    assert ours['name'] == theirs.name and ours['message'] == theirs.message
    assert ours['level'] == conversions.level_of(theirs)
    assert ours['hardware_id'] == theirs.hardware_id
    assert {kv['key']: kv['value'] for kv in ours['values']} == conversions.values_of(theirs)


@pytest.mark.parametrize('text, message', [
    ('t,speed_kmh\n0,100\n0,120\n', ':3: t must increase strictly'),
    ('t,speed_mps\n0,10\n1,-1\n', ':3: negative speed'),
    ('t,speed_kmh\n0,nan\n', ':2: t and speed_kmh must be finite'),
    ('time,speed\n0,1\n', 'header must name t and speed_kmh or speed_mps'),
    ('t,speed_kmh\n0,abc\n', ':2: expected numbers'),
])
def test_speed_profile_errors(tmp_path, capsys, text, message):
    csv = tmp_path / 'speed.csv'
    csv.write_text(text)
    code = main(['simulate', '--speed-profile', str(csv), '--duration', '1',
                 '--out', str(tmp_path / 'bag')])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / 'bag').exists()
