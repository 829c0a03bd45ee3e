"""
The sections of a track estimate: one inverted stretch's columns, and the per-section levels.

Shared by the offline ``track-estimate`` (:mod:`ride_vibration.analysis.track_estimate`, a
bag's stretches) and the node's live estimate (:mod:`ride_vibration.live.track_quality`, a
window around each section the carbody centre has left), so both report the same numbers
from the same samples. Per stretch (:func:`invert_run`) the accelerations are low-passed (zero
phase) below the chainage grid's Nyquist rate at the stretch's lowest speed, interpolated
onto the line's chainage grid (multiples of ``spacing_m``) and inverted
(:mod:`~ride_vibration.model.track_inverse`); the estimate is then split into the EN 13848-1
bands. Ends of a stretch are left out: the axles' reach plus ``memory_s`` of carbody memory
for the profile, and the band's longest wavelength more for a band's standard deviation.

Per section (multiples of ``section_m`` in line chainage) and band (:func:`section_values`):
the standard deviation of the band-passed estimate, its mean noise variance (propagated
through the inverse) subtracted, divided by the share of the band's ORE power that was
invertible (the prior fills the left-out wavelengths in proportion). Its uncertainty (one
standard deviation) combines the scatter the noise gives a variance estimated over the
section's length (the cross term of signal and noise and the noise's own, from the noise
density propagated through the inverse and the band filter) with half the filled-in share.
Where stretches overlap (a backward re-anchor) the later one is used.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.signal

from ride_vibration.errors import RideVibrationError
from ride_vibration.limits import SECTIONS, require
from ride_vibration.model.track_inverse import (FILTER_REACH, SpatialResponse, band_pass,
                                                invert_stretch)
from ride_vibration.params import VehicleParams
from ride_vibration.track.survey import EN13848_BANDS_M
from ride_vibration.units import NS

#: A section's band is reported when this share of it is observed clear of stretch ends ...
MIN_COVERAGE = 0.9
#: ... and this share of the band's expected (ORE-shaped) power is invertible there.
MIN_OBSERVED = 0.8
#: ... and its uncertainty (one standard deviation) is within this share of the value: the
#: worst of a few tens of sections then stays within about 2.5 of them, 12 %.
MAX_UNCERTAINTY = 0.05
#: The noise density is the median IMU PSD over this share of the Nyquist band, where the
#: carbody passes almost nothing.
NOISE_BAND = (0.6, 0.9)


@dataclasses.dataclass(frozen=True)
class EstimateOptions:
    """Section length, chainage grid and window (m), lowest speed (m/s), carbody memory (s)."""

    section_m: float = 200.0
    spacing_m: float = 0.25
    window_m: float = 1024.0
    min_speed_mps: float = 8.0
    memory_s: float = 5.0

    def __post_init__(self) -> None:
        """Validate (one-line errors)."""
        if not (math.isfinite(self.section_m) and self.section_m >= 10 * self.spacing_m):
            raise RideVibrationError(f'the section length must be at least '
                                     f'{10 * self.spacing_m:g} m, got {self.section_m!r}')


@dataclasses.dataclass
class TrackInputs:
    """IMU samples on one time grid, with speed, chainage and where they cannot be used."""

    stamps_ns: np.ndarray
    accel: np.ndarray
    points: tuple[str, ...]
    rate_hz: float
    speed_mps: np.ndarray
    chainage_m: np.ndarray
    restarts: np.ndarray
    in_gap: np.ndarray
    noise_psd: np.ndarray
    chainage_source: str
    notes: list[str]


def noise_density(accel: np.ndarray, rate_hz: float) -> np.ndarray:
    """
    Return each column's white-noise density, (m/s²)²/Hz, from the top of its band.

    Welch segments keep their mean: far from 0 Hz it leaks nothing through the periodic Hann
    window (its transform is zero beyond the first bin), and removing it costs a third.
    Welch's estimate (``scipy.signal.welch``'s defaults: half-overlapping periodic Hann
    segments, their mean, one-sided density) in one transform of all the segments: scipy
    transforms one at a time, three times slower on an hour at 500 Hz.
    """
    n = min(accel.shape[0], 1 << 20)
    nper = min(1024, n)
    window = scipy.signal.get_window('hann', nper)
    columns = np.ascontiguousarray(accel[:n].T)      # a segment of a column is contiguous
    segments = np.lib.stride_tricks.sliding_window_view(columns, nper, axis=1)
    spectra = np.fft.rfft(segments[:, ::nper - nper // 2] * window, axis=-1)
    psd = np.mean(spectra.real ** 2 + spectra.imag ** 2, axis=1) / (rate_hz * window @ window)
    psd[:, 1:(nper + 1) // 2] *= 2.0      # one-sided: all but 0 Hz and the Nyquist bin
    f = np.fft.rfftfreq(nper, 1.0 / rate_hz)
    band = (f >= NOISE_BAND[0] * rate_hz / 2) & (f <= NOISE_BAND[1] * rate_hz / 2)
    return np.maximum(np.median(psd[:, band], axis=1), 1e-14)


@dataclasses.dataclass
class Stretch:
    """One inverted stretch: grid indices and what each sample contributes."""

    grid: np.ndarray
    speed: np.ndarray
    eta: np.ndarray
    profile_ok: np.ndarray
    bands: dict[str, np.ndarray]
    band_ok: dict[str, np.ndarray]
    noise_var: dict[str, np.ndarray]
    observed: dict[str, np.ndarray]
    noise_sq: dict[str, np.ndarray]
    cross: dict[str, np.ndarray]
    excluded: list
    summary: dict


def invert_run(inputs: TrackInputs, lo: int, hi: int, params: VehicleParams,
               response: SpatialResponse, opt: EstimateOptions) -> Stretch | None:
    """Invert the IMU samples [lo, hi) (None when too short for the ends it must leave)."""
    s, v = inputs.chainage_m[lo:hi], inputs.speed_mps[lo:hi]
    reach = params.a_c + params.a_b
    trim = (reach + opt.memory_s * float(v[0]), reach + opt.memory_s * float(v[-1]))
    if s[-1] - s[0] < sum(trim) + 2 * opt.spacing_m:
        return None
    cutoff = min(0.4 * inputs.rate_hz, 0.4 * float(v.min()) / opt.spacing_m)
    sos = scipy.signal.butter(8, cutoff, fs=inputs.rate_hz, output='sos')
    y = inputs.accel[lo:hi] - inputs.accel[lo:hi].mean(axis=0)
    if hi - lo > 3 * (2 * len(sos) + 1):
        y = scipy.signal.sosfiltfilt(sos, y, axis=0)
    grid = np.arange(math.ceil(s[0] / opt.spacing_m), math.floor(s[-1] / opt.spacing_m) + 1)
    x = grid * opt.spacing_m
    on_grid = np.column_stack([np.interp(x, s, y[:, j]) for j in range(y.shape[1])])
    speed = np.interp(x, s, v)
    window = 2 * int(round(opt.window_m / opt.spacing_m / 2))
    inv = invert_stretch(on_grid, speed, opt.spacing_m, inputs.noise_psd, cutoff, response,
                         window)
    from_start, to_end = x - s[0], s[-1] - x
    profile_ok = (from_start >= trim[0]) & (to_end >= trim[1])
    band_ok = {b: (from_start >= trim[0] + FILTER_REACH * hi_m)
               & (to_end >= trim[1] + FILTER_REACH * hi_m)
               for b, (_, hi_m) in EN13848_BANDS_M.items()}
    t = inputs.stamps_ns
    summary = {'start_m': float(s[0]), 'end_m': float(s[-1]),
               'start_s': float((t[lo] - t[0]) / NS), 'end_s': float((t[hi - 1] - t[0]) / NS),
               'speed_kmh': [3.6 * float(v.min()), 3.6 * float(v.max())],
               'lowpass_hz': cutoff}
    bands = band_pass(inv.eta, opt.spacing_m)
    return Stretch(grid, speed, sum(bands.values()), profile_ok, bands, band_ok,
                   inv.noise_var, inv.observed, inv.noise_sq, inv.cross, inv.excluded, summary)


def latest(grids: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Return the sorted unique grid indices of the stretches and, for each, its latest row."""
    allgrid = np.concatenate(grids)
    last = allgrid.size - 1 - np.unique(allgrid[::-1], return_index=True)[1]
    return allgrid[last], last


