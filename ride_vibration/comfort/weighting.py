"""
Frequency weightings Wb (EN 12299 and ISO 8041 variants), Wd, Wk, Wc: analog and digital.

Analog definition (ISO 2631-1:1997 Annex A, ISO 8041-1 §5.6, EN 12299 Annex A), s = j·2πf:
H(s) = K · Hh · Hl · Ht · Hs with the band limits Hh (high-pass, f1, Q = 1/√2) and Hl
(low-pass, f2, Q = 1/√2), the acceleration–velocity transition
Ht = (1 + s/ω3)/(1 + s/(Q4·ω4) + s²/ω4²) and the upward step
Hs = (1 + s/(Q5·ω5) + s²/ω5²)/(1 + s/(Q6·ω6) + s²/ω6²)·(ω5/ω6)² (ISO form; EN 12299 and
BS 6841 drop the (ω5/ω6)² and use K = 0.4 instead of 1.024: the same filter).

The two Wb rows differ: 'wb-en12299' (Q4 = 0.63, Q5 = Q6 = 0.80) is this project's default
for rail vertical comfort, 'wb-iso' is the ISO 2631-4 / ISO 8041-1 row (Q4 = 0.55,
Q5 = 0.90, Q6 = 0.95). The EN 12299 row is unverified against the standard's own Annex A
(see docs/comfort-notes.md); both stay selectable.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ride_vibration.comfort.digital import CausalFilter, DigitalDesign, fit_digital
from ride_vibration.errors import RideVibrationError

_Q_BAND = 1.0 / math.sqrt(2.0)


@dataclass(frozen=True)
class WeightingSpec:
    """The parameters of one weighting (Hz, quality factors, gain K of the ISO form)."""

    f1: float
    f2: float
    f3: float
    f4: float
    q4: float
    f5: float | None = None
    q5: float | None = None
    f6: float | None = None
    q6: float | None = None
    k: float = 1.0


#: The weightings by name (ISO 2631-1 Table A.2, ISO 8041-1 Table 1, EN 12299 Annex A).
WEIGHTINGS: dict[str, WeightingSpec] = {
    'wb-en12299': WeightingSpec(0.4, 100.0, 16.0, 16.0, 0.63, 2.5, 0.80, 4.0, 0.80, 1.024),
    'wb-iso': WeightingSpec(0.4, 100.0, 16.0, 16.0, 0.55, 2.5, 0.90, 4.0, 0.95, 1.024),
    'wd': WeightingSpec(0.4, 100.0, 2.0, 2.0, 0.63),
    'wk': WeightingSpec(0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91),
    'wc': WeightingSpec(0.4, 100.0, 8.0, 8.0, 0.63),
}


def weighting_spec(name: str) -> WeightingSpec:
    """Return the parameters of weighting ``name``, or raise naming the valid ones."""
    try:
        return WEIGHTINGS[name]
    except KeyError:
        raise RideVibrationError(f'unknown weighting {name!r}; choose one of '
                                 f'{", ".join(WEIGHTINGS)}') from None


def _stages(spec: WeightingSpec) -> list[tuple[np.ndarray, np.ndarray]]:
    """Return (numerator, denominator) polynomials in s of the stages Hh, Hl, Ht, Hs."""
    w1, w2, w3, w4 = (2.0 * math.pi * f for f in (spec.f1, spec.f2, spec.f3, spec.f4))
    stages = [
        (np.array([1.0, 0.0, 0.0]), np.array([1.0, w1 / _Q_BAND, w1 ** 2])),
        (np.array([w2 ** 2]), np.array([1.0, w2 / _Q_BAND, w2 ** 2])),
        (np.array([1.0 / w3, 1.0]), np.array([1.0 / w4 ** 2, 1.0 / (spec.q4 * w4), 1.0])),
    ]
    if spec.f5 is not None:
        w5, w6 = 2.0 * math.pi * spec.f5, 2.0 * math.pi * spec.f6
        stages.append((np.array([1.0 / w5 ** 2, 1.0 / (spec.q5 * w5), 1.0]) * (w5 / w6) ** 2,
                       np.array([1.0 / w6 ** 2, 1.0 / (spec.q6 * w6), 1.0])))
    return stages


def weighting_response(name: str, f_hz: np.ndarray | float) -> np.ndarray:
    """Return the analog complex response of weighting ``name`` at ``f_hz`` (Hz)."""
    spec = weighting_spec(name)
    s = 2j * math.pi * np.asarray(f_hz, dtype=float)
    h = np.full(s.shape, spec.k, dtype=complex)
    for numerator, denominator in _stages(spec):
        h *= np.polyval(numerator, s) / np.polyval(denominator, s)
    return h


@functools.lru_cache(maxsize=64)
def weighting_design(name: str, fs: float) -> DigitalDesign:
    """Return the causal digital realisation of weighting ``name`` at ``fs`` (cached)."""
    spec = weighting_spec(name)
    poles = np.concatenate([np.roots(den) for _, den in _stages(spec)])
    return fit_digital(lambda f: weighting_response(name, f), poles, n_dc_zeros=2, fs=fs)


def weighting_filter(name: str, fs: float) -> CausalFilter:
    """Return a fresh streaming filter (zero initial state) for weighting ``name`` at ``fs``."""
    return CausalFilter(weighting_design(name, float(fs)))
