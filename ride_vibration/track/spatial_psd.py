"""
The spatial PSD of a surveyed line, its best-fitting ORE A and FRA class, and its band.

Conventions (both stated in every output): the Welch estimate is **one-sided** in cycles,
S_f(F) in m²/(cycle/m) at F = 1/λ cycle/m, ∫S_f dF = var(η); the ORE/FRA convention of the
paper (eq 38) is per radian, S(Ω) = S_f(Ω/2π)/(2π) in m²/(rad/m) at Ω = 2π/λ rad/m, with
∫S dΩ the same variance.

Method: the survey is cut at every spacing wider than ``max_gap_m`` (a gap is excluded, never
bridged), each gap-free run is resampled linearly onto a uniform grid (the survey's median
spacing), and Welch (Hann, 50 % overlap, linear trend removed per segment) runs over every
segment that lies wholly inside a run; the runs' estimates are averaged weighted by their
segment counts.

Fits: with Ω_c and Ω_r fixed by the family (eq 38: 0.8246 and 0.0206 rad/m; FRA: 0.8245 and
0), A is the mean of S_measured/S_family(A = 1) over the fit band (unbiased: each Welch bin is
an unbiased estimate); the FRA class is the one whose A is nearest in log.

Band: many surveys deliver EN 13848-1 D1 (3-25 m), which lacks the long wavelengths that
excite carbody bounce and pitch (f = V/λ: at 200 km/h 1 Hz is 55.6 m). The band is declared
by the file (``# wavelength_band_m``) or detected: the power of each third octave of wavelength
against the ORE fit over 4-16 m (inside every survey band); an edge is where it falls below
−10 dB (a real track deviates from the ORE shape by a few dB; a D1 filter removes 20 dB and
more beyond 50 m). :func:`band_note` says what such a survey cannot predict.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.signal

from ride_vibration.errors import RideVibrationError
from ride_vibration.limits import SURVEY_GRID_SAMPLES, require
from ride_vibration.track.spectra import TRACK_NAMES, TrackSpectrum, track_spectrum
from ride_vibration.track.survey import EN13848_BANDS_M, Survey

#: Default Welch segment length, m: resolves wavelengths up to ~250 m with a few bins.
SEGMENT_M = 1024.0
#: Wavelengths (m) of the fits, clipped to the survey's band and to what the grid resolves.
FIT_BAND_M = (2.0, 100.0)
#: Octave of wavelengths (m) whose level anchors the band detection.
REFERENCE_BAND_M = (4.0, 16.0)
#: Drop of an octave's power against the ORE fit (dB) that marks it as outside the band.
BAND_EDGE_DB = -10.0
#: A survey without wavelengths beyond this (m) misses the bounce and pitch excitation.
LONG_WAVELENGTH_NEEDED_M = 70.0
_THIRD = 2.0 ** (1.0 / 3.0)
ORE_GOOD, ORE_POOR = track_spectrum('ore-good'), track_spectrum('ore-poor')
FRA_NAMES = tuple(name for name in TRACK_NAMES if name.startswith('fra-'))


@dataclasses.dataclass(frozen=True)
class SpatialPSD:
    """One-sided Welch PSD of η: F (cycle/m) and S_f (m²/(cycle/m)), with its settings."""

    F_cpm: np.ndarray
    S_cycle: np.ndarray
    spacing_m: float
    segment_m: float
    segments: int
    length_used_m: float
    length_excluded_m: float

    @property
    def Omega(self) -> np.ndarray:
        """Return the wavenumbers Ω = 2πF, rad/m."""
        return 2.0 * math.pi * self.F_cpm

    @property
    def S_rad(self) -> np.ndarray:
        """Return S(Ω) = S_f/(2π), m²/(rad/m): the ORE convention of eq 38."""
        return self.S_cycle / (2.0 * math.pi)


def spatial_psd(x_m: np.ndarray, eta_m: np.ndarray, max_gap_m: float = 1.0,
                segment_m: float = SEGMENT_M, spacing_m: float | None = None,
                source: str = 'the profile') -> SpatialPSD:
    """
    Return the Welch PSD of a profile with gaps excluded (see the module docstring).

    The uniform grids are counted before they are made: more samples than
    ``SURVEY_GRID_SAMPLES`` (a spacing far under the survey's resolution) is refused naming
    ``source``, the spacing and the limit.
    """
    x, z = np.asarray(x_m, dtype=float), np.asarray(eta_m, dtype=float)
    step = float(spacing_m) if spacing_m else float(np.median(np.diff(x)))
    breaks = np.flatnonzero(np.diff(x) > max_gap_m)
    starts, stops = np.r_[0, breaks + 1], np.r_[breaks + 1, x.size]
    require(SURVEY_GRID_SAMPLES, float(np.sum((x[stops - 1] - x[starts]) / step + 1.0)),
            f'{source}: resampling at its median spacing {step:.3g} m')
    nperseg = int(round(segment_m / step))
    if nperseg < 16:
        raise RideVibrationError(f'Welch segment {segment_m:g} m is under 16 samples of '
                                 f'{step:g} m')
    total, count, used = None, 0, 0.0
    for i0, i1 in zip(starts.tolist(), stops.tolist()):
        n = int(math.floor((x[i1 - 1] - x[i0]) / step)) + 1
        if n < nperseg:
            continue
        grid = x[i0] + step * np.arange(n)
        f, p = scipy.signal.welch(np.interp(grid, x[i0:i1], z[i0:i1]), fs=1.0 / step,
                                  window='hann', nperseg=nperseg, noverlap=nperseg // 2,
                                  detrend='linear')
        k = (n - nperseg) // (nperseg - nperseg // 2) + 1
        total = p * k if total is None else total + p * k
        count += k
        used += n * step
    if total is None:
        raise RideVibrationError(f'no gap-free stretch of {segment_m:g} m for the PSD: use a '
                                 'shorter --segment-m (the longest wavelength resolved '
                                 'shrinks with it)')
    span = float(x[-1] - x[0])
    return SpatialPSD(f, total / count, step, nperseg * step, count, used, max(span - used, 0.0))


@dataclasses.dataclass(frozen=True)
class SurveyBand:
    """The wavelengths (m) a survey holds, and how that is known ('declared' or 'detected')."""

    shortest_m: float
    longest_m: float
    how: str

    @property
    def limited(self) -> bool:
        """Return whether the survey lacks the long wavelengths of bounce and pitch."""
        return self.longest_m < LONG_WAVELENGTH_NEEDED_M

    def name(self) -> str:
        """Return 'EN 13848-1 D1' if the band is one of the standard's, else ''."""
        for label, (lo, hi) in EN13848_BANDS_M.items():
            if math.isclose(lo, self.shortest_m, rel_tol=0.35) and math.isclose(
                    hi, self.longest_m, rel_tol=0.35):
                return f'EN 13848-1 {label}'
        return ''


def family_shape(spectrum: TrackSpectrum, Omega: np.ndarray) -> np.ndarray:
    """Return S(Ω)/A of a spectrum family: the shape that A scales."""
    return spectrum.S(Omega) / spectrum.A


def fit_A(psd: SpatialPSD, spectrum: TrackSpectrum, band_m: tuple[float, float]) -> float:
    """Return the A (m²·rad/m) of the spectrum's family that best fits the PSD over band_m."""
    Omega = psd.Omega
    pick = (Omega >= 2 * math.pi / band_m[1]) & (Omega <= 2 * math.pi / band_m[0])
    if np.count_nonzero(pick) < 3:
        raise RideVibrationError(f'too few PSD bins in the fit band {band_m[0]:g}-'
                                 f'{band_m[1]:g} m: use a longer --segment-m')
    return float(np.mean(psd.S_rad[pick] / family_shape(spectrum, Omega[pick])))


def detect_band(psd: SpatialPSD, declared: tuple[float, float] | None = None) -> SurveyBand:
    """Return the survey's wavelength band: the declared one, else from its spectrum."""
    resolved = (4.0 * psd.spacing_m, psd.segment_m / 4.0)
    if declared:
        return SurveyBand(float(declared[0]), float(declared[1]), 'declared')
    a_ref = fit_A(psd, ORE_GOOD, REFERENCE_BAND_M)
    level = {}
    # Third octaves of wavelength [λ, λ·2^(1/3)], from the shortest resolved to the longest.
    lam = 2.0 ** (np.arange(math.ceil(3 * math.log2(resolved[0])),
                            math.floor(3 * math.log2(resolved[1])) - 1) / 3.0)
    for lo in lam.tolist():
        pick = (psd.Omega > 2 * math.pi / (_THIRD * lo)) & (psd.Omega <= 2 * math.pi / lo)
        if np.count_nonzero(pick):
            reference = a_ref * family_shape(ORE_GOOD, psd.Omega[pick])
            ratio = np.mean(psd.S_rad[pick]) / np.mean(reference)
            level[lo] = 10.0 * math.log10(max(ratio, 1e-30))
    longest, shortest = resolved[1], resolved[0]
    for lo in sorted(level):
        if lo >= REFERENCE_BAND_M[1] and level[lo] < BAND_EDGE_DB:
            longest = lo
            break
    for lo in sorted(level, reverse=True):
        if _THIRD * lo <= REFERENCE_BAND_M[0] and level[lo] < BAND_EDGE_DB:
            shortest = _THIRD * lo
            break
    return SurveyBand(shortest, longest, 'detected')


def band_note(band: SurveyBand, speed_mps: float | None = None) -> str | None:
    """
    Return the plain sentence on what a band-limited survey cannot predict (None if full).

    A wavelength λ excites f = V/λ: without wavelengths beyond λ_max the response below
    V/λ_max (carbody bounce ~1 Hz, pitch) is missing; without those below λ_min the response
    above V/λ_min is.
    """
    if not band.limited:
        return None
    name = band.name()
    what = (f'the survey holds only wavelengths {band.shortest_m:.3g}-{band.longest_m:.3g} m'
            f'{" (" + name + ")" if name else ""}, {band.how}')
    if speed_mps and speed_mps > 0:
        lo, hi = speed_mps / band.longest_m, speed_mps / band.shortest_m
        return (f'{what}: at {3.6 * speed_mps:.0f} km/h the response below {lo:.2g} Hz '
                f'(carbody bounce and pitch) and above {hi:.3g} Hz is NOT predicted (no such '
                'excitation in the file)')
    return (f'{what}: the response below V/{band.longest_m:.3g} m (carbody bounce and pitch) '
            f'and above V/{band.shortest_m:.3g} m is NOT predicted (no such excitation in the '
            'file)')


@dataclasses.dataclass(frozen=True)
class TrackFit:
    """A spatial PSD with its band, best-fitting ORE A and FRA class."""

    psd: SpatialPSD
    band: SurveyBand
    fit_band_m: tuple[float, float]
    ore_A: float
    fra_A: float
    fra_class: str
    misfit_db: float

    def summary(self) -> dict:
        """Return the figures for --json and reports (units in the keys)."""
        return {
            'psd_convention': 'one-sided; S_cycle in m^2/(cycle/m) at F = 1/wavelength; '
                              'S_rad = S_cycle/(2 pi) in m^2/(rad/m) at Omega = 2 pi F '
                              '(ORE, eq 38)',
            'welch': {'window': 'hann', 'overlap': 0.5, 'detrend': 'linear per segment',
                      'segment_m': self.psd.segment_m, 'spacing_m': self.psd.spacing_m,
                      'segments': self.psd.segments, 'length_used_m': self.psd.length_used_m,
                      'length_excluded_m': self.psd.length_excluded_m},
            'band_m': [self.band.shortest_m, self.band.longest_m], 'band_source': self.band.how,
            'band_limited': self.band.limited, 'band_note': band_note(self.band),
            'fit_band_m': list(self.fit_band_m),
            'ore_A_rad_m': self.ore_A,
            'ore_A_vs_good': self.ore_A / ORE_GOOD.A, 'ore_A_vs_poor': self.ore_A / ORE_POOR.A,
            'fra_class': self.fra_class, 'fra_A_rad_m': self.fra_A,
            'ore_fit_rms_misfit_db': self.misfit_db}


def fit_track(psd: SpatialPSD, declared: tuple[float, float] | None = None) -> TrackFit:
    """Return the band, the ORE A, the FRA class and the r.m.s. misfit (dB) of the ORE fit."""
    band = detect_band(psd, declared)
    # Clear of the band edges, where a survey's filter has already begun to cut.
    lo = max(FIT_BAND_M[0], 1.25 * band.shortest_m, 8.0 * psd.spacing_m)
    hi = min(FIT_BAND_M[1], band.longest_m / 1.25, psd.segment_m / 8.0)
    if not lo < hi:
        raise RideVibrationError(f'no wavelengths to fit: band {band.shortest_m:g}-'
                                 f'{band.longest_m:g} m, spacing {psd.spacing_m:g} m')
    a_ore = fit_A(psd, ORE_GOOD, (lo, hi))
    a_fra = fit_A(psd, track_spectrum(FRA_NAMES[0]), (lo, hi))
    fra = min(FRA_NAMES, key=lambda name: abs(math.log(a_fra / track_spectrum(name).A)))
    pick = (psd.Omega >= 2 * math.pi / hi) & (psd.Omega <= 2 * math.pi / lo)
    db = 10 * np.log10(psd.S_rad[pick] / (a_ore * family_shape(ORE_GOOD, psd.Omega[pick])))
    return TrackFit(psd, band, (lo, hi), a_ore, a_fra, fra, float(np.sqrt(np.mean(db ** 2))))


def survey_fit(survey: Survey, max_gap_m: float = 1.0,
               segment_m: float = SEGMENT_M) -> TrackFit:
    """Return the fit of a whole survey (its declared band, if any, is used)."""
    psd = spatial_psd(survey.chainage_m, survey.eta_m, max_gap_m,
                      min(segment_m, _longest_run(survey, max_gap_m)), source=survey.source)
    return fit_track(psd, survey.declared_band_m)


def _longest_run(survey: Survey, max_gap_m: float) -> float:
    """Return the longest gap-free stretch (m), so that a short file still gets a PSD."""
    x = survey.chainage_m
    breaks = np.flatnonzero(np.diff(x) > max_gap_m)
    starts, stops = np.r_[0, breaks + 1], np.r_[breaks, x.size - 1]
    return float(np.max(x[stops] - x[starts]))


@dataclasses.dataclass(frozen=True)
class MeasuredSpectrum:
    """
    A line's own spectrum for eq 45, duck-typed like :class:`TrackSpectrum` (S, G_omega, G_f).

    S(Ω) interpolates the Welch estimate log-log between its bins; outside the survey's band
    (and below the lowest bin) it is 0: the survey says nothing there, so eq 45 predicts no
    response from it, and every output that uses it says so (:func:`band_note`).
    """

    name: str
    description: str
    Omega_bins: np.ndarray
    S_bins: np.ndarray
    band: SurveyBand

    @classmethod
    def from_fit(cls, fit: TrackFit, name: str) -> MeasuredSpectrum:
        """Return the spectrum of a fitted survey, restricted to its band."""
        keep = (fit.psd.F_cpm > 0) & (fit.psd.S_cycle > 0)
        return cls(name, f'spectrum estimated from {name} (Welch, {fit.psd.segments} segments)',
                   fit.psd.Omega[keep], fit.psd.S_rad[keep], fit.band)

    def S(self, Omega) -> np.ndarray:
        """Return the one-sided spatial PSD at Ω (rad/m), m²/(rad/m); 0 outside the band."""
        om = np.asarray(Omega, dtype=float)
        with np.errstate(divide='ignore'):
            log_s = np.interp(np.log(np.maximum(om, 1e-300)), np.log(self.Omega_bins),
                              np.log(self.S_bins), left=-np.inf, right=-np.inf)
        inside = (om >= 2 * math.pi / self.band.longest_m) & (
            om <= 2 * math.pi / self.band.shortest_m)
        return np.where(inside, np.exp(log_s), 0.0)[()]

    def G_omega(self, omega, V: float) -> np.ndarray:
        """Return the temporal PSD S(ω/V)/V at ω (rad/s), speed V (m/s), in m²/(rad/s), eq 39."""
        return (self.S(np.asarray(omega, dtype=float) / V) / V)[()]

    def G_f(self, f_hz, V: float) -> np.ndarray:
        """Return the per-hertz temporal PSD 2π·G(2πf) at f (Hz), speed V, in m²/Hz."""
        return (2.0 * math.pi * self.G_omega(2.0 * math.pi * np.asarray(f_hz, dtype=float),
                                             V))[()]
