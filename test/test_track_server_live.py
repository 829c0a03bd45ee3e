"""
The live node fed by ``track_server`` over DDS predicts what ``simulate --track-file`` does.

``record``, ``track_server`` and ``ride_vibration_node`` run as their own processes; the test
process publishes a constant speed and position fixes and collects the node's accelerations
and ``chainage``. The same speed history offline (``simulate --track-file`` at the same start
chainage) must give the same accelerations (≤ 1 % r.m.s.), which holds only if the server
followed the node's chainage and served the right stretch. The recorded bag knows where the
train was: its resimulation, at the recorded chainage, reproduces the live outputs.
"""

from __future__ import annotations

import signal

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, TwistStamped
from sensor_msgs.msg import PointCloud2

from node_testing import Probe, accel_arrays, relative_rms
from ride_vibration import topics as tp
from ride_vibration.analysis.resimulate import resimulate
from ride_vibration.analysis.session_bag import read_outputs
from ride_vibration.analysis.session_chainage import read_chainage
from ride_vibration.bag import open_bag
from ride_vibration.cli import main as cli
from ride_vibration.model.statespace import POINTS
from ride_vibration.params import load_params
from ride_vibration.ros.conversions import (PROFILE_QOS, point_from_sample, stamp_to_ns,
                                            twist_from_speed)
from ride_vibration.track.profile import synthesize_profile
from ride_vibration.track.spectra import track_spectrum
from ros_testing import python_module, start_process, stop_process

V = 200 / 3.6
ORIGIN = 1500.0
N_OUTPUT = 1600  # 8 s at 200 Hz: 444 m of line, served segment by segment


