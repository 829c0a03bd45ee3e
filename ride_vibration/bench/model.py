"""Benchmarks of the model's fast paths, with scipy's ``lsim`` as the peer in the same run."""

from __future__ import annotations

import numpy as np
import scipy.signal

from ride_vibration.bench.common import best_of
from ride_vibration.model.response import acceleration_response
from ride_vibration.model.statespace import BlockSimulator, StreamingStepper, continuous_model
from ride_vibration.params import reference_params

HOUR_S = 3600.0
MODEL_RATE_HZ = 1000.0


def bench_model(lsim_seconds: float = 60.0) -> dict[str, float | str]:
    """
    Time the block simulator on one hour at 1 kHz, lsim, the stepper and the FRF.

    ``lsim`` runs ``lsim_seconds`` of the same system and input (ZOH, the same
    discretisation) and is scaled linearly to an hour; the output says so.
    """
    params = reference_params()
    dt = 1 / MODEL_RATE_HZ
    rng = np.random.default_rng(0)
    eta = rng.standard_normal((int(HOUR_S * MODEL_RATE_HZ), 4)) * 1e-3
    simulator = BlockSimulator(params, dt)

    def block_hour() -> None:
        simulator.reset()
        simulator.run(eta)

    block_s = best_of(block_hour, 2)

    model = continuous_model(params)
    n_lsim = int(lsim_seconds * MODEL_RATE_HZ)
    t = np.arange(n_lsim) * dt
    lsim_s = best_of(lambda: scipy.signal.lsim((model.A, model.B, model.C, model.D),
                                               eta[:n_lsim], t, interp=False), 1)
    lsim_hour_s = lsim_s * HOUR_S / lsim_seconds

    stepper = StreamingStepper(params, dt)
    n_steps = 50_000
    step_s = best_of(lambda: [stepper.step(u) for u in eta[:n_steps]], 3)

    f = np.linspace(0.1, 30.0, 3000)
    frf_s = best_of(lambda: acceleration_response(params, 200 / 3.6, f), 5)
    return {
        'block_hour_s': block_s,
        'lsim_hour_s': lsim_hour_s,
        'lsim_note': f'lsim ran {lsim_seconds:g} s of the record, scaled linearly to 1 h',
        'speedup_vs_lsim': lsim_hour_s / block_s,
        'stream_step_us': step_s / n_steps * 1e6,
        'frf_3000_ms': frf_s * 1e3,
    }