def section_values(stretches: list[Stretch], opt: EstimateOptions) -> list[dict]:
    """Return the per-section standard deviations (module docstring), sections in order."""
    grid, rows = latest([st.grid for st in stretches])
    first = math.floor(grid[0] * opt.spacing_m / opt.section_m)
    index = np.floor(grid * opt.spacing_m / opt.section_m).astype(np.int64) - first
    count = int(index[-1]) + 1
    require(SECTIONS, count, f'--section-m {opt.section_m:g} over '
            f'{grid[0] * opt.spacing_m:.0f}-{grid[-1] * opt.spacing_m:.0f} m')
    per_section = opt.section_m / opt.spacing_m

    def sums(values: np.ndarray, ok: np.ndarray, at: np.ndarray) -> np.ndarray:
        return np.bincount(at, values[ok], minlength=count)   # at: index[ok], taken once

    def column(name: str, band: str | None = None) -> np.ndarray:
        parts = [getattr(st, name)[band] if band else getattr(st, name) for st in stretches]
        return np.concatenate(parts)[rows]

    speed = column('speed')
    seen = np.bincount(index, minlength=count)
    mean_speed = np.bincount(index, speed, minlength=count) / np.maximum(seen, 1)
    out = [{'start_m': (first + k) * opt.section_m, 'end_m': (first + k + 1) * opt.section_m,
            'coverage': min(1.0, float(seen[k]) / per_section),
            'speed_kmh': 3.6 * float(mean_speed[k])} for k in range(count)]
    for band, (_, hi) in EN13848_BANDS_M.items():
        ok = column('band_ok', band)
        at = index[ok]
        value = column('bands', band)
        totals = {'n': np.bincount(at, minlength=count), 's1': sums(value, ok, at),
                  's2': sums(value ** 2, ok, at), 'noise': sums(column('noise_var', band), ok, at),
                  'share': sums(column('observed', band), ok, at),
                  'noise_sq': sums(column('noise_sq', band), ok, at),
                  'cross': sums(column('cross', band), ok, at)}
        key = band.lower()
        for k, sec in enumerate(out):
            std, uncertainty, reason = _band_level(
                {name: float(x[k]) for name, x in totals.items()}, int(seen[k]), hi,
                sec['speed_kmh'], opt)
            sec.update({f'{key}_std_mm': None if std is None else 1e3 * std,
                        f'{key}_uncertainty_mm': None if std is None else 1e3 * uncertainty,
                        f'{key}_reason': reason})
    return out


