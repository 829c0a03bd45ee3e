"""
Batch ride comfort of a whole vertical acceleration record (the CLI, offline analysis).

The record runs through :class:`~ride_vibration.comfort.monitor.ComfortMonitor` in chunks, so
batch and streaming give identical values by construction; this module only collects every
Cc_z and N_MV,z value with its warm-up flag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ride_vibration.comfort.classes import en12299_class, sperling_class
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


#: Power that averages Wz over stretches: Wz = (2·mean square)^0.15 (spectral) or
#: 0.896·(mean segment score)^0.1 (per-component), so Wz^(1/0.15) and Wz^10 are means.
_WZ_POWER = {'spectral': 1.0 / 0.15, 'per-component': 10.0}


def comfort_report_stretches(a: np.ndarray, fs: float, stretches: list[tuple[int, int]],
                             weighting: str = 'wb-en12299', window_s: float = 5.0,
                             step_s: float = 1.0, **options: Any) -> ComfortReport:
    """
    Return the comfort of the stretches [start, stop) of ``a`` only, as one report.

    Each stretch is a record of its own (:func:`comfort_report`: its filters start from rest,
    its warm-up is flagged, its 5-min blocks start at its first sample), so nothing is
    computed across a gap. Merged: Cc_z values in time order (times from ``a``'s first
    sample), every complete N_MV,z block in order; the partial N_MV,z of the stretch with the
    most 5-s windows in its incomplete block; the weighted r.m.s. and Sperling Wz as the
    sample-weighted means of their defining mean squares (see _WZ_POWER); the EN 12299 class
    of the last complete block, else of that partial value. One stretch gives exactly
    :func:`comfort_report` of it.
    """
    if not stretches:
        raise RideVibrationError('no stretch to compute comfort over')
    return merge_reports([comfort_report(a[lo:hi], fs, weighting, window_s, step_s, **options)
                          for lo, hi in stretches], stretches,
                         options.get('sperling_rule', 'ceil'))


def merge_reports(reports: list[ComfortReport], stretches: list[tuple[int, int]],
                  sperling_rule: str = 'ceil') -> ComfortReport:
    """Merge the reports of the stretches [start, stop) (see comfort_report_stretches)."""
    if len(reports) == 1:
        return reports[0]
    fs = reports[0].fs_hz
    offsets = [lo / fs for lo, _ in stretches]
    weights = np.array([hi - lo for lo, hi in stretches], dtype=float)
    first = reports[0]
    power = _WZ_POWER[first.sperling_method]
    wz = float(np.sum(weights * np.array([r.sperling_wz for r in reports]) ** power)
               / weights.sum()) ** (1.0 / power)
    rms = math.sqrt(float(np.sum(weights * np.array([r.weighted_rms for r in reports]) ** 2)
                          / weights.sum()))
    partial = max(reports, key=lambda r: r.n_mv_z_partial_windows)
    blocks = tuple(n for r in reports for n in r.n_mv_z)
    if blocks:
        cls, source = en12299_class(blocks[-1]), 'n_mv_z'
    else:
        cls = en12299_class(partial.n_mv_z_partial)
        source = 'n_mv_z_partial' if cls else None
    return ComfortReport(
        weighting=first.weighting, fs_hz=first.fs_hz, window_s=first.window_s, step_s=first.step_s,
        duration_s=float(sum(r.duration_s for r in reports)), weighted_rms=rms,
        cc_z_t=np.concatenate([t0 + r.cc_z_t for t0, r in zip(offsets, reports)]),
        cc_z=np.concatenate([r.cc_z for r in reports]),
        cc_z_warmup=np.concatenate([r.cc_z_warmup for r in reports]),
        n_mv_z=blocks, n_mv_z_warmup=tuple(w for r in reports for w in r.n_mv_z_warmup),
        n_mv_z_block_s=first.n_mv_z_block_s,
        n_mv_z_partial=partial.n_mv_z_partial,
        n_mv_z_partial_windows=partial.n_mv_z_partial_windows,
        sperling_wz=wz, sperling_method=first.sperling_method,
        sperling_class=sperling_class(wz, sperling_rule),
        en12299_class=cls, class_source=source, warmup_s=first.warmup_s)
