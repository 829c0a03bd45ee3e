"""
Re-run the model on a recorded session's inputs: the damping what-if of ``analyze``.

Speed → chainage and the recorded profile → axle inputs exactly as the node does
(:func:`ride_vibration.analysis.session.run_model`), on the node's step grid anchored at the
first recorded output sample (the node's t0), from rest. Where the bag holds the node's
``chainage`` the steps take it (position-fix corrections included, and the model restarts
from rest where it was re-anchored, as the node's did); otherwise the chainage
is dead-reckoned from the recorded origin (``simulate``'s settings) or 0, as the notes say.
For a bag written by ``simulate``
this reproduces the recorded outputs to rounding; for a live recording it is as close as the
node's tick timing allows (the node takes a new speed at its next tick, here at its stamp).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ride_vibration.analysis.session import run_model, step_chainage, step_times
from ride_vibration.analysis.session_bag import RecordedOutputs, read_speed, simulated_settings
from ride_vibration.analysis.session_chainage import chainage_at, read_chainage
from ride_vibration.bag import BagReader
from ride_vibration.errors import RideVibrationError
from ride_vibration.live.pipeline import PipelineConfig
from ride_vibration.params import VehicleParams
from ride_vibration.track.profile import ProfileBuffer
from ride_vibration.track.recorded_profile import read_profile
from ride_vibration.units import NS

DEFAULT_MODEL_RATE = 1000


@dataclasses.dataclass
class Resimulation:
    """Re-simulated accelerations on the recorded stamps, with what it assumed."""

    accel: np.ndarray
    zeta_b: float
    zeta_c: float
    model_rate_hz: int
    chainage_origin_m: float
    uncovered_steps: int
    notes: list[str]


def resimulate(reader: BagReader, outputs: RecordedOutputs, params: VehicleParams,
               model_rate: int | None = None) -> Resimulation:
    """Return the model's accelerations for the recorded inputs with ``params``' damping."""
    notes = []
    described = simulated_settings(reader)
    if model_rate is None:
        model_rate = DEFAULT_MODEL_RATE
        notes.append(f'model rate not recorded: {model_rate} Hz assumed')
    output_rate = int(round(outputs.rate_hz))
    if abs(outputs.rate_hz - output_rate) > 1e-6 * output_rate or model_rate % output_rate:
        raise RideVibrationError(f'--resimulate: output rate {outputs.rate_hz:g} Hz does not '
                                 f'divide the model rate {model_rate} Hz')
    origin = float(described.get('chainage_origin_m', 0.0))
    recorded = read_chainage(reader)
    if recorded is None and 'chainage_origin_m' not in described:
        notes.append('chainage not recorded: origin 0 m assumed (the node\'s default)')
    config = PipelineConfig(model_rate=model_rate, output_rate=output_rate)
    speed_ns, speed = read_speed(reader)
    x, z = read_profile(reader)
    buffer = ProfileBuffer(max_gap_m=config.profile_max_gap)
    buffer.add(x, z)
    t0, last = int(outputs.stamps_ns[0]), int(outputs.stamps_ns[-1])
    steps_ns = step_times(t0, (last - t0) * model_rate // NS + config.decimation, model_rate)
    s = step_chainage(steps_ns, speed_ns, speed, origin, model_rate)
    restarts = np.zeros(0, dtype=np.int64)
    if recorded is not None:
        stepped = chainage_at(steps_ns, s, recorded)
        s, restarts, origin = stepped.chainage_m, stepped.restarts, float(stepped.chainage_m[0])
    if restarts.size:
        at = ', '.join(f'{(steps_ns[i] - t0) / NS:.3f}' for i in restarts[:5])
        notes.append(f'the recorded chainage was re-anchored {restarts.size} time(s) (at '
                     f'{at}{", ..." if restarts.size > 5 else ""} s from the start): the model '
                     'restarts from rest there, as the node did')
    run = run_model(params, config, steps_ns, s, buffer, restarts)
    index = np.clip(np.searchsorted(run.stamps_ns, outputs.stamps_ns), 0, run.stamps_ns.size - 1)
    off_grid = int(np.count_nonzero(run.stamps_ns[index] != outputs.stamps_ns))
    if off_grid:
        notes.append(f'{off_grid} recorded stamps are off the model grid: the next model '
                     'output used')
    if run.uncovered_steps:
        notes.append(f'{run.uncovered_steps} model steps had no recorded profile under an axle '
                     '(zero excitation there, as the node)')
    return Resimulation(run.accel[index], params.zeta_b, params.zeta_c, model_rate, origin,
                        run.uncovered_steps, notes)
