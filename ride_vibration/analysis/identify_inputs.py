"""
The axle inputs of ``identify``: η₁..η₄ from a bag's recorded speed and track profile.

Computed as the node computes them, so that the fit drives the model with what it saw.
"""

from __future__ import annotations

import dataclasses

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


@dataclasses.dataclass(frozen=True)
class RecordedInputs:
    """
    What the node was given: the speed messages and the track profile, as recorded.

    ``chainage_origin_m`` is the node's chainage at the first speed, None where the bag does
    not say (a bag not written by ``simulate``).
    """

    speed_ns: np.ndarray
    speed_mps: np.ndarray
    profile_x: np.ndarray
    profile_z: np.ndarray
    chainage_origin_m: float | None


def read_inputs(reader: BagReader) -> RecordedInputs:
    """Return a bag's recorded inputs (valid speeds by stamp, every profile sample)."""
    speed_ns, speed = read_speed(reader)
    if speed_ns.size == 0:
        raise RideVibrationError(f'{reader.path}: no valid speed messages')
    x, z = read_profile(reader)
    origin = simulated_settings(reader).get('chainage_origin_m')
    return RecordedInputs(speed_ns, speed, x, z, None if origin is None else float(origin))


def axle_input_series(inputs: RecordedInputs, params: VehicleParams, t0_ns: int, t1_ns: int,
                      model_rate: int, source: object) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """
    Return η₁..η₄ (n, 4) at the model rate over [t0, t1), the per-step coverage, and notes.

    As the node does: the model starts at the first speed message with the recorded chainage
    origin (0 if the bag does not say), the speed held between messages, the profile
    interpolated (``ProfileBuffer``), zero where it does not reach an axle. ``source`` names
    the recording in messages.
    """
    notes = []
    origin = inputs.chainage_origin_m
    if origin is None:
        origin = 0.0
        notes.append('chainage origin not recorded: 0 m assumed (spectral fit: only the '
                     'stretch of track matters, not the sample alignment)')
    start = int(inputs.speed_ns[0])
    first = max(0, (t0_ns - start) * model_rate // NS)
    count = (t1_ns - start) * model_rate // NS - first
    if count <= 0:
        raise RideVibrationError(f'{source}: the measurements end before the first speed')
    steps = step_times(start, int(first + count), model_rate)
    s = step_chainage(steps, inputs.speed_ns, inputs.speed_mps, origin, model_rate)[first:]
    buffer = ProfileBuffer(max_gap_m=PipelineConfig().profile_max_gap)
    buffer.add(inputs.profile_x, inputs.profile_z)
    eta, covered = buffer.axle_inputs(s, axle_offsets(params.a_c, params.a_b))
    return eta, covered.all(axis=1), notes
