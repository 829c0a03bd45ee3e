"""
The live node, over DDS, publishes what the core's block simulator predicts.

The test process publishes a synthetic profile (one PointCloud2) and a constant speed; the
node runs as its own process. Its output stamps must be the model-time grid at the output
rate with nothing dropped or duplicated, and each point's signal must match the block
simulator fed the axle inputs of the same profile at chainage origin + V·(t − t0).
"""

from __future__ import annotations

import signal

import numpy as np
from geometry_msgs.msg import TwistStamped
from sensor_msgs.msg import PointCloud2

from node_testing import Probe, accel_arrays, relative_rms
from ride_vibration.model.statespace import POINTS, BlockSimulator
from ride_vibration.params import load_params
from ride_vibration.ros.conversions import cloud_from_profile, twist_from_speed
from ride_vibration.track.profile import ProfileBuffer, axle_offsets, synthesize_profile
from ride_vibration.track.spectra import track_spectrum
from ros_testing import python_module, start_process, stop_process

SPEED = 45.0
ORIGIN = 250.0
MODEL_RATE, OUTPUT_RATE = 1000, 200
N_OUTPUT = 800  # 4 s at 200 Hz


def test_node_output_matches_block_simulator(ros_env, ros_context):
    node = start_process(python_module(
        'ride_vibration.ros.node', '--ros-args', '-p', f'chainage_origin:={ORIGIN}',
        '-p', f'model_rate:={MODEL_RATE}', '-p', f'output_rate:={OUTPUT_RATE}'), ros_env)
    probe = Probe(ros_context)
    try:
        probe.subscribe_outputs()
        speed_pub = probe.node.create_publisher(TwistStamped, 'speed', 10)
        cloud_pub = probe.node.create_publisher(PointCloud2, 'track/vertical_profile', 10)
        probe.wait_matched([speed_pub, cloud_pub], timeout=40.0)
        chainage, eta = synthesize_profile(track_spectrum('ore-poor'), 600.0, 0.25, seed=11,
                                           start_m=ORIGIN - 25.0)
        stamp = probe.node.get_clock().now().nanoseconds
        probe.store_profile(cloud_pub, cloud_from_profile(stamp, chainage, eta), chainage.size)

        def send_speed() -> None:
            now = probe.node.get_clock().now().nanoseconds
            speed_pub.publish(twist_from_speed(now, SPEED))
        probe.node.create_timer(0.02, send_speed)
        probe.spin_until(lambda: all(len(probe.accel[p]) >= N_OUTPUT for p in POINTS), 30.0,
                         f'{N_OUTPUT} output samples per point')
    finally:
        code, _, err = stop_process(node, signal.SIGINT)
        probe.close()
    assert code == 0, err
    assert 'Traceback' not in err

    step_ns = 1_000_000_000 // OUTPUT_RATE
    stamps = {}
    for point in POINTS:
        t, _ = accel_arrays(probe.accel[point])
        diffs = np.diff(t)
        assert np.all(diffs == step_ns), (point, np.unique(diffs))  # no drop, no duplicate
        stamps[point] = t
    n = min(len(t) for t in stamps.values())
    t0 = stamps['center'][0]
    for point in POINTS:
        assert stamps[point][0] == t0  # one model, one time grid for the three points

    # Reference: the block simulator fed the axle inputs at s_k = origin + V k / model_rate.
    params = load_params()
    decimation = MODEL_RATE // OUTPUT_RATE
    k = np.arange((n - 1) * decimation + 1)
    buffer = ProfileBuffer(max_gap_m=1.0)
    buffer.add(chainage, eta)
    axle_eta, covered = buffer.axle_inputs(ORIGIN + SPEED * k / MODEL_RATE,
                                           axle_offsets(params.a_c, params.a_b))
    assert covered.all()
    reference = BlockSimulator(params, 1.0 / MODEL_RATE).run(axle_eta)[::decimation]
    for i, point in enumerate(POINTS):
        _, values = accel_arrays(probe.accel[point][:n])
        assert np.sqrt(np.mean(reference[:, i] ** 2)) > 0.01  # a real signal, m/s²
        assert relative_rms(values, reference[:, i]) < 0.01, point
