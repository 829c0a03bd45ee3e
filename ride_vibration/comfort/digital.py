"""
Causal digital realisations of analog weighting filters, run in blocks with carried state.

Design ("fixed-pole least squares"): every analog pole p is mapped exactly to z = exp(p/fs),
so the digital filter decays, rings and warms up exactly like the analog one; the analog
zeros at s = 0 become exact zeros at z = 1 (a d.c. offset is rejected exactly); the rest of
the numerator (an FIR of n_poles − n_dc_zeros + 7 taps) is fitted by linear least squares
to the analog complex response times a pure delay of D samples, relative error, over
0.1 Hz … min(150 Hz, 0.4·fs). D is searched over 0, ¼, …, 5 samples and the value with the
smallest magnitude error over the evaluation band 0.5 Hz … min(80 Hz, 0.4·fs) is kept.

Why not the bilinear transform: at fs = 200 Hz it is more than 1 % off at 16 and 40 Hz
(frequency warping of the 16 Hz and 100 Hz corners; pre-warping corrects one frequency
only). The fixed-pole design is within 1e-7 of the analog magnitude over 0.5–80 Hz at 1 kHz
and within 0.25 % at 200 Hz (``ride-vibration weighting --fs`` prints the error). Filtering
is causal (sosfilt), never zero-phase filtfilt, which would square |W|.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy import signal

from ride_vibration.errors import RideVibrationError

#: Lowest sample rate accepted: the fit band 0.1 Hz … 0.4·fs must hold the 0.5–8 Hz core.
MIN_FS_HZ = 20.0
#: Highest: the poles exp(p/fs) crowd at z = 1 and the fit degrades above it (max magnitude
#: error 2e-5 at 100 kHz, 77 % at 1 MHz; LinAlgError at 1e300 Hz).
MAX_FS_HZ = 1e5
_FIT_LOW_HZ = 0.1
_FIT_HIGH_HZ = 150.0
_EVAL_LOW_HZ = 0.5
_EVAL_HIGH_HZ = 80.0
_USABLE_FRACTION = 0.4
_EXTRA_TAPS = 6
_DELAYS = np.arange(0.0, 5.0 + 1e-9, 0.25)
_FIT_POINTS = 800


@dataclass(frozen=True)
class DigitalDesign:
    """A digital realisation: second-order sections, their delay and measured accuracy."""

    sos: np.ndarray
    fs: float
    delay_samples: float
    max_magnitude_error: float
    eval_band_hz: tuple[float, float]
    slowest_decay_per_s: float

    def warmup_s(self, tolerance: float) -> float:
        """
        Return the time after which a start-up transient has decayed to ``tolerance``.

        The slowest pole decays as exp(−σt), σ its (exactly mapped) analog decay rate; the
        FIR part of the numerator adds its own length.
        """
        if not 0.0 < tolerance < 1.0:
            raise RideVibrationError(f'warm-up tolerance must be in (0, 1), got {tolerance}')
        taps = 2 * len(self.sos)
        return math.log(1.0 / tolerance) / self.slowest_decay_per_s + taps / self.fs

    def response(self, f_hz: np.ndarray) -> np.ndarray:
        """Return the complex frequency response of the digital filter at ``f_hz``."""
        _, h = signal.sosfreqz(self.sos, worN=np.asarray(f_hz, dtype=float), fs=self.fs)
        return h


def check_fs(fs: float) -> float:
    """Return ``fs`` as float, or raise if it is not a usable sample rate."""
    fs = float(fs)
    if not math.isfinite(fs) or fs < MIN_FS_HZ:
        raise RideVibrationError(f'sample rate must be >= {MIN_FS_HZ:g} Hz, got {fs}')
    if fs > MAX_FS_HZ:
        raise RideVibrationError(f'sample rate must be <= {MAX_FS_HZ:g} Hz (the digital '
                                 f'weighting filters lose their accuracy above), got {fs:g}')
    return fs


def fit_digital(response: Callable[[np.ndarray], np.ndarray], poles: np.ndarray,
                n_dc_zeros: int, fs: float) -> DigitalDesign:
    """
    Return the fixed-pole least-squares digital realisation of an analog filter.

    ``response(f_hz)`` is the analog complex response, ``poles`` its s-plane poles (rad/s),
    ``n_dc_zeros`` the multiplicity of its zero at s = 0.
    """
    fs = check_fs(fs)
    poles = np.asarray(poles, dtype=complex)
    z_poles = np.exp(poles / fs)
    f_fit = np.geomspace(_FIT_LOW_HZ, min(_FIT_HIGH_HZ, _USABLE_FRACTION * fs), _FIT_POINTS)
    band = (_EVAL_LOW_HZ, min(_EVAL_HIGH_HZ, _USABLE_FRACTION * fs))
    f_eval = np.geomspace(*band, 400)
    target_fit = response(f_fit)
    target_eval = np.abs(response(f_eval))
    n_taps = len(poles) - n_dc_zeros + _EXTRA_TAPS + 1

    def fixed_part(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        zinv = np.exp(-2j * np.pi * f / fs)
        poles_part = np.prod(1.0 - z_poles[:, None] * zinv[None, :], axis=0)
        return (1.0 - zinv) ** n_dc_zeros / poles_part, zinv[:, None] ** np.arange(n_taps)

    base_fit, powers_fit = fixed_part(f_fit)
    base_eval, powers_eval = fixed_part(f_eval)
    rhs = np.concatenate([np.ones(len(f_fit)), np.zeros(len(f_fit))])
    best = None
    for delay in _DELAYS:
        delayed = target_fit * np.exp(-2j * np.pi * f_fit * delay / fs)
        rows = powers_fit * (base_fit / delayed)[:, None]
        taps = np.linalg.lstsq(np.vstack([rows.real, rows.imag]), rhs, rcond=None)[0]
        error = float(np.max(np.abs(np.abs(base_eval * (powers_eval @ taps)) / target_eval - 1.0)))
        if best is None or error < best[0]:
            best = (error, float(delay), taps)
    error, delay, taps = best
    sos = signal.zpk2sos(np.concatenate([np.ones(n_dc_zeros), np.roots(taps)]), z_poles, taps[0])
    return DigitalDesign(sos=sos, fs=fs, delay_samples=delay, max_magnitude_error=error,
                         eval_band_hz=band, slowest_decay_per_s=float(-poles.real.max()))


class CausalFilter:
    """
    A digital filter run in blocks of any length; the state carries across blocks.

    Feeding a record in pieces gives bit-for-bit the output of one call on the whole record
    (scipy.signal.sosfilt with its state ``zi`` carried).
    """

    def __init__(self, design: DigitalDesign) -> None:
        self.design = design
        self._zi = np.zeros((len(design.sos), 2))

    def process(self, x: np.ndarray) -> np.ndarray:
        """Filter the next block ``x`` (1-D) and return the filtered block."""
        if len(x) == 0:
            return np.zeros(0)
        y, self._zi = signal.sosfilt(self.design.sos, x, zi=self._zi)
        return y

    def reset(self) -> None:
        """Forget the past: the next sample is filtered as if the input had been zero."""
        self._zi[:] = 0.0
