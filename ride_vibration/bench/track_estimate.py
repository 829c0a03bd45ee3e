"""
Bench of ``track-estimate``: a one-hour measured session at 200 km/h (issue target ≤ 10 s).

The peer, measured on the same bag in the same run, is ``analyze`` with its files; CPU
seconds beside wall seconds, as the machines are shared. Writing the bag (an hour of
session and three IMUs at 500 Hz) is reported too, not counted.
"""

from __future__ import annotations

import pathlib
import tempfile

from ride_vibration.analysis.measured import measure
from ride_vibration.analysis.report import analyze_bag
from ride_vibration.analysis.report_files import write_outputs
from ride_vibration.analysis.session import SessionOptions, SpeedProfile, generate_session
from ride_vibration.analysis.session_bag import write_session
from ride_vibration.analysis.track_estimate import estimate_track, write_profile
from ride_vibration.bag import open_bag
from ride_vibration.bench.common import timed
from ride_vibration.live.imu_sensor import ImuOptions
from ride_vibration.params import load_params

DURATION_S = 3600.0


def bench_track_estimate() -> dict:
    """Return wall/CPU seconds of track-estimate and of analyze on one hour at 200 km/h."""
    params = load_params()
    figures: dict[str, object] = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = pathlib.Path(tmp)
        bag = root / 'hour'

        def write() -> None:
            session = generate_session(params, SessionOptions(
                duration_s=DURATION_S, speed=SpeedProfile.constant(200 / 3.6), seed=7))
            write_session(session, bag, measured=measure(session, params, ImuOptions(seed=7)))

        figures['track_estimate_bag_write_s'] = timed(write)[0]

        def estimate() -> None:
            with open_bag(bag) as reader:
                result = estimate_track(reader, params, 'nominal')
            write_profile(result, root / 'profile.csv', str(bag))
            figures['track_estimate_hour_sections'] = len(result.sections)

        wall, cpu = timed(estimate)
        figures['track_estimate_hour_s'], figures['track_estimate_hour_cpu_s'] = wall, cpu
        figures['track_estimate_target_s'] = 10.0
        wall, cpu = timed(lambda: write_outputs(analyze_bag(str(bag)), root / 'analysis'))
        figures['track_estimate_peer_analyze_hour_s'] = wall
        figures['track_estimate_peer_analyze_hour_cpu_s'] = cpu
    return figures
