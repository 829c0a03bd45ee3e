"""
The node with live IMUs from telemetry_sim (real processes over DDS): measured comfort and health.

telemetry_sim publishes speed, the track profile and the IMUs of a true vehicle whose rear
secondary damping is half the nominal one (ζ_c 0.06 instead of 0.12); the node models the
nominal vehicle. The node must publish measured comfort beside the predicted comfort on
``ride_comfort`` for the three points, and raise ``suspension_health`` on the rear (on
/diagnostics and on its own topic), not on the centre or the front. The health monitor's
times are shortened (20 s observed, 5 s hold) so that the run takes about 30 s.
"""

from __future__ import annotations

import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray

from node_testing import Probe
from ride_vibration import topics
from ride_vibration.live.suspension_health import HealthConfig
from ride_vibration.ros.conversions import level_of, values_of
from ros_testing import python_module, start_process, stop_process

SPEED = 160 / 3.6


def test_live_imus_give_measured_comfort_and_the_rear_health_alarm(
        ros_env, ros_context, tmp_path):
    node = start_process(python_module(
        'ride_vibration.ros.node', '--ros-args', '-p', 'health_min_observation:=20.0',
        '-p', 'health_window:=20.0', '-p', 'health_hold:=5.0'), ros_env, tmp_path / 'node.log')
    sim = start_process(python_module(
        'ride_vibration.ros.telemetry_sim', '--ros-args', '-p', f'speed:={SPEED}',
        '-p', 'imu_rate:=200', '-p', 'true_zeta_c_rear:=0.06', '-p', 'seed:=11'),
        ros_env, tmp_path / 'sim.log')
    probe = Probe(ros_context)
    alone: list[DiagnosticArray] = []
    try:
        probe.subscribe_outputs()
        probe.node.create_subscription(DiagnosticArray, 'suspension_health', alone.append, 10)

        def health():
            return probe.status('suspension_health')

        probe.spin_until(lambda: health() is not None and 'warming up' in health()[1], 60.0,
                         'suspension_health warming up')
        probe.spin_until(lambda: health()[0] >= topics.WARN, 100.0,
                         'the suspension_health alarm')
        # The damping estimate (a worker thread) then names the bogie.
        probe.spin_until(lambda: 'secondary damping low' in health()[1], 60.0,
                         'the effective damping estimate')
        level, message, values = health()
        assert level >= topics.WARN and 'rear secondary damping low' in message, message
        ratio = {p: float(values[f'bounce_{p}_ratio']) for p in ('center', 'front', 'rear')}
        # Raised above warn_ratio (1.3), the alarm is held down to clear_ratio (hysteresis):
        # the ratio read later, while the alarm is held, may sit just under 1.3 (1.2997
        # in one CI run); it clears only after staying under the clear ratio.
        assert ratio['rear'] > HealthConfig().clear_ratio and \
            float(values['bounce_rear_z']) >= 4.0, ratio
        # The bounce mode moves the whole carbody: the centre sees the worn damper too, the
        # front least; the pitch-bounce split of the estimate puts it on the rear bogie.
        assert ratio['rear'] > ratio['front'], ratio
        assert float(values['zeta_c_rear_eff']) < float(values['zeta_c_front_eff'])
        assert alone and alone[-1].status[0].name.endswith(': suspension_health')
        inputs = probe.status('measured inputs')
        assert inputs[0] == topics.OK and float(inputs[2]['rear_rate_hz']) == \
            pytest.approx(200, rel=0.01)
        latest = {s.name: s for s in probe.comfort[-1].status}
        for point in topics.FRAMES.values():
            measured = latest[topics.measured_comfort_status_name(point)]
            predicted = latest[topics.comfort_status_name(point)]
            m, p = float(values_of(measured)['Cc_z']), float(values_of(predicted)['Cc_z'])
            assert math.isfinite(m) and math.isfinite(p) and level_of(measured) <= topics.ERROR
        rear = float(values_of(latest[topics.measured_comfort_status_name('carbody_rear')])
                     ['Cc_z'])
        rear_predicted = float(values_of(latest[topics.comfort_status_name('carbody_rear')])
                               ['Cc_z'])
        assert rear > rear_predicted    # the worn damper makes the rear ride rougher
    finally:
        probe.close()
        for proc in (sim, node):
            stop_process(proc)
