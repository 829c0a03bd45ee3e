"""Bench of the damping optimiser's objective map (``ride-vibration optimize-damping``)."""

from __future__ import annotations

import time

import numpy as np

from ride_vibration.analysis.damping import DEFAULT_ZETA_C_RANGE, objective_map
from ride_vibration.params import reference_params


def bench_damping() -> dict:
    """Time a 14-speed × 50-ζ_c centre r.m.s. map of the reference vehicle (seconds)."""
    params = reference_params()
    speeds = np.linspace(80, 210, 14) / 3.6
    zeta_c = np.linspace(*DEFAULT_ZETA_C_RANGE, 50)
    start = time.perf_counter()
    objective_map(params, speeds, zeta_c)
    return {'damping_map_14x50_s': time.perf_counter() - start}
