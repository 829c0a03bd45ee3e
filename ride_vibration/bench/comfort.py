"""Timings of the comfort fast paths, for ``ride-vibration bench``."""

from __future__ import annotations

import numpy as np

from ride_vibration.bench.common import best_of
from ride_vibration.comfort.monitor import ComfortMonitor
from ride_vibration.comfort.report import comfort_report


def bench_comfort(repeats: int = 3) -> dict[str, float]:
    """
    Return the comfort timings (best of ``repeats``), in seconds or microseconds.

    - comfort_hour_s: Wb weighting + Cc_z + N_MV,z + Sperling Wz (spectral form) over one hour
      at 1 kHz, batch (target ≤ 1 s);
    - comfort_hour_per_component_s: the same with the per-component Sperling form;
    - comfort_update_us: one ComfortMonitor.update of 5 samples at 200 Hz (the node's case),
      averaged over 10 minutes of data, queueing included.
    """
    fs = 1000.0
    rng = np.random.default_rng(2631)
    t = np.arange(int(3600 * fs)) / fs
    hour = 0.2 * rng.standard_normal(len(t)) + 0.3 * np.sin(2 * np.pi * 1.1 * t)
    figures = {
        'comfort_hour_s': best_of(lambda: comfort_report(hour, fs), repeats),
        'comfort_hour_per_component_s': best_of(
            lambda: comfort_report(hour, fs, sperling_method='per-component'), repeats),
    }
    node_fs, block = 200.0, 5
    stream = hour[:int(600 * node_fs)]

    def run_node() -> None:
        monitor = ComfortMonitor(node_fs)
        for start in range(0, len(stream), block):
            monitor.update(stream[start:start + block])
        monitor.snapshot()

    figures['comfort_update_us'] = best_of(run_node, repeats) / (len(stream) / block) * 1e6
    return figures
