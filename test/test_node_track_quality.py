"""
The node's live track estimate over DDS (real processes): ``track_quality`` under a namespace.

telemetry_sim and the node run in ``/coach7``; the simulator publishes speed (160 km/h), the
profile and the IMUs of the nominal vehicle at 200 Hz. With 100 m sections a section is due
once the centre is its margin (~375 m at 160 km/h: the axles' reach, 5 s of carbody memory
and twice D2's longest wavelength) beyond its end, so the first reported D1 and D2 (the
sections clear of the run's start) come about 20 s into the run.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped

from node_testing import Probe
from ride_vibration import topics
from ride_vibration.ros.conversions import level_of, values_of
from ros_testing import python_module, start_process, stop_process

NS = '/coach7'
SPEED = 160 / 3.6
SECTION_M = 100.0


def test_the_node_publishes_each_section_after_the_centre_left_it(
        ros_env, ros_context, tmp_path):
    node = start_process(python_module(
        'ride_vibration.ros.node', '--ros-args', '-r', f'__ns:={NS}',
        '-p', f'track_section_m:={SECTION_M}'), ros_env, tmp_path / 'node.log')
    sim = start_process(python_module(
        'ride_vibration.ros.telemetry_sim', '--ros-args', '-r', f'__ns:={NS}',
        '-p', f'speed:={SPEED}', '-p', 'imu_rate:=200', '-p', 'seed:=5'),
        ros_env, tmp_path / 'sim.log')
    probe = Probe(ros_context)
    chainage: list[float] = []
    sections: list[tuple[float, object]] = []    # (centre's chainage then, status)

    def on_track(msg: DiagnosticArray) -> None:
        sections.extend((chainage[-1] if chainage else -math.inf, s) for s in msg.status)
    try:
        probe.node.create_subscription(PointStamped, f'{NS}/chainage',
                                       lambda msg: chainage.append(msg.point.x), 50)
        probe.node.create_subscription(DiagnosticArray, f'{NS}/track_quality', on_track, 50)

        def reported() -> bool:
            return any(level_of(s) == topics.OK for _, s in sections)
        probe.spin_until(reported, 120.0, 'a section with D1 and D2 on track_quality')
        assert node.poll() is None and sim.poll() is None
    finally:
        probe.close()
        for proc in (sim, node):
            stop_process(proc)
    name = f'{NS}/ride_vibration_node: track_quality'
    starts = []
    for seen_at, status in sections:
        values = values_of(status)
        start, end = float(values['start_m']), float(values['end_m'])
        starts.append(start)
        assert status.name == f'{name} {start:g}-{end:g} m'
        assert status.hardware_id == 'coach7/carbody'
        assert end - start == SECTION_M and seen_at >= end   # the centre had left it
        assert abs(float(values['speed_kmh']) - 160.0) < 1.0
        window = float(values['window_start_m']), float(values['window_end_m'])
        assert window[0] < end < window[1]
        if level_of(status) == topics.OK:   # clear of the run's start: a window around it
            assert window[0] <= start
        for band in ('d1', 'd2'):
            if values[f'{band}_std_mm'] == 'nan':
                assert values[f'{band}_reason'] and level_of(status) == topics.WARN, values
                continue
            std, spread = float(values[f'{band}_std_mm']), float(values[f'{band}_uncertainty_mm'])
            # An ORE-good line: D1 about 1 mm, D2 about 2 (test_track_estimate.py); a value is
            # reported only within 5 % uncertainty (MAX_UNCERTAINTY).
            assert 0.1 < std < 10.0 and 0.0 < spread <= 0.05 * std, values
    assert starts == sorted(set(starts)), starts
