"""
A live session end to end: telemetry_sim + node + record, analysed; then replayed.

One session is recorded per module (200 km/h on ore-good, the node with
config/ride_vibration.yaml, ``record`` on its default topics, ≥ 60 s of model output) and
serves both tests:

- its analysis (the report's third-octave band powers, as ``analyze`` writes them) is within
  ±2 dB of eq 45 over 0.5-20 Hz at each point: the live pipeline (DDS, the node's streaming
  stepper, the recorder, the bag reader) keeps the model's physics;
- ``replay --clock`` of its inputs drives a fresh node (``use_sim_time:=true``, the same
  parameters) that publishes the recorded outputs again.

The track is synthesised over the session's own length (``profile_length``), as ``simulate``
does: its harmonic lines are then about 1/T apart in frequency, resolved by the record, and
each band carries the spectrum's exact variance. On telemetry_sim's default 20-km track a
61-s record is one random sample of it whose low third octaves scatter by ±2.5 dB (seed 1:
+2.47 dB at 1.58 Hz at the centre, identically in the live run and in the block simulator fed
the same track), which a ±2 dB check cannot tell from a fault.

Alignment of the replayed outputs: each node starts its model at rest, at chainage_origin, at
its first clock reading t0 after the first accepted speed, and stamps output k with
t0 + k·5 ms. The recording node's t0 is a tick of its wall clock; the fresh node's t0' is a
tick of the replayed /clock (bag time, 10 ms apart) after the replayed first speed, so the
two grids differ by a constant D = t0' − t0 (a few ms, not a multiple of 5 ms). The speed is
constant and the profile is indexed by chainage, so output k of both is the same physical
state: the recorded stamps are compared with the replayed stamps minus D (equal integers),
over the overlap after START_UP_S of model time.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import signal
import time

import numpy as np
import pytest

from ride_vibration.analysis.report import analyze_bag
from ride_vibration.analysis.report_files import json_safe, write_outputs
from ride_vibration.analysis.session_bag import read_outputs, read_speed
from ride_vibration.bag import open_bag
from ride_vibration.params import POINTS, config_dir
from ros_testing import python_module, start_process, stop_process

rclpy = pytest.importorskip('rclpy')
from geometry_msgs.msg import AccelStamped  # noqa: E402

from node_testing import Probe, accel_arrays, relative_rms  # noqa: E402
from ride_vibration.ros.conversions import ACCEL_QOS, stamp_to_ns  # noqa: E402

SPEED = 200.0 / 3.6
TRACK = 'ore-good'
#: Model output recorded, s of stamps (the brief: at least 60 s).
SESSION_S = 61.0
#: Model output of the replay compared with the recording, s. The property is sample-by-sample
#: identity (equal stamps after D, r.m.s. difference < 1 %): the node's state forgets its start
#: within about 1.3 s (the slowest mode, carbody bounce near 1 Hz at zeta_c 0.12: 1/(zeta w)),
#: so after START_UP_S each of the 1600 settled samples a point compares is an independent
#: check of the replayed inputs and clock; 20 more seconds repeat that check (the 30 s this
#: was measured the player, not the property), and cost 20 s of the suite's critical path.
REPLAY_S = 10.0
#: Model time skipped at the start of the comparison, s.
START_UP_S = 2.0
#: Profile published before the first speed, s (telemetry_sim's profile_preload).
PRELOAD_S = 4.0
#: Length of the synthetic track: the session's run and 50 m (see the module docstring).
PROFILE_M = SPEED * (SESSION_S + 2.0) + 50.0
STEP_NS = 5_000_000  # output_rate 200 Hz
PARAMS_FILE = str(config_dir() / 'ride_vibration.yaml')
#: The recorded inputs that the replay publishes.
INPUTS = ('/speed', '/track/vertical_profile')
ROS_KEYS = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID', 'ROS_LOG_DIR')


@dataclasses.dataclass
class Session:
    """A recorded live session: the bag, its analysis summary and the processes' stderr."""

    bag: pathlib.Path
    summary: dict
    files: dict[str, str]
    stderr: dict[str, str]
    seconds: float


def _span_s(samples: list[int]) -> float:
    return (samples[-1] - samples[0]) / 1e9 if len(samples) > 1 else 0.0


def _received_s(samples: list[tuple[int, float]]) -> float:
    """
    Return the stamp span of a probe's collected samples, s.

    In constant time: the probe checks it after every message it takes, and a check that
    copied every stamp (O(n), 600 messages a second) slowed the probe until its reader
    dropped samples, near the end of the replay, in loaded runs.
    """
    return (samples[-1][0] - samples[0][0]) / 1e9 if len(samples) > 1 else 0.0