@pytest.mark.slow  # ~25-45 s: three processes start, 8 s of live session
def test_node_on_track_server_matches_simulate_track_file(ros_env, ros_context, tmp_path):
    x, z = synthesize_profile(track_spectrum('ore-poor'), 3000.0, 0.25, 23, start_m=1000.0)
    survey = tmp_path / 'line.csv'
    np.savetxt(survey, np.column_stack((x, 1e3 * z)), delimiter=',',
               header='# a surveyed line\nchainage_m,eta_mm', comments='', fmt='%.10g')
    recorded = tmp_path / 'recorded'
    recorder = start_process(python_module('ride_vibration.ros.recorder', '--out',
                                           str(recorded)), ros_env)
    node = start_process(python_module(
        'ride_vibration.ros.node', '--ros-args', '-p', f'chainage_origin:={ORIGIN}'), ros_env)
    server = start_process(python_module(
        'ride_vibration.ros.track_server', '--ros-args', '-p', f'track_file:={survey}',
        '-p', f'chainage_origin:={ORIGIN}'), ros_env)
    probe = Probe(ros_context)
    chainage, segments = [], []
    try:
        probe.subscribe_outputs()
        probe.node.create_subscription(PointStamped, 'chainage', lambda m: chainage.append(
            (stamp_to_ns(m.header.stamp), m.point.x)), 100)
        probe.node.create_subscription(PointCloud2, 'track/vertical_profile',
                                       segments.append, PROFILE_QOS)
        speed_pub = probe.node.create_publisher(TwistStamped, 'speed', 10)
        fix_pub = probe.node.create_publisher(PointStamped, 'position_fix', 10)
        probe.wait_matched([speed_pub, fix_pub], timeout=60.0)
        # The server serves the start before the train moves; the node buffers it.
        probe.spin_until(lambda: len(segments) >= 2, 30.0, 'the track server\'s segments')

        def node_has_profile() -> bool:
            status = probe.status('track profile input')
            return status is not None and int(status[2]['accepted']) > 0
        probe.spin_until(node_has_profile, 30.0, 'the node to store the served profile')
        # The recorder subscribes to each topic once it has discovered its publisher: wait
        # for it (beside the probe, and the node on speed and the profile) and for a segment
        # served after the server itself matched it, before the train moves, or the bag
        # misses the session's first chainage, speeds or stretch of line. The graph shows the
        # recorder's subscription before the server has matched it (its own discovery): a
        # segment sent in between reached the probe and not the bag, once in 5 runs of the
        # process tier, and the resimulation then lacked the profile under the rear axles.
        # The speed is the probe's own writer: its match count (the node and the recorder).
        subscribers = {tp.CHAINAGE: 2, tp.ACCEL['center']: 2, tp.PROFILE_SEGMENTS: 3}
        probe.spin_until(lambda: speed_pub.get_subscription_count() >= 2 and all(
            probe.node.count_subscribers(topic) >= n for topic, n in subscribers.items()),
            30.0, 'the recorder to subscribe')

        def server_matched() -> bool:  # the node, the probe and the recorder
            status = probe.status('track file')
            return status is not None and int(status[2]['profile_subscribers']) >= 3
        probe.spin_until(server_matched, 30.0, 'the track server to match the recorder')
        served = len(segments)
        probe.spin_until(lambda: len(segments) > served, 30.0, 'a segment for the recorder')

        def send_speed() -> None:
            speed_pub.publish(twist_from_speed(probe.node.get_clock().now().nanoseconds, V))
        probe.node.create_timer(0.02, send_speed)
        probe.spin_until(lambda: all(len(probe.accel[p]) >= N_OUTPUT for p in POINTS), 60.0,
                         f'{N_OUTPUT} output samples per point')
        live = {p: accel_arrays(probe.accel[p][:N_OUTPUT])[1] for p in POINTS}
        # A fix 50 m off the estimate re-anchors (flagged); one 1e6 m off is rejected.
        stamp, here = chainage[-1]
        now = probe.node.get_clock().now().nanoseconds
        fix_pub.publish(point_from_sample(now, here + V * (now - stamp) / 1e9 + 50.0, 0.0))
        fix_pub.publish(point_from_sample(now, 1e6, 0.0))

        def flagged() -> bool:
            status = probe.status('chainage')
            return status is not None and int(status[2]['fixes_reanchored']) >= 1 and \
                int(status[2]['rejected_absurd']) >= 1
        probe.spin_until(flagged, 20.0, 'the re-anchor and the rejection in /diagnostics')
        level, message, values = probe.status('chainage')
        # A second and a half after the re-anchor, for the recording's resimulation below.
        more = len(probe.accel['center']) + 300
        probe.spin_until(lambda: len(probe.accel['center']) >= more, 20.0, 'more outputs')
    finally:
        codes = [stop_process(proc, signal.SIGINT) for proc in (server, node, recorder)]
        probe.close()
    for code, _, err in codes:
        assert code == 0 and 'Traceback' not in err, err
    assert level == tp.WARN and 're-anchored' in message
    assert abs(float(values['last_correction_m']) - 50.0) < 2.0

    # chainage: model-time stamps, >= 10 Hz, the carbody centre at origin + V (t - t0).
    t = np.array([c[0] for c in chainage])
    s = np.array([c[1] for c in chainage])
    t0 = accel_arrays(probe.accel['center'])[0][0]
    before = t < t0 + N_OUTPUT * 5_000_000
    assert np.median(np.diff(t[before])) <= 0.1e9
    np.testing.assert_allclose(s[before], ORIGIN + V * (t[before] - t0) / 1e9, atol=1e-6)

    # The same speed history offline, on the same file from the same chainage.
    bag = tmp_path / 'offline'
    assert cli(['simulate', '--speed-kmh', '200', '--duration', str(N_OUTPUT / 200 + 1),
                '--track-file', str(survey), '--start-chainage', str(ORIGIN),
                '--out', str(bag)]) == 0
    with open_bag(bag) as reader:
        for point in POINTS:
            offline = reader.read_arrays(tp.ACCEL[point], ['accel.linear.z'])[
                'accel.linear.z'][:N_OUTPUT]
            assert np.sqrt(np.mean(offline ** 2)) > 0.05
            assert relative_rms(live[point], offline) < 0.01, point

    # The recording: chainage and both fixes stored; resimulated at the recorded chainage,
    # it gives the live outputs, the re-anchor included: the jump lies between two adjacent
    # chainage samples and the resimulation restarts its model there, as the node did.
    with open_bag(recorded) as reader:
        assert reader.topics[tp.POSITION_FIX].count == 2
        stamps, x_rec = read_chainage(reader)
        assert x_rec[0] == pytest.approx(ORIGIN, abs=V * 0.06)
        outputs = read_outputs(reader)
        resim = resimulate(reader, outputs, load_params(), 1000)
    jump = np.flatnonzero(np.diff(x_rec) > 40.0)
    # Bracketed: the sample before the jump is the node's last step before it (published
    # at once), the one after it the next tick's: 10 ms quiet, 101 ms seen on a loaded
    # machine (three test workers); within a second, and the one jump between them.
    assert jump.size == 1 and stamps[jump[0] + 1] - stamps[jump[0]] < 1e9
    assert resim.chainage_origin_m == pytest.approx(ORIGIN, abs=1e-6)
    assert resim.uncovered_steps == 0 and any('re-anchored 1 time' in n for n in resim.notes)
    after = outputs.stamps_ns > stamps[jump[0]]
    assert np.count_nonzero(after) > 300 and np.count_nonzero(~after) >= N_OUTPUT
    for i, point in enumerate(POINTS):
        assert relative_rms(resim.accel[:, i], outputs.accel[:, i]) < 0.01, point
        assert relative_rms(resim.accel[after, i], outputs.accel[after, i]) < 0.01, point