def _band_level(t: dict[str, float], seen: int, hi_m: float, speed_kmh: float,
                opt: EstimateOptions) -> tuple[float | None, float | None, str | None]:
    """Return one section's band std and uncertainty (m), or why not, from its sums ``t``."""
    if seen == 0:
        return None, None, 'not run over'
    n = t['n']
    covered = n / (opt.section_m / opt.spacing_m)
    if covered < MIN_COVERAGE:
        return None, None, (f'{covered:.0%} of the section observed clear of stretch ends '
                            f'(needs {MIN_COVERAGE:.0%}; the band needs {hi_m:g} m beyond the '
                            'carbody reach and memory)')
    f = t['share'] / n
    if f < MIN_OBSERVED:
        return None, None, (f'at {speed_kmh:.0f} km/h only {f:.0%} of the band\'s expected '
                            f'(ORE) power is above the IMU noise (needs {MIN_OBSERVED:.0%})')
    nv = t['noise'] / n
    raw = t['s2'] / n - (t['s1'] / n) ** 2
    var = (raw - nv) / f
    if var <= 0:
        return None, None, 'below the IMU noise (noise variance exceeds the power)'
    length = n * opt.spacing_m
    spread = math.sqrt((2.0 * var * f * t['cross'] + t['noise_sq']) / n / length) / f
    std = math.sqrt(var)
    uncertainty = math.hypot(spread / (2.0 * std), (1.0 - f) * std / 2.0)
    if uncertainty > MAX_UNCERTAINTY * std:
        return None, None, (f'{1e3 * std:.2f} ± {1e3 * uncertainty:.2f} mm: the uncertainty '
                            f'exceeds {MAX_UNCERTAINTY:.0%} (the IMU noise dominates the band '
                            'here)')
    return std, uncertainty, None
