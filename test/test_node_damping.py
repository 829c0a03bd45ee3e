"""
ζ_c changed through the parameter service takes effect at once, with no spike.

The node runs at constant speed over a synthetic profile; half-way the test sets ζ_c from
0.12 to 0.5 with the node's ``set_parameters`` service. The node reports (in /diagnostics)
the model time of the first step with the new damping. The published signal must match the
core's streaming stepper switched at that very step (state kept) — so the change took effect
at once — and no sample in the second after the change may exceed the envelope of the
steady responses (the largest |a| with ζ_c = 0.12 before the change and with ζ_c = 0.5
after it). Offline, a state reset at the switch overshoots that envelope by 50-350 % at some
point, whatever the switch time; the kept state stays within 3 %. Out-of-range and
read-only changes are refused.
"""

from __future__ import annotations

import signal

import numpy as np
from geometry_msgs.msg import TwistStamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import PointCloud2

from node_testing import Probe, accel_arrays, relative_rms
from ride_vibration.model.statespace import POINTS, BlockSimulator, StreamingStepper
from ride_vibration.params import load_params
from ride_vibration.ros.conversions import cloud_from_profile, twist_from_speed
from ride_vibration.track.profile import ProfileBuffer, axle_offsets, synthesize_profile
from ride_vibration.track.spectra import track_spectrum
from ros_testing import python_module, start_process, stop_process

SPEED = 45.0
ZETA_C_BEFORE, ZETA_C_AFTER = 0.12, 0.5
# Output samples (200 Hz) before the change is asked for, and after it took effect: however
# long the change takes on a loaded machine, the comparison spans both.
N_BEFORE, N_AFTER = 500, 600
ENVELOPE_MARGIN = 1.1


def _double(name: str, value: float) -> Parameter:
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                     double_value=value))


def _set(probe: Probe, client, parameter: Parameter):
    future = client.call_async(SetParameters.Request(parameters=[parameter]))
    probe.spin_until(future.done, 20.0, 'the set_parameters response')
    return future.result().results[0]


def test_damping_change_is_immediate_and_smooth(ros_env, ros_context):
    node = start_process(python_module('ride_vibration.ros.node', '--ros-args', '-p',
                                       f'zeta_c:={ZETA_C_BEFORE}'), ros_env)
    probe = Probe(ros_context)
    try:
        probe.subscribe_outputs()
        speed_pub = probe.node.create_publisher(TwistStamped, 'speed', 10)
        cloud_pub = probe.node.create_publisher(PointCloud2, 'track/vertical_profile', 10)
        client = probe.node.create_client(SetParameters, '/ride_vibration_node/set_parameters')
        probe.wait_matched([speed_pub, cloud_pub], timeout=40.0)
        probe.spin_until(lambda: client.wait_for_service(timeout_sec=0.0), 20.0,
                         'the set_parameters service')
        chainage, eta = synthesize_profile(track_spectrum('ore-poor'), 700.0, 0.25, seed=5,
                                           start_m=-25.0)
        probe.store_profile(cloud_pub, cloud_from_profile(0, chainage, eta), chainage.size)
        probe.node.create_timer(0.02, lambda: speed_pub.publish(
            twist_from_speed(probe.node.get_clock().now().nanoseconds, SPEED)))
        probe.spin_until(lambda: len(probe.accel['center']) >= N_BEFORE, 30.0,
                         'the steady response before the change')

        refused = _set(probe, client, _double('zeta_c', 5.0))
        assert not refused.successful  # outside the declared range 0..2
        read_only = _set(probe, client, Parameter(name='model_rate', value=ParameterValue(
            type=ParameterType.PARAMETER_INTEGER, integer_value=500)))
        assert not read_only.successful
        accepted = _set(probe, client, _double('zeta_c', ZETA_C_AFTER))
        assert accepted.successful, accepted.reason

        def changed_at():
            status = probe.status('model and clock')
            value = status[2].get('damping_changed_at_ns', 'never') if status else 'never'
            return None if value == 'never' else int(value)
        probe.spin_until(lambda: changed_at() is not None, 10.0, 'the change in /diagnostics')
        n_total = (changed_at() - probe.accel['center'][0][0]) // 5_000_000 + N_AFTER
        probe.spin_until(lambda: all(len(probe.accel[p]) >= n_total for p in POINTS), 30.0,
                         'the response after the change')
        zeta_status = probe.status('model and clock')[2]
    finally:
        code, _, err = stop_process(node, signal.SIGINT)
        probe.close()
    assert code == 0, err
    assert float(zeta_status['zeta_c']) == ZETA_C_AFTER

    params = load_params().with_damping(zeta_c=ZETA_C_BEFORE)
    t, _ = accel_arrays(probe.accel['center'])
    assert np.all(np.diff(t) == 5_000_000)
    t0 = int(t[0])
    k_change = (changed_at() - t0) // 1_000_000  # model step (1 kHz)
    assert N_BEFORE * 5 <= k_change
    n_steps = (n_total - 1) * 5 + 1
    buffer = ProfileBuffer()
    buffer.add(chainage, eta)
    axle_eta, covered = buffer.axle_inputs(SPEED * np.arange(n_steps) / 1000.0,
                                           axle_offsets(params.a_c, params.a_b))
    assert covered.all()
    stepper = StreamingStepper(params, 1e-3)
    first = stepper.step_block(axle_eta[:k_change])
    stepper.set_damping(params.zeta_b, ZETA_C_AFTER)
    switched = np.vstack([first, stepper.step_block(axle_eta[k_change:])])[::5]
    steady_before = BlockSimulator(params, 1e-3).run(axle_eta)[::5]
    steady_after = BlockSimulator(params.with_damping(zeta_c=ZETA_C_AFTER),
                                  1e-3).run(axle_eta)[::5]
    j = k_change // 5
    # The envelope: the largest steady response before (old damping) and after (new).
    envelope = np.maximum(abs(steady_before[:j]).max(axis=0), abs(steady_after[j:]).max(axis=0))
    transition = slice(j, j + 200)  # the second after the change
    for i, point in enumerate(POINTS):
        _, values = accel_arrays(probe.accel[point][:n_total])
        # At once: the node switched exactly at the reported step, state kept.
        assert relative_rms(values, switched[:, i]) < 0.01, point
        # Before the change it followed the old damping, after it the new one.
        assert relative_rms(values[:j], steady_before[:j, i]) < 0.01, point
        assert relative_rms(values[j + 400:], steady_after[j + 400:, i]) < 0.02, point
        # No spike.
        assert abs(values[transition]).max() <= ENVELOPE_MARGIN * envelope[i], point
