"""
The line's vertical longitudinal level, estimated from a coach's carbody IMUs.

From a bag's ``carbody/imu/*`` (gravity and bias removed per REP 145 by ``read_measured``),
``speed`` and ``chainage`` (re-anchors located by ``chainage_at``) the estimate runs per
**stretch**: a run of IMU samples at ≥ ``min_speed_mps`` with no IMU gap, no re-anchor and
an increasing chainage. Per stretch the accelerations are low-passed (zero phase) below the
chainage grid's Nyquist rate at the stretch's lowest speed, interpolated onto the line's
chainage grid (multiples of ``spacing_m``) and inverted (:mod:`track_inverse`); the estimate
is then split into the EN 13848-1 bands. Ends of a stretch are left out: the axles' reach
plus ``memory_s`` of carbody memory for the profile, and the band's longest wavelength more
for a band's standard deviation.

Per section (multiples of ``section_m`` in line chainage) and band: the standard deviation
of the band-passed estimate, its mean noise variance (propagated through the inverse)
subtracted, divided by the share of the band's ORE power that was invertible (the prior
fills the left-out wavelengths in proportion). Its uncertainty (one standard deviation)
combines the scatter the noise gives a variance estimated over the section's length (the
cross term of signal and noise and the noise's own, from the noise density propagated
through the inverse and the band filter) with half the filled-in share. Where stretches
overlap (a backward re-anchor) the later one is used.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import numpy as np
import scipy.signal

from ride_vibration.analysis.measured import read_measured, working_points
from ride_vibration.analysis.session_bag import covered_stretches, read_speed, simulated_settings
from ride_vibration.analysis.session_chainage import session_step_chainage
from ride_vibration.analysis.track_inverse import (BANDS, FILTER_REACH, OUTPUT_BAND_M,
                                                   SpatialResponse,
                                                   band_pass, invert_stretch, response_ratio)
from ride_vibration.bag import BagReader
from ride_vibration.errors import RideVibrationError
from ride_vibration.limits import SECTIONS, require
from ride_vibration.params import POINTS, VehicleParams
from ride_vibration.track.recorded_profile import read_profile
from ride_vibration.track.survey import EN13848_BANDS_M, write_survey_csv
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
#: The ζ_c errors whose effect on the estimate the output states.
ZETA_C_FACTORS = (0.7, 1.3)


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


def read_inputs(reader: BagReader) -> TrackInputs:
    """Read the IMUs, speed and chainage of a bag onto the IMU time grid."""
    measured = read_measured(reader)
    points = working_points(measured, reader.path, 'estimate the track from')
    ref = max(points, key=lambda p: measured.rate_hz[p])
    t0 = max(int(measured.stamps_ns[p][0]) for p in points)
    t1 = min(int(measured.stamps_ns[p][-1]) for p in points)
    stamps = measured.stamps_ns[ref]
    stamps = stamps[(stamps >= t0) & (stamps <= t1)]
    if stamps.size < 2:
        raise RideVibrationError(f'{reader.path}: the IMU topics do not overlap in time')
    accel = np.column_stack([_at_stamps(stamps, measured.stamps_ns[p], measured.accel[p], t0)
                             for p in points])
    in_gap = np.zeros(stamps.size, bool)
    for gaps in measured.gaps_ns.values():
        for before, after in gaps.tolist():
            in_gap[np.searchsorted(stamps, before, 'right'):np.searchsorted(stamps, after)] = True
    speed_ns, speed = read_speed(reader)
    if speed_ns.size == 0:
        raise RideVibrationError(f'{reader.path}: no valid speed messages')
    stepped, source = session_step_chainage(reader, stamps, speed_ns, speed,
                                            simulated_settings(reader))
    rate = measured.rate_hz[ref]
    return TrackInputs(stamps, accel, points, rate,
                       np.interp(stamps.astype(float), speed_ns.astype(float), speed),
                       stepped.chainage_m, stepped.restarts, in_gap,
                       noise_density(accel[~in_gap], rate), source, list(measured.notes))


def _at_stamps(stamps: np.ndarray, own: np.ndarray, values: np.ndarray, t0: int) -> np.ndarray:
    """Return a point's values (at its stamps ``own``) at ``stamps``, linear between them."""
    at = int(np.searchsorted(own, stamps[0]))
    if np.array_equal(own[at:at + stamps.size], stamps):
        return values[at:at + stamps.size]   # its own grid: what interpolation gives
    return np.interp((stamps - t0).astype(float), (own - t0).astype(float), values)


