"""
Sperling ride index Wz (vertical), in its per-component and its spectral (filter) form.

Per component (Sperling; UIC/ORE practice): a tone of **peak** amplitude b (cm/s²) at f (Hz)
scores Wz = 0.896·(b³·F(f)/f)^(1/10) with the vertical correction F(f) = 0.325·f² (0.5–5.9 Hz),
400/f² (5.9–20 Hz), 1 (> 20 Hz); several components combine as Wz = (Σ Wz_i¹⁰)^(1/10).
Here the components are the DFT lines (rectangular window, peak amplitude 2|X_k|/N) of
consecutive segments of ``segment_s`` (default 5 s, lines every 0.2 Hz) in 0.5–30 Hz, and a
record scores the mean over its segments of Σ b³F/f. This is exact for tones on DFT lines;
for broadband vibration it depends on the resolution (Σ b³ grows as √Δf), a known weakness.

Spectral (filter) form: Wz = (2∫B²(f)·G_a(f) df)^0.15 with G_a one-sided in (cm/s²)²/Hz and
B(f) = 0.588·√((1.911f² + (0.25f²)²)/((1 − 0.277f²)² + (1.563f − 0.0368f³)²)). B is |H(jf)| of
H(p) = 0.588·(0.25p² + 1.3824p)/(0.0368p³ + 0.277p² + 1.563p + 1), p = s/2π, so ∫B²G_a df is
the mean square of the acceleration filtered by H: this form streams with a causal filter
and does not depend on any resolution. It is the default ('spectral'); it integrates over
all frequencies (B rises as 0.81·f below 1 Hz and falls as 4/f above 10 Hz rather than being
cut at 0.5 and 30 Hz) and agrees with the per-component form for one tone to within the
accuracy of the B(f) fit, not for several tones (tenth-power sum against energy sum).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ride_vibration.comfort.digital import CausalFilter, DigitalDesign, fit_digital
from ride_vibration.comfort.windows import BlockSums
from ride_vibration.errors import RideVibrationError

#: Selectable forms; the first is the default.
SPERLING_METHODS = ('spectral', 'per-component')
#: Band of the per-component form (Hz).
SPERLING_BAND_HZ = (0.5, 30.0)
_CM = 100.0  # m/s² to cm/s²
_B_NUMERATOR = 0.588 * np.array([0.25, math.sqrt(1.911), 0.0])
_B_DENOMINATOR = np.array([0.0368, 0.277, 1.563, 1.0])


def sperling_correction(f_hz: np.ndarray | float) -> np.ndarray:
    """Return Sperling's vertical frequency correction F(f) (0 outside f ≥ 0.5 Hz)."""
    f = np.asarray(f_hz, dtype=float)
    return np.select([f < 0.5, f < 5.9, f < 20.0], [0.0, 0.325 * f ** 2, 400.0 / f ** 2], 1.0)


def sperling_tone_wz(b_cm_s2: np.ndarray | float, f_hz: np.ndarray | float) -> np.ndarray:
    """Return Wz of one tone: 0.896·(b³·F(f)/f)^(1/10), b the peak amplitude in cm/s²."""
    b = np.asarray(b_cm_s2, dtype=float)
    f = np.asarray(f_hz, dtype=float)
    return 0.896 * (b ** 3 * sperling_correction(f) / f) ** 0.1


def sperling_filter_response(f_hz: np.ndarray | float) -> np.ndarray:
    """Return the complex response H(jf) of the spectral form's filter (|H| = B(f))."""
    p = 1j * np.asarray(f_hz, dtype=float)
    return np.polyval(_B_NUMERATOR, p) / np.polyval(_B_DENOMINATOR, p)


@functools.lru_cache(maxsize=16)
def sperling_design(fs: float) -> DigitalDesign:
    """Return the causal digital realisation of the spectral form's filter at ``fs``."""
    poles = 2.0 * math.pi * np.roots(_B_DENOMINATOR)
    return fit_digital(sperling_filter_response, poles, n_dc_zeros=1, fs=fs)


class SperlingSpectral:
    """Running Wz, spectral form: (2·mean square of the B-filtered acceleration)^0.15."""

    method = 'spectral'

    def __init__(self, fs: float) -> None:
        self._filter = CausalFilter(sperling_design(float(fs)))
        self._sums = BlockSums(max(1, round(fs)))

    def warmup_s(self, tolerance: float) -> float:
        """Return the time for the filter's start-up transient to decay to ``tolerance``."""
        return self._filter.design.warmup_s(tolerance)

    def push(self, a: np.ndarray) -> None:
        """Add vertical acceleration samples (m/s²)."""
        self._sums.push(self._filter.process(a * _CM))

    def wz(self) -> float:
        """Return Wz over everything pushed so far (nan before any sample)."""
        return (2.0 * self._sums.mean_square()) ** 0.15


class SperlingPerComponent:
    """Running Wz, per-component form over DFT segments of ``segment_s`` (see module doc)."""

    method = 'per-component'

    def __init__(self, fs: float, segment_s: float = 5.0) -> None:
        self._n = round(segment_s * fs)
        if self._n < 2 or self._n / fs < 1.0 / SPERLING_BAND_HZ[0]:
            raise RideVibrationError(f'Sperling segment must be >= {1 / SPERLING_BAND_HZ[0]:g} s '
                                     f'(lines at 0.5 Hz), got {segment_s} s')
        f = np.fft.rfftfreq(self._n, 1.0 / fs)
        lines = (f >= SPERLING_BAND_HZ[0]) & (f <= SPERLING_BAND_HZ[1]) & (f < fs / 2.0)
        self._lines = np.flatnonzero(lines)
        self._weights = sperling_correction(f[lines]) / f[lines]
        self._buffer = np.empty(0)
        self._score_total = 0.0
        self._segments = 0

    def push(self, a: np.ndarray) -> None:
        """Add vertical acceleration samples (m/s²)."""
        pending = np.concatenate([self._buffer, a])
        count = len(pending) // self._n
        scores = [self._score(pending[i * self._n:(i + 1) * self._n]) for i in range(count)]
        self._buffer = pending[count * self._n:]
        if scores:
            self._score_total = float(np.cumsum([self._score_total, *scores])[-1])
            self._segments += count

    def warmup_s(self, tolerance: float) -> float:
        """Return 0: the DFT of raw segments has no start-up transient."""
        return 0.0

    def _score(self, segment: np.ndarray) -> float:
        b = 2.0 * _CM * np.abs(np.fft.rfft(segment)[self._lines]) / self._n
        return float(np.sum(b ** 3 * self._weights))

    def wz(self) -> float:
        """Return Wz over the complete segments so far (nan before the first)."""
        if not self._segments:
            return float('nan')
        return 0.896 * (self._score_total / self._segments) ** 0.1


def sperling_estimator(method: str, fs: float,
                       segment_s: float = 5.0) -> SperlingSpectral | SperlingPerComponent:
    """Return a streaming Sperling estimator of the form ``method``."""
    if method == 'spectral':
        return SperlingSpectral(fs)
    if method == 'per-component':
        return SperlingPerComponent(fs, segment_s)
    raise RideVibrationError(f'unknown Sperling method {method!r}; choose one of '
                             f'{", ".join(SPERLING_METHODS)}')
