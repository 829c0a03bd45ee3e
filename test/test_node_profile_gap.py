"""
A live run over a 30-s profile gap (issue 14): ride_comfort is not OK during it and after it.

It stays not OK for one comfort window after the gap, and the node names every sample it
predicted without profile.

Real processes over DDS: the node runs on ``use_sim_time`` and the test publishes /clock at
up to four times real time (40 ms of sim time per 10-ms tick), the speed (50 m/s) and the profile:
one cloud of 3.5 km with a 1500-m hole, i.e. 30 s at 50 m/s plus the axle spread.
"""

from __future__ import annotations

import signal

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, TwistStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2

from node_testing import Probe
from ride_vibration.params import load_params
from ride_vibration.ros.conversions import (cloud_from_profile, level_of, ns_to_stamp,
                                            stamp_to_ns, twist_from_speed, values_of)
from ride_vibration.topics import OK, STALE
from ride_vibration.track.profile import axle_offsets, synthesize_profile
from ride_vibration.track.spectra import track_spectrum
from ros_testing import python_module, start_process, stop_process

NS = 1_000_000_000
SPEED = 50.0
HOLE = (700.0, 2200.0)
WINDOW_S = 5.0


@pytest.mark.slow  # ~25 s: 45 s of sim time on a node that must keep up
def test_ride_comfort_is_not_ok_over_a_30_s_gap_and_one_window_after(ros_env, ros_context):
    node = start_process(python_module(
        'ride_vibration.ros.node', '--ros-args', '-p', 'use_sim_time:=true',
        '-p', 'comfort_period:=0.1', '-p', f'comfort_window:={WINDOW_S}',
        # longer than the whole run (45 s of sim time): however long a busy machine holds
        # the node back (4 s of sim time a second), it computes every step, never restarts
        '-p', 'max_catchup:=60.0'), ros_env)
    probe = Probe(ros_context)
    comfort, uncovered = [], []
    try:
        n = probe.node  # no carbody/accel/* subscriptions: this reader must keep up
        n.create_subscription(DiagnosticArray, '/diagnostics', probe._on_diag, 50)
        n.create_subscription(DiagnosticArray, 'ride_comfort', comfort.append, 200)
        n.create_subscription(PointStamped, 'carbody/accel/uncovered',
                              lambda m: uncovered.append(stamp_to_ns(m.header.stamp)), 20000)
        stepped = []  # the node's chainage: (its last step's time, ns; centre chainage, m)
        n.create_subscription(PointStamped, 'chainage', lambda m: stepped.append(
            (stamp_to_ns(m.header.stamp), m.point.x)), 50)
        clock = n.create_publisher(Clock, '/clock', 10)
        speed = n.create_publisher(TwistStamped, 'speed', 50)
        cloud_pub = n.create_publisher(PointCloud2, 'track/vertical_profile', 10)
        probe.wait_matched([clock, speed, cloud_pub], 40.0)
        x, z = synthesize_profile(track_spectrum('ore-good'), 3500.0, 0.25, 4, start_m=-40.0)
        keep = (x < HOLE[0]) | (x > HOLE[1])
        sim = [100 * NS]
        clock.publish(Clock(clock=ns_to_stamp(sim[0])))
        probe.store_profile(cloud_pub, cloud_from_profile(sim[0], x[keep], z[keep]),
                            int(keep.sum()))
        ticks = [0]

        def tick() -> None:
            sim[0] += 4 * NS // 100
            clock.publish(Clock(clock=ns_to_stamp(sim[0])))
            ticks[0] += 1
            if ticks[0] % 3 == 0:
                speed.publish(twist_from_speed(sim[0], SPEED))
        n.create_timer(0.01, tick)
        end = 100 * NS + int((HOLE[1] / SPEED + 15.0) * NS)
        # Until the node's model time (the stamps of its chainage, its last step's time) is
        # past the gap and a window after it, not only the clock: a starved node computes
        # its steps late, and was stopped before its last uncovered ones.
        probe.spin_until(lambda: sim[0] > end and stepped and stepped[-1][0] > end - 5 * NS,
                         90.0, 'the model past the gap')
        assert node.poll() is None
        assert probe.status('model and clock')[2]['clock_jumps_forward'] == '0'  # no restart
        steps_uncovered = int(probe.status('track profile input')[2]['steps_uncovered'])
    finally:
        code, _, err = stop_process(node, signal.SIGINT)
        probe.close()
    assert code == 0, err

    levels = []
    for msg in comfort:
        for status in msg.status:
            if status.hardware_id == 'carbody_center':
                levels.append((stamp_to_ns(msg.header.stamp), level_of(status),
                               status.message, values_of(status)))
    # The train is over the hole from the leading axle's entry to the rear axle's exit: when,
    # read off the node's own chainage against its step times (linear: constant speed).
    offsets = axle_offsets(load_params().a_c, load_params().a_b)
    t_ns, x = np.array([t for t, _ in stepped], float), np.array([c for _, c in stepped])
    enter, leave = HOLE[0] - offsets[0], HOLE[1] - offsets[-1]
    first, last = (int(np.interp(c, x, t_ns)) for c in (enter, leave))
    gap_s = (HOLE[1] - HOLE[0] + offsets[0] - offsets[-1]) / SPEED
    # The node counted every step of it (1000 Hz model) as uncovered.
    assert steps_uncovered / 1000.0 == pytest.approx(gap_s, abs=0.1)
    # And named each output sample it published there: each one inside the gap, none twice
    # or out of the 5-ms grid. How many reach this reader is the middleware's: a burst of a
    # starved node at 4x sim time can outrun its publisher's 500-sample history (printed).
    assert uncovered, 'no sample named as predicted without profile'
    named = np.sort(uncovered)
    assert first - 20_000_000 <= named[0] and named[-1] <= last + 20_000_000
    assert np.all(np.diff(named) % (NS // 200) == 0) and np.all(np.diff(named) > 0)
    print(f'uncovered: {named.size} of {round(gap_s * 200)} output samples named arrived')
    t0 = next(t for t, _, m, _ in levels if 'no carbody acceleration' not in m)  # started
    during = [lv for t, lv, _, _ in levels if first < t <= last + WINDOW_S * NS]
    before = [lv for t, lv, _, _ in levels if t0 + 6 * NS < t < first]
    after = [lv for t, lv, _, _ in levels if t > last + (WINDOW_S + 0.5) * NS]
    assert len(during) > 30 and OK not in during  # a status every 0.1 s steady time
    assert before and set(before) == {OK} and after and set(after) == {OK}
    mostly = [lv for t, lv, _, _ in levels if first + WINDOW_S * NS < t <= last]
    assert mostly and set(mostly) == {STALE}
    stale = next(m for t, lv, m, v in levels if lv == STALE and t > first + WINDOW_S * NS)
    assert 'without track profile' in stale and 'withheld' in stale
    values = next(v for t, lv, m, v in levels if lv == STALE and t > first + WINDOW_S * NS)
    assert float(values['covered_fraction']) == 0.0 and values['Cc_z'] == 'nan'