def noise_density(accel: np.ndarray, rate_hz: float) -> np.ndarray:
    """
    Return each column's white-noise density, (m/s²)²/Hz, from the top of its band.

    Welch segments keep their mean: far from 0 Hz it leaks nothing through the periodic Hann
    window (its transform is zero beyond the first bin), and removing it costs a third.
    """
    n = min(accel.shape[0], 1 << 20)
    nper = min(1024, n)
    f, psd = scipy.signal.welch(accel[:n], fs=rate_hz, nperseg=nper, axis=0, detrend=False)
    band = (f >= NOISE_BAND[0] * rate_hz / 2) & (f <= NOISE_BAND[1] * rate_hz / 2)
    return np.maximum(np.median(psd[band], axis=0), 1e-14)


@dataclasses.dataclass
class _Stretch:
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


def _runs(inputs: TrackInputs, min_speed: float) -> list[tuple[int, int]]:
    """Return [start, stop) index runs usable as stretches (see the module docstring)."""
    ok = (inputs.speed_mps >= min_speed) & ~inputs.in_gap
    breaks = set(inputs.restarts.tolist()) | set(
        (np.flatnonzero(np.diff(inputs.chainage_m) <= 0) + 1).tolist())
    runs = []
    for a, b in covered_stretches(ok):
        cuts = sorted({a, b, *(i for i in breaks if a < i < b)})
        runs += [(lo, hi) for lo, hi in zip(cuts[:-1], cuts[1:]) if hi - lo > 1]
    return runs


def _invert(inputs: TrackInputs, lo: int, hi: int, params: VehicleParams,
            response: SpatialResponse, opt: EstimateOptions) -> _Stretch | None:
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
    return _Stretch(grid, speed, sum(bands.values()), profile_ok, bands, band_ok,
                    inv.noise_var, inv.observed, inv.noise_sq, inv.cross, inv.excluded, summary)


