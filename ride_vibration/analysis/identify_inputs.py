"""
The axle inputs of ``identify``: η₁..η₄ from a bag's recorded speed and track profile.

Computed as the node computes them, so that the fit drives the model with what it saw.
"""

from __future__ import annotations

import numpy as np

from ride_vibration.analysis.session import step_chainage, step_times
from ride_vibration.analysis.session_bag import read_speed, simulated_settings
from ride_vibration.bag import BagReader
from ride_vibration.errors import RideVibrationError
from ride_vibration.live.pipeline import PipelineConfig
from ride_vibration.params import VehicleParams
from ride_vibration.track.profile import ProfileBuffer, axle_offsets
from ride_vibration.track.recorded_profile import read_profile
from ride_vibration.units import NS


def axle_input_series(reader: BagReader, params: VehicleParams, t0_ns: int, t1_ns: int,
                      model_rate: int) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """
    Return η₁..η₄ (n, 4) at the model rate over [t0, t1), the per-step coverage, and notes.

    As the node does: the model starts at the first speed message with the recorded chainage
    origin (0 if the bag does not say), the speed held between messages, the profile
    interpolated (``ProfileBuffer``), zero where it does not reach an axle.
    """
    notes = []
    speed_ns, speed = read_speed(reader)
    if speed_ns.size == 0:
        raise RideVibrationError(f'{reader.path}: no valid speed messages')
    x, z = read_profile(reader)
    settings = simulated_settings(reader)
    origin = float(settings.get('chainage_origin_m', 0.0))
    if 'chainage_origin_m' not in settings:
        notes.append('chainage origin not recorded: 0 m assumed (spectral fit: only the '
                     'stretch of track matters, not the sample alignment)')
    start = int(speed_ns[0])
    first = max(0, (t0_ns - start) * model_rate // NS)
    count = (t1_ns - start) * model_rate // NS - first
    if count <= 0:
        raise RideVibrationError(f'{reader.path}: the measurements end before the first speed')
    steps = step_times(start, int(first + count), model_rate)
    s = step_chainage(steps, speed_ns, speed, origin, model_rate)[first:]
    buffer = ProfileBuffer(max_gap_m=PipelineConfig().profile_max_gap)
    buffer.add(x, z)
    eta, covered = buffer.axle_inputs(s, axle_offsets(params.a_c, params.a_b))
    return eta, covered.all(axis=1), notes
