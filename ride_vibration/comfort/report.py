"""
Batch ride comfort of a whole vertical acceleration record (the CLI, offline analysis).

The record runs through :class:`~ride_vibration.comfort.monitor.ComfortMonitor` in chunks, so
batch and streaming give identical values by construction; this module only collects every
Cc_z and N_MV,z value with its warm-up flag.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ride_vibration.comfort.classes import en12299_class
from ride_vibration.comfort.monitor import ComfortMonitor
from ride_vibration.errors import RideVibrationError

_CHUNK = 1 << 18  # samples per monitor call: bounded temporaries for long records


@dataclass(frozen=True, eq=False)
class ComfortReport:
    """
    Comfort indices of one record; times in s from its first sample, accelerations m/s².

    ``en12299_class`` is the class of the last complete block's N_MV,z (or of the partial
    value when no block is complete; ``class_source`` says which); every block's class is in
    :meth:`to_dict`.
    """

    weighting: str
    fs_hz: float
    window_s: float
    step_s: float
    duration_s: float
    weighted_rms: float
    cc_z_t: np.ndarray
    cc_z: np.ndarray
    cc_z_warmup: np.ndarray
    n_mv_z: tuple[float, ...]
    n_mv_z_warmup: tuple[bool, ...]
    n_mv_z_block_s: float
    n_mv_z_partial: float | None
    n_mv_z_partial_windows: int
    sperling_wz: float
    sperling_method: str
    sperling_class: str | None
    en12299_class: str | None
    class_source: str | None
    warmup_s: float

    def to_dict(self, t0: float = 0.0) -> dict[str, Any]:
        """Return the report as the ``comfort`` command's JSON object (times offset by t0)."""
        return {
            'weighting': self.weighting,
            'fs_hz': self.fs_hz,
            'duration_s': self.duration_s,
            'weighted_rms': self.weighted_rms,
            'cc_z': {'t': (t0 + self.cc_z_t).tolist(), 'value': self.cc_z.tolist(),
                     'warmup': self.cc_z_warmup.tolist(),
                     'window_s': self.window_s, 'step_s': self.step_s},
            'n_mv_z': list(self.n_mv_z),
            'n_mv_z_classes': [en12299_class(n) for n in self.n_mv_z],
            'n_mv_z_warmup': list(self.n_mv_z_warmup),
            'n_mv_z_block_s': self.n_mv_z_block_s,
            'n_mv_z_partial': self.n_mv_z_partial,
            'n_mv_z_partial_windows': self.n_mv_z_partial_windows,
            'sperling_wz': self.sperling_wz,
            'sperling_method': self.sperling_method,
            'sperling_class': self.sperling_class,
            'class': self.en12299_class,
            'class_source': self.class_source,
            'warmup_s': self.warmup_s,
        }


def comfort_report(a: np.ndarray, fs: float, weighting: str = 'wb-en12299',
                   window_s: float = 5.0, step_s: float = 1.0, **options: Any) -> ComfortReport:
    """
    Return the comfort indices of the record ``a`` (m/s², sampled at ``fs`` Hz).

    ``options`` go to :class:`ComfortMonitor` (sperling_method, sperling_segment_s,
    warmup_tolerance, sperling_rule). A record shorter than one Cc_z window is an error.
    """
    a = np.asarray(a, dtype=float)
    if a.ndim != 1:
        raise RideVibrationError(f'expected a 1-D acceleration record, got shape {a.shape}')
    monitor = ComfortMonitor(fs, weighting, window_s, step_s, **options)
    if len(a) < round(monitor.window_s * monitor.fs):
        raise RideVibrationError(f'record of {len(a) / monitor.fs:g} s is shorter than one '
                                 f'Cc_z window ({monitor.window_s:g} s)')
    if not np.all(np.isfinite(a)):
        bad = int(np.flatnonzero(~np.isfinite(a))[0])
        raise RideVibrationError(f'acceleration sample {bad} is not finite ({a[bad]})')
    times, values, blocks = [], [], []
    for start in range(0, len(a), _CHUNK):
        update = monitor.process(a[start:start + _CHUNK])
        times.append(update.cc_z_t)
        values.append(update.cc_z)
        blocks.extend(update.n_mv_z)
    snap = monitor.snapshot()
    cc_t = np.concatenate(times)
    block_s = monitor.nmv_block_s()
    return ComfortReport(
        weighting=weighting, fs_hz=monitor.fs, window_s=monitor.window_s, step_s=monitor.step_s,
        duration_s=snap.duration_s, weighted_rms=snap.weighted_rms,
        cc_z_t=cc_t, cc_z=np.concatenate(values),
        cc_z_warmup=cc_t - monitor.window_s < monitor.warmup_s,
        n_mv_z=tuple(blocks),
        n_mv_z_warmup=tuple(bool(i * block_s < monitor.warmup_s) for i in range(len(blocks))),
        n_mv_z_block_s=block_s,
        n_mv_z_partial=snap.n_mv_z_partial, n_mv_z_partial_windows=snap.n_mv_z_partial_windows,
        sperling_wz=snap.sperling_wz, sperling_method=snap.sperling_method,
        sperling_class=snap.sperling_class, en12299_class=snap.en12299_class,
        class_source=snap.class_source, warmup_s=monitor.warmup_s)
