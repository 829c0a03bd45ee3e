"""
Measured acceleration PSDs (Welch) against the model's (eq 45), in third-octave band powers.

Welch: Hann window, 50 % overlap, the record's mean removed, one-sided density in
(m/s²)²/Hz, so that ∫ PSD df is the variance. The theory is one-sided too
(:func:`acceleration_psd`), so the two compare directly.

Why band powers: the centre PSD has deep notches (geometric filtering: the two bogies see the
same track a_c·2/V apart, so bounce and bending cancel at f = (2n+1)·V/(4a_c)), where a
ratio of densities is meaningless (0/0 in dB) and a notch shifted by a speed change of a few
per cent reads as tens of dB. The power of a third-octave band (base-10 centres 10^(n/10) Hz,
edges ×10^(±1/20), IEC 61260) averages over notches and peaks alike and is what the
resolution of a finite record supports.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.fft
import scipy.signal

from ride_vibration.errors import RideVibrationError
from ride_vibration.model.response import acceleration_psd
from ride_vibration.params import VehicleParams

#: The band compared against the theory (carbody ride range), Hz.
COMPARISON_BAND_HZ = (0.5, 20.0)
WINDOW = 'hann'
WELCH_BATCH = 16


@dataclasses.dataclass(frozen=True)
class WelchPSD:
    """One-sided Welch PSDs of several channels, (m/s²)²/Hz, with the settings used."""

    f_hz: np.ndarray
    psd: np.ndarray
    fs_hz: float
    nperseg: int
    noverlap: int
    averages: int

    @property
    def resolution_hz(self) -> float:
        """Return the bin spacing fs/nperseg, Hz."""
        return self.fs_hz / self.nperseg

    def settings(self) -> dict:
        """Return the estimator settings, for reports."""
        return {'method': 'Welch', 'window': WINDOW, 'nperseg': self.nperseg,
                'noverlap': self.noverlap, 'averages': self.averages,
                'segment_s': self.nperseg / self.fs_hz, 'resolution_hz': self.resolution_hz,
                'detrend': 'record mean removed', 'unit': '(m/s^2)^2/Hz, one-sided'}


def welch_psd(a: np.ndarray, fs: float, segment_s: float = 20.0,
              stretches: list[tuple[int, int]] | None = None) -> WelchPSD:
    """
    Return the Welch PSD of each column of ``a`` (n, channels), m/s², sampled at ``fs``.

    Segments are the power of two nearest ``segment_s``·fs samples, at most a quarter of the
    record (so that at least 7 segments are averaged at 50 % overlap). With ``stretches``
    ([start, stop) rows of ``a``, e.g. the samples predicted with track profile) only they
    count: the record length is their total, each has its own mean removed, no segment
    crosses from one to the next, and a stretch shorter than a segment adds none; the
    periodograms of all segments are averaged (one stretch gives exactly its own Welch PSD).
    """
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    parts = [(0, a.shape[0])] if stretches is None else [(int(i), int(j)) for i, j in stretches]
    n = sum(j - i for i, j in parts)
    if not (math.isfinite(segment_s) and segment_s > 0):
        raise RideVibrationError(f'PSD segment must be > 0 s, got {segment_s!r}')
    nperseg = 2 ** max(4, round(math.log2(max(segment_s * fs, 16))))
    while nperseg > max(16, n // 4):
        nperseg //= 2
    if max((j - i for i, j in parts), default=0) < nperseg:
        raise RideVibrationError(f'record of {n} samples is too short for a PSD')
    noverlap = nperseg // 2
    step = nperseg - noverlap
    window = scipy.signal.get_window(WINDOW, nperseg)
    power = np.zeros((a.shape[1], nperseg // 2 + 1))
    offsets = np.arange(nperseg)
    averages = 0
    for lo, hi in parts:
        count = (hi - lo - noverlap) // step if hi - lo >= nperseg else 0
        x = a[lo:hi] - a[lo:hi].mean(axis=0) if count else None
        averages += count
        # Segments in batches (bounded memory), FFTs on both cores: scipy.signal.welch's
        # arithmetic (Hann, density scaling, one-sided), about twice as fast on long records.
        for first in range(0, count, WELCH_BATCH):
            starts = np.arange(first, min(count, first + WELCH_BATCH))[:, None] * step
            spectra = scipy.fft.rfft(x[starts + offsets] * window[None, :, None], axis=1,
                                     workers=-1)
            power += (spectra.real ** 2 + spectra.imag ** 2).sum(axis=0).T
    psd = power / (averages * fs * np.sum(window ** 2))
    psd[:, 1:-1 if nperseg % 2 == 0 else None] *= 2.0   # one-sided: all but DC (and Nyquist)
    return WelchPSD(np.fft.rfftfreq(nperseg, 1.0 / fs), psd, float(fs), nperseg, noverlap,
                    averages)


def third_octave_bands(fmin: float, fmax: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (centres, lower edges, upper edges), Hz, of the bands whose centre is in range."""
    lo_n, hi_n = math.ceil(10 * math.log10(fmin) - 1e-9), math.floor(10 * math.log10(fmax) + 1e-9)
    if hi_n < lo_n:
        raise RideVibrationError(f'no third-octave band centre in {fmin:g}-{fmax:g} Hz')
    centres = 10.0 ** (np.arange(lo_n, hi_n + 1) / 10.0)
    return centres, centres * 10 ** -0.05, centres * 10 ** 0.05


def measured_band_power(welch: WelchPSD, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """
    Return ∫ PSD df over each band, (channels, bands), bins as cells of width fs/nperseg.

    A bin's cell [f − Δf/2, f + Δf/2] counts with the fraction of it inside the band.
    """
    df = welch.resolution_hz
    cell_lo, cell_hi = welch.f_hz - df / 2, welch.f_hz + df / 2
    overlap = np.clip(np.minimum(cell_hi[None, :], hi[:, None])
                      - np.maximum(cell_lo[None, :], lo[:, None]), 0.0, None)
    return welch.psd @ overlap.T


def theory_band_power(params: VehicleParams, speed_mps: float, spectrum, lo: np.ndarray,
                      hi: np.ndarray, per_band: int = 400) -> np.ndarray:
    """Return ∫ G_ca df of eq 45 over each band, (3 points, bands), on a fine log grid."""
    t = np.linspace(0.0, 1.0, per_band)
    f = lo[:, None] * (hi / lo)[:, None] ** t[None, :]
    psd = acceleration_psd(params, speed_mps, f.ravel(), spectrum).reshape(3, *f.shape)
    return np.trapezoid(psd, f[None], axis=-1)


def decibels(ratio: np.ndarray) -> np.ndarray:
    """Return 10·log10(ratio) (power ratio in dB; -inf for 0)."""
    with np.errstate(divide='ignore'):
        return 10.0 * np.log10(ratio)