def _record_session(tmp: pathlib.Path, env: dict[str, str], context) -> dict[str, str]:
    """Run node, record and telemetry_sim until SESSION_S of output; return their stderr."""
    bag = tmp / 'session_bag'
    procs = {'node': start_process(python_module(
        'ride_vibration.ros.node', '--ros-args', '--params-file', PARAMS_FILE), env)}
    procs['record'] = start_process(python_module(
        'ride_vibration.ros.recorder', '--out', str(bag)), env)
    probe = Probe(context, 'session_probe')
    stamps: list[int] = []
    sub = probe.node.create_subscription(
        AccelStamped, 'carbody/accel/center',
        lambda msg: stamps.append(stamp_to_ns(msg.header.stamp)), ACCEL_QOS)
    stderr = {}
    try:
        # Two subscribers to the node's outputs (the probe and the recorder): both run.
        probe.spin_until(lambda: sub.get_publisher_count() > 0
                         and probe.node.count_subscribers('/carbody/accel/center') >= 2,
                         60.0, 'the node and the recorder')
        procs['sim'] = start_process(python_module(
            'ride_vibration.ros.telemetry_sim', '--ros-args', '-p', f'speed:={SPEED}',
            '-p', f'track:={TRACK}', '-p', f'profile_preload:={PRELOAD_S}',
            '-p', f'profile_length:={PROFILE_M}'), env)
        # telemetry_sim starts as soon as the node subscribes; the recorder subscribes only
        # once it has seen the new publishers (its discovery, then the match), which took up
        # to ~2.5 s here: the preload gives it that time before the first speed.
        probe.spin_until(lambda: all(probe.node.count_subscribers(topic) >= 2 for topic in (
            '/speed', '/track/vertical_profile')), 60.0, 'the recorder to find the inputs')
        probe.spin_until(lambda: _span_s(stamps) >= SESSION_S, SESSION_S + 60.0,
                         f'{SESSION_S} s of model output')
    finally:
        # The recorder last: it stops once no message came for 0.3 s (while publishers
        # still publish, it would go on recording for its 10 s drain limit).
        codes = {}
        for name in ('node', 'sim', 'record'):
            if name in procs:
                codes[name], _, stderr[name] = stop_process(procs[name], signal.SIGINT,
                                                            timeout=30.0)
        probe.close()
    assert all(code == 0 for code in codes.values()), (codes, stderr)
    return stderr


@pytest.fixture(scope='module')
def session(tmp_path_factory, ros_module_env) -> Session:
    """Record one live session on a domain of its own and analyse it."""
    tmp = tmp_path_factory.mktemp('live_session')
    started = time.monotonic()
    env = ros_module_env
    with pytest.MonkeyPatch.context() as patch:
        for key in ROS_KEYS:
            patch.setenv(key, env[key])
        context = rclpy.Context()
        rclpy.init(context=context)
        try:
            stderr = _record_session(tmp, env, context)
        finally:
            rclpy.shutdown(context=context)
    analysis = analyze_bag(str(tmp / 'session_bag'))
    files = write_outputs(analysis, tmp / 'analysis')
    summary = json.loads(json.dumps(json_safe(analysis.summary)))
    return Session(tmp / 'session_bag', summary, files, stderr, time.monotonic() - started)


def test_live_session_psd_matches_theory(session):
    """Third-octave band powers of the recorded outputs within ±2 dB of eq 45, 0.5-20 Hz."""
    for name, err in session.stderr.items():
        assert 'Traceback' not in err, (name, err)
    assert 'record: wrote' in session.stderr['record']
    s = session.summary
    assert s['duration_s'] >= 60.0
    assert s['output_rate_hz'] == pytest.approx(200.0)
    assert s['speed']['mean_kmh'] == pytest.approx(200.0, rel=1e-9)
    assert s['theory']['zeta_b'] == 0.22 and s['theory']['zeta_c'] == 0.12
    assert 'recorded' in s['theory']['damping_source']
    # Nothing lost: the stamps are the uniform 5 ms grid. The node may stop (SIGINT) between
    # publishing a sample's centre and its rear: then the points differ by one sample.
    for warning in s['warnings']:
        assert warning.startswith('the points hold'), warning
        counts = json.loads(warning.split('hold ')[1].split(' samples')[0])
        assert max(counts) - min(counts) <= 1, warning
    bands = s['third_octave']
    assert bands['centre_hz'][0] == pytest.approx(0.5012, rel=1e-3)
    assert bands['centre_hz'][-1] == pytest.approx(19.95, rel=1e-3)
    worst = {}
    for point in POINTS:
        db = 10 * np.log10(np.array(bands[point]['measured'])
                           / np.array(bands[point]['theory']))
        worst[point] = float(np.max(np.abs(db)))
        assert np.all(np.abs(db) < 2.0), (point, np.round(db, 2).tolist())
        assert abs(s['points'][point]['band_rms_db']) < 1.0, point
    print(f'live session: {s["duration_s"]:.1f} s, worst third-octave |dB| '
          + ', '.join(f'{p} {v:.2f}' for p, v in worst.items())
          + f'; recorded and analysed in {session.seconds:.1f} s')
    for name in ('psd_center.png', 'psd_front.png', 'psd_rear.png', 'comfort.png'):
        assert os.path.getsize(session.files[name]) > 1000


