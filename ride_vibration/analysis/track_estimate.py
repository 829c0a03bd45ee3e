"""
The line's vertical longitudinal level, estimated from a coach's carbody IMUs.

From a bag's ``carbody/imu/*`` (gravity and bias removed per REP 145 by ``read_measured``),
``speed`` and ``chainage`` (re-anchors located by ``chainage_at``) the estimate runs per
**stretch**: a run of IMU samples at ≥ ``min_speed_mps`` with no IMU gap, no re-anchor and
an increasing chainage, inverted and cut into sections by
:mod:`ride_vibration.model.track_sections` (the functions the node's live estimate runs too).
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import numpy as np

from ride_vibration.analysis.measured import imu_requests, read_measured, working_points
from ride_vibration.analysis.session_bag import (covered_stretches, read_speed,
                                                 simulated_settings, speed_request)
from ride_vibration.analysis.session_chainage import chainage_request, session_step_chainage
from ride_vibration.bag import BagReader
from ride_vibration.errors import RideVibrationError
from ride_vibration.model.track_inverse import (BANDS, OUTPUT_BAND_M, SpatialResponse,
                                                response_ratio)
from ride_vibration.model.track_sections import (NOISE_BAND, EstimateOptions, Stretch,
                                                 TrackInputs, invert_run, latest,
                                                 noise_density, section_values)
from ride_vibration.params import POINTS, VehicleParams
from ride_vibration.track.recorded_profile import read_profile
from ride_vibration.track.survey import EN13848_BANDS_M, write_survey_csv

#: The ζ_c errors whose effect on the estimate the output states.
ZETA_C_FACTORS = (0.7, 1.3)


def read_inputs(reader: BagReader) -> TrackInputs:
    """Read the IMUs, speed and chainage of a bag onto the IMU time grid."""
    # One pass over the chunks for the five topics: each is read, decompressed and decoded
    # once, not once per reading function.
    with reader.one_pass({**imu_requests(reader), **speed_request(reader),
                          **chainage_request(reader)}):
        return _on_imu_grid(reader)


def _on_imu_grid(reader: BagReader) -> TrackInputs:
    """Return the IMUs, speed and chainage of a bag on the IMU time grid (reading them)."""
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
    stretches, short = _invert_runs(reader, inputs, params, response, options)
    notes = list(inputs.notes)
    notes.append(f'chainage: {inputs.chainage_source}'
                 + (f'; {inputs.restarts.size} re-anchor(s): data before one lie where the '
                    'chainage then said' if inputs.restarts.size else ''))
    if short:
        notes.append(f'{len(short)} stretch(es) too short to invert left out '
                     f'({sum(short):.0f} m)')
    sections = section_values(stretches, options)
    grid, rows = latest([st.grid[st.profile_ok] for st in stretches])
    eta = np.concatenate([st.eta[st.profile_ok] for st in stretches])[rows]
    reported = {b: any(sec[f'{b.lower()}_std_mm'] is not None for sec in sections)
                for b in BANDS}
    band = (OUTPUT_BAND_M[0] if reported['D1'] else EN13848_BANDS_M['D2'][0],
            OUTPUT_BAND_M[1] if reported['D3'] else EN13848_BANDS_M['D2'][1])
    speed = float(np.median(np.concatenate([st.speed[st.profile_ok] for st in stretches])))
    vehicle = _vehicle(params, vehicle_source, response, inputs, speed, options.spacing_m,
                       notes)
    noise = _noise(inputs, notes)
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


def _invert_runs(reader: BagReader, inputs: TrackInputs, params: VehicleParams,
                 response: SpatialResponse, options: EstimateOptions
                 ) -> tuple[list[Stretch], list[float]]:
    """Invert every run of usable IMU data; return the stretches and the short runs' lengths."""
    stretches, short = [], []
    for lo, hi in _runs(inputs, options.min_speed_mps):
        done = invert_run(inputs, lo, hi, params, response, options)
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
    return stretches, short


def _noise(inputs: TrackInputs, notes: list[str]) -> dict[str, dict[str, float]]:
    """Return each IMU's noise density and white r.m.s.; say them (and a missing point)."""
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
    return noise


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


def _not_invertible(stretches: list[Stretch]) -> list[dict]:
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