def _latest(grids: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Return the sorted unique grid indices of the stretches and, for each, its latest row."""
    allgrid = np.concatenate(grids)
    last = allgrid.size - 1 - np.unique(allgrid[::-1], return_index=True)[1]
    return allgrid[last], last


@dataclasses.dataclass
class TrackEstimate:
    """What ``track-estimate`` found: sections, the profile, what it could not see, notes."""

    sections: list[dict]
    profile_m: np.ndarray
    profile_eta: np.ndarray
    band_m: tuple[float, float]
    not_invertible: list[dict]
    vehicle: dict
    noise: dict
    stretches: list[dict]
    notes: list[str]
    spacing_m: float
    recorded: tuple[np.ndarray, np.ndarray] | None = None

    def summary(self, profile_path: str | None) -> dict:
        """Return the JSON-ready result."""
        return {'sections': self.sections, 'profile': profile_path,
                'profile_band_m': list(self.band_m), 'vehicle': self.vehicle,
                'noise': self.noise, 'not_invertible': self.not_invertible,
                'stretches': self.stretches, 'notes': self.notes}


def estimate_track(reader: BagReader, params: VehicleParams, vehicle_source: str,
                   options: EstimateOptions = EstimateOptions(),
                   recorded: bool = False) -> TrackEstimate:
    """
    Estimate the longitudinal level along the chainage from a bag's IMUs (module doc).

    ``recorded`` also reads the bag's recorded profile, if it has one, for the plot (a
    PointCloud2 per segment, read message by message: seconds for an hour).
    """
    inputs = read_inputs(reader)
    response = SpatialResponse(params, inputs.points)
    stretches, short = [], []
    for lo, hi in _runs(inputs, options.min_speed_mps):
        done = _invert(inputs, lo, hi, params, response, options)
        if done is None:
            short.append(float(inputs.chainage_m[hi - 1] - inputs.chainage_m[lo]))
        else:
            stretches.append(done)
    if not stretches:
        longest = f'{max(short):.0f} m' if short else 'none'
        raise RideVibrationError(
            f'{reader.path}: no stretch of IMU data long enough to invert (at '
            f'>= {3.6 * options.min_speed_mps:.0f} km/h, without IMU gaps or re-anchors, it '
            f'must exceed the carbody reach and memory at both ends, a few hundred m; '
            f'longest: {longest})')
    notes = list(inputs.notes)
    notes.append(f'chainage: {inputs.chainage_source}'
                 + (f'; {inputs.restarts.size} re-anchor(s): data before one lie where the '
                    'chainage then said' if inputs.restarts.size else ''))
    if short:
        notes.append(f'{len(short)} stretch(es) too short to invert left out '
                     f'({sum(short):.0f} m)')
    sections = _sections(stretches, options)
    grid, rows = _latest([st.grid[st.profile_ok] for st in stretches])
    eta = np.concatenate([st.eta[st.profile_ok] for st in stretches])[rows]
    reported = {b: any(sec[f'{b.lower()}_std_mm'] is not None for sec in sections)
                for b in BANDS}
    band = (OUTPUT_BAND_M[0] if reported['D1'] else EN13848_BANDS_M['D2'][0],
            OUTPUT_BAND_M[1] if reported['D3'] else EN13848_BANDS_M['D2'][1])
    speed = float(np.median(np.concatenate([st.speed[st.profile_ok] for st in stretches])))
    vehicle = _vehicle(params, vehicle_source, response, inputs, speed, options.spacing_m,
                       notes)
    rate = inputs.rate_hz
    noise = {p: {'density_m2_s4_per_hz': float(d), 'white_rms_m_s2': math.sqrt(d * rate / 2)}
             for p, d in zip(inputs.points, inputs.noise_psd)}
    notes.append('IMU noise density from ' + ', '.join(
        f'{p} {math.sqrt(d * rate / 2):.3g} m/s² r.m.s.' for p, d in
        zip(inputs.points, inputs.noise_psd)) + f' (median PSD over {NOISE_BAND[0]:g}-'
        f'{NOISE_BAND[1]:g} of the Nyquist band, as white noise over the IMU band)')
    if len(inputs.points) < len(POINTS):
        notes.append(f'only {", ".join(inputs.points)} measured: the wavelengths where that '
                     'point sees no track (geometric filtering) are not invertible')
    not_invertible = _not_invertible(stretches)
    for item in not_invertible:
        notes.append(f'at {item["speed_kmh"]:.0f} km/h not invertible (ORE-good level × '
                     'carbody response below the IMU noise): ' + ', '.join(
                         f'{lo:.3g}-{hi:.3g} m' for lo, hi in item['wavelengths_m']))
    profile = None
    if recorded:
        try:
            profile = read_profile(reader)
        except RideVibrationError:
            pass
    return TrackEstimate(sections, grid * options.spacing_m, eta, band, not_invertible,
                         vehicle, noise, [st.summary for st in stretches], notes,
                         options.spacing_m, profile)


def _sections(stretches: list[_Stretch], opt: EstimateOptions) -> list[dict]:
    """Return the per-section standard deviations (module docstring), sections in order."""
    grid, rows = _latest([st.grid for st in stretches])
    first = math.floor(grid[0] * opt.spacing_m / opt.section_m)
    index = np.floor(grid * opt.spacing_m / opt.section_m).astype(np.int64) - first
    count = int(index[-1]) + 1
    require(SECTIONS, count, f'--section-m {opt.section_m:g} over '
            f'{grid[0] * opt.spacing_m:.0f}-{grid[-1] * opt.spacing_m:.0f} m')
    per_section = opt.section_m / opt.spacing_m

    def sums(values: np.ndarray, ok: np.ndarray) -> np.ndarray:
        return np.bincount(index[ok], values[ok], minlength=count)

    def column(name: str, band: str | None = None) -> np.ndarray:
        parts = [getattr(st, name)[band] if band else getattr(st, name) for st in stretches]
        return np.concatenate(parts)[rows]

    speed = column('speed')
    seen = np.bincount(index, minlength=count)
    mean_speed = np.bincount(index, speed, minlength=count) / np.maximum(seen, 1)
    out = [{'start_m': (first + k) * opt.section_m, 'end_m': (first + k + 1) * opt.section_m,
            'coverage': min(1.0, float(seen[k]) / per_section),
            'speed_kmh': 3.6 * float(mean_speed[k])} for k in range(count)]
    for band, (lo, hi) in EN13848_BANDS_M.items():
        ok = column('band_ok', band)
        value = column('bands', band)
        n = sums(np.ones(ok.size), ok)
        s1, s2 = sums(value, ok), sums(value ** 2, ok)
        noise, share = sums(column('noise_var', band), ok), sums(column('observed', band), ok)
        noise_sq, cross = sums(column('noise_sq', band), ok), sums(column('cross', band), ok)
        for k, sec in enumerate(out):
            key = band.lower()
            sec.update({f'{key}_std_mm': None, f'{key}_uncertainty_mm': None,
                        f'{key}_reason': None})
            if seen[k] == 0:
                sec[f'{key}_reason'] = 'not run over'
                continue
            covered = n[k] / per_section
            if covered < MIN_COVERAGE:
                sec[f'{key}_reason'] = (f'{covered:.0%} of the section observed clear of '
                                        f'stretch ends (needs {MIN_COVERAGE:.0%}; the band '
                                        f'needs {hi:g} m beyond the carbody reach and memory)')
                continue
            f = share[k] / n[k]
            if f < MIN_OBSERVED:
                sec[f'{key}_reason'] = (f'at {sec["speed_kmh"]:.0f} km/h only {f:.0%} of the '
                                        'band\'s expected (ORE) power is above the IMU noise '
                                        f'(needs {MIN_OBSERVED:.0%})')
                continue
            nv = noise[k] / n[k]
            raw = s2[k] / n[k] - (s1[k] / n[k]) ** 2
            var = (raw - nv) / f
            if var <= 0:
                sec[f'{key}_reason'] = 'below the IMU noise (noise variance exceeds the power)'
                continue
            length = n[k] * opt.spacing_m
            spread = math.sqrt((2.0 * var * f * cross[k] + noise_sq[k]) / n[k] / length) / f
            std = math.sqrt(var)
            uncertainty = math.hypot(spread / (2.0 * std), (1.0 - f) * std / 2.0)
            if uncertainty > MAX_UNCERTAINTY * std:
                sec[f'{key}_reason'] = (f'{1e3 * std:.2f} ± {1e3 * uncertainty:.2f} mm: the '
                                        f'uncertainty exceeds {MAX_UNCERTAINTY:.0%} (the IMU '
                                        'noise dominates the band here)')
                continue
            sec[f'{key}_std_mm'] = 1e3 * std
            sec[f'{key}_uncertainty_mm'] = 1e3 * uncertainty
    return out


def _vehicle(params: VehicleParams, source: str, response: SpatialResponse,
             inputs: TrackInputs, speed: float, spacing_m: float, notes: list[str]) -> dict:
    """Return the vehicle used and what a ζ_c off by ZETA_C_FACTORS does to the estimate."""
    # A uniform grid: the ratios are integrals over κ.
    kappa = np.linspace(0.5 / OUTPUT_BAND_M[1], 1.25 / OUTPUT_BAND_M[0], 4000)
    sensitivity = {}
    for factor in ZETA_C_FACTORS:
        true = params
        for bogie in (1, 2):
            true = true.with_bogie_damping(bogie, zeta_c=factor * true.bogie_zeta(bogie)[1])
        ratio = response_ratio(response, SpatialResponse(true, inputs.points), speed,
                               inputs.noise_psd, kappa, spacing_m)
        sensitivity[f'zeta_c_x{factor:g}'] = {b.lower(): r for b, r in ratio.items()}
    zb, zc = params.bogie_zeta(1)
    zb2, zc2 = params.bogie_zeta(2)
    parts = ', '.join(f'×{factor:g}: ' + ', '.join(
        f'{b} {100 * (r - 1):+.0f} %' for b, r in sensitivity[f'zeta_c_x{factor:g}'].items())
        for factor in ZETA_C_FACTORS)
    notes.append(f'vehicle {params.name} ({source}), zeta_c {zc:g}/{zc2:g}, zeta_b '
                 f'{zb:g}/{zb2:g} front/rear: if the coach\'s true zeta_c is the model\'s '
                 f'{parts} (std read against true, at {3.6 * speed:.0f} km/h); calibrate it '
                 'with identify --write-config and pass --config')
    return {'name': params.name, 'source': source, 'zeta_c': [zc, zc2], 'zeta_b': [zb, zb2],
            'speed_kmh': 3.6 * speed, 'bias_if_true_zeta_c': sensitivity}


def _not_invertible(stretches: list[_Stretch]) -> list[dict]:
    """Return the left-out wavelength intervals per speed (10 km/h classes), merged."""
    by_speed: dict[float, list[tuple[float, float]]] = {}
    for st in stretches:
        for v, intervals in st.excluded:
            by_speed.setdefault(10.0 * round(0.36 * v), []).extend(intervals)
    out = []
    for kmh in sorted(by_speed):
        merged: list[list[float]] = []
        for lo, hi in sorted(by_speed[kmh]):
            if merged and lo <= merged[-1][1] * 1.05:
                merged[-1][1] = max(merged[-1][1], hi)
            else:
                merged.append([lo, hi])
        if merged:
            out.append({'speed_kmh': kmh, 'wavelengths_m': merged})
    return out


def write_profile(result: TrackEstimate, path: str | pathlib.Path, bag: str) -> None:
    """Write the estimated profile as a survey CSV (``track.survey`` reads it back)."""
    lo, hi = result.band_m
    write_survey_csv(path, result.profile_m, result.profile_eta, [
        f'Vertical longitudinal level estimated by ride-vibration track-estimate from the '
        f'carbody IMUs of {bag}',
        f'(the inverse of the vehicle model {result.vehicle["name"]}; under the carbody centre '
        f'at each chainage; not a recording car\'s measurement)',
        f'Holds the wavelengths {lo:g}-{hi:g} m (EN 13848-1 '
        f'{"D1+" if lo < 25 else ""}D2{"+D3" if hi > 70 else ""}) where invertible; gaps: '
        'not estimated',
    ], (lo, hi))