@pytest.mark.slow  # alone, it records the session first: about 125 s
def test_replay_clock_reproduces_recorded_outputs(session, ros_env, ros_context):
    """A fresh node on ``replay --clock`` of the inputs republishes the recorded outputs."""
    with open_bag(session.bag) as reader:
        recorded = read_outputs(reader)
        speed_ns, _ = read_speed(reader)
        assert '/clock' not in reader.topics
        # The bag starts with the node's own diagnostics, seconds before telemetry_sim's
        # first profile: the replay starts at the first input (every input is replayed; the
        # skipped seconds held only outputs and /clock ticks before anything to model).
        first_input_ns = next(iter(reader.raw_messages(INPUTS)))[1]
        skip_s = max(0.0, (first_input_ns - reader.start_ns) // 1_000_000 / 1e3 - 0.01)
    # The bag holds the session's start: the first speed came before the model's first step.
    assert speed_ns[0] < recorded.stamps_ns[0], 'the recorder missed the first speeds'
    assert np.all(np.diff(recorded.stamps_ns) == STEP_NS)

    node = start_process(python_module(
        'ride_vibration.ros.node', '--ros-args', '--params-file', PARAMS_FILE,
        '-p', 'use_sim_time:=true'), ros_env)
    probe = Probe(ros_context, 'replay_probe')
    player = None
    try:
        probe.subscribe_outputs()
        probe.wait_matched(timeout=60.0)
        # Only the inputs: the fresh node publishes the outputs itself. The delay lets the
        # node's side of the (best-effort) input subscriptions match too.
        player = start_process(python_module(
            'ride_vibration.ros.player', str(session.bag), '--clock',
            '--topics', *INPUTS, '--start-offset', f'{skip_s:.3f}',
            '--wait-for-subscribers', '30', '--delay', '1'), ros_env)
        probe.spin_until(lambda: all(_received_s(probe.accel[p]) >= REPLAY_S
                                     for p in POINTS), REPLAY_S + 60.0,
                         f'{REPLAY_S} s of replayed model output')
        # The replay's outputs: what the node publishes once the player has stopped (its
        # clock source gone mid-stream) is not what a replay reproduces.
        replayed_to = min(probe.accel[p][-1][0] for p in POINTS)
        code, _, player_err = stop_process(player, signal.SIGINT)
        assert code == 0 and 'Traceback' not in player_err, player_err
    finally:
        if player is not None and player.poll() is None:
            stop_process(player, signal.SIGKILL)
        code, _, err = stop_process(node, signal.SIGINT)
        probe.close()
    assert code == 0 and 'Traceback' not in err, err
    assert probe.status('model and clock')[2]['clock_jumps_forward'] == '0'

    t0 = recorded.stamps_ns[0]
    report = []
    for i, point in enumerate(POINTS):
        stamps, values = accel_arrays([s for s in probe.accel[point] if s[0] <= replayed_to])
        assert np.all(np.diff(stamps) == STEP_NS), point  # the fresh node's grid, complete
        offset = int(stamps[0] - t0)  # D = t0' - t0
        assert abs(offset) < 100_000_000, offset  # both started on the same speed message
        shifted = stamps - offset
        common, ir, ip = np.intersect1d(recorded.stamps_ns, shifted, return_indices=True)
        settled = common >= t0 + int(START_UP_S * 1e9)
        assert (common[-1] - common[0]) / 1e9 >= REPLAY_S - 1.0
        ref, got = recorded.accel[ir, i], values[ip]
        whole = relative_rms(got, ref)
        diff = relative_rms(got[settled], ref[settled])
        report.append(f'{point} D {offset / 1e6:+.3f} ms, {common.size} samples, '
                      f'rms diff {100 * diff:.2e} % ({100 * whole:.2e} % with start-up)')
        assert diff < 0.01, report[-1]
    print(f'replay from {skip_s:.2f} s into the bag: ' + '; '.join(report))
