"""
telemetry_sim on a run longer than its track (issue 14): it goes on, or it says it ended.

Two simulators run at once (namespaces /long and /short), each with a 200-m realisation at
50 m/s: /long (profile_extend, the default) keeps publishing a contiguous profile past it, the
values those of the extended track; /short (profile_extend false) stops at its end and warns.
"""

from __future__ import annotations

import signal

import numpy as np
from sensor_msgs.msg import PointCloud2

from node_testing import Probe
from ride_vibration.params import load_params
from ride_vibration.topics import profile_from_cloud
from ride_vibration.track.extension import ExtendedProfile
from ride_vibration.track.profile import axle_offsets
from ride_vibration.track.spectra import track_spectrum
from ros_testing import python_module, start_process, stop_process

LENGTH, SPACING, SPEED = 200.0, 0.5, 50.0


def _sim(ns: str, extend: bool, env):
    return start_process(python_module(
        'ride_vibration.ros.telemetry_sim', '--ros-args', '-r', f'__ns:=/{ns}',
        '-p', f'profile_length:={LENGTH}', '-p', f'profile_spacing:={SPACING}',
        '-p', f'speed:={SPEED}', '-p', 'segment_period:=0.2', '-p', 'profile_preload:=0.2',
        '-p', f'profile_extend:={"true" if extend else "false"}', '-p', 'seed:=9',
        '-p', 'wait_for_subscriber:=false'), env)


def test_the_track_goes_on_past_its_length_or_the_simulator_warns(ros_env, ros_context):
    sims = {'long': _sim('long', True, ros_env), 'short': _sim('short', False, ros_env)}
    probe = Probe(ros_context)
    clouds = {'long': [], 'short': []}
    for ns, got in clouds.items():
        probe.node.create_subscription(PointCloud2, f'/{ns}/track/vertical_profile',
                                       lambda m, got=got: got.append(profile_from_cloud(m)), 100)
    try:
        def far_enough() -> bool:
            assert all(p.poll() is None for p in sims.values()), 'telemetry_sim exited'
            return bool(clouds['long']) and clouds['long'][-1][0][-1] > 2.5 * LENGTH
        probe.spin_until(far_enough, 60.0, 'the long run past 2.5 track lengths (3 seams)')
    finally:
        results = {ns: stop_process(p, signal.SIGINT) for ns, p in sims.items()}
        probe.close()
    for code, _, err in results.values():
        assert code == 0, err
    x = np.concatenate([c[0] for c in clouds['long']])
    z = np.concatenate([c[1] for c in clouds['long']])
    x, first = np.unique(np.round(x, 6), return_index=True)
    assert np.allclose(np.diff(x), SPACING)  # contiguous, no end
    params = load_params()
    start = float(axle_offsets(params.a_c, params.a_b)[-1]) - 10.0  # telemetry_sim's BEHIND_M
    band = (max(0.5, 2 * SPACING), min(200.0, LENGTH))
    expected = ExtendedProfile(track_spectrum('ore-good'), LENGTH, SPACING, 9,
                               wavelength_band_m=band, start_m=start, crossfade_m=0.25 * LENGTH)
    index = np.round((x - start) / SPACING).astype(int)
    np.testing.assert_allclose(z[first], expected.eta(index[0], index[-1] + 1), atol=1e-12)
    assert 'ends' not in results['long'][2]
    short_end = max(c[0][-1] for c in clouds['short'])
    assert short_end <= start + LENGTH + 1e-6
    assert 'the track ends at' in results['short'][2]
