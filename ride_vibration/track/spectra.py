"""
Track vertical-irregularity spectra: the paper's ORE form (eq 38) and the US FRA classes.

Both families are one rational form,

    S(Ω) = A·Ω_c² / ((Ω² + Ω_r²)(Ω² + Ω_c²))          [m²/(rad/m)],

with Ω_r = 0 for the FRA classes. Every PSD here is **one-sided**: S is defined for Ω ≥ 0 and
the variance of the irregularity η is ∫₀^∞ S dΩ (docs/model-notes.md). At speed V the temporal PSD
is G(ω) = S(ω/V)/V (eq 39; eq 40 for the ORE form), one-sided in ω ≥ 0 with ∫G dω the same
variance, and per hertz G_f(f) = 2π·G(2πf), with ∫G_f df the same variance again.

Sources: the paper (dumitriu-vertical-suspension.md, eqs 38-40; ORE C 116 [7]) for the ORE form
and its two A values, which are also the German high-speed low/high-interference spectra;
docs/comfort-notes.md ("Track irregularity spectra") for the FRA classes 1-6.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ride_vibration.errors import RideVibrationError

_CM2_TO_M2 = 1.0e-4


@dataclass(frozen=True)
class TrackSpectrum:
    """
    One-sided spatial PSD S(Ω) = A·Ω_c²/((Ω² + Ω_r²)(Ω² + Ω_c²)) of the vertical level.

    A is in m²·rad/m, Ω_c and Ω_r in rad/m with 0 ≤ Ω_r < Ω_c. With Ω_r = 0 (the FRA
    classes) S grows like A/Ω² as Ω → 0: S(0) is inf and a variance needs a lower wavenumber
    cut-off, so synthesis always takes an explicit band.
    """

    name: str
    description: str
    A: float
    Omega_c: float
    Omega_r: float
    source: str

    def __post_init__(self) -> None:
        """Refuse parameters that make S negative, undefined or not integrable at high Ω."""
        for label, value in (('A', self.A), ('Omega_c', self.Omega_c)):
            if not (math.isfinite(value) and value > 0.0):
                raise RideVibrationError(
                    f'track spectrum {self.name!r}: {label} must be positive and finite, '
                    f'got {value!r}')
        if not (math.isfinite(self.Omega_r) and 0.0 <= self.Omega_r < self.Omega_c):
            raise RideVibrationError(
                f'track spectrum {self.name!r}: Omega_r must satisfy 0 <= Omega_r < Omega_c, '
                f'got {self.Omega_r!r}')

    def S(self, Omega: ArrayLike) -> np.ndarray:
        """
        Return the one-sided spatial PSD in m²/(rad/m) at wavenumbers Ω ≥ 0 (rad/m), eq 38.

        Array in, array out (a scalar gives a numpy scalar). Where Ω = 0 and Ω_r = 0 (FRA) the
        result is inf: the spectrum diverges there.
        """
        om = _nonnegative(Omega, 'wavenumber Omega (rad/m)')
        om2 = om * om
        with np.errstate(divide='ignore'):
            out = self.A * self.Omega_c ** 2 / (
                (om2 + self.Omega_r ** 2) * (om2 + self.Omega_c ** 2))
        return out[()]

    def G_omega(self, omega: ArrayLike, V: float) -> np.ndarray:
        """
        Return the one-sided temporal PSD in m²/(rad/s) at ω ≥ 0 (rad/s), speed V (m/s).

        Eq 39, G(ω) = S(ω/V)/V, which for the ORE form is eq 40: speed only rescales the
        spatial spectrum, so ∫G dω over [ω1, ω2] is ∫S dΩ over [ω1/V, ω2/V].
        """
        speed = _speed(V)
        om = _nonnegative(omega, 'angular frequency omega (rad/s)')
        return (self.S(om / speed) / speed)[()]

    def G_f(self, f_hz: ArrayLike, V: float) -> np.ndarray:
        """
        Return the one-sided temporal PSD in m²/Hz at f ≥ 0 (Hz), speed V (m/s).

        G_f(f) = 2π·G_omega(2πf, V), the per-hertz density, so ∫G_f df is the variance.
        """
        f = _nonnegative(f_hz, 'frequency f (Hz)')
        return (2.0 * math.pi * self.G_omega(2.0 * math.pi * f, V))[()]

    def variance(self, Omega_min: ArrayLike, Omega_max: ArrayLike) -> np.ndarray:
        """
        Return ∫S dΩ over [Ω_min, Ω_max] in m² (closed form), the band's share of var(η).

        0 ≤ Ω_min < Ω_max ≤ inf, arrays broadcast (synthesis integrates every line's cell at
        once). By partial fractions, for Ω_r > 0,
        ∫S = A·Ω_c²/(Ω_c² − Ω_r²)·[atan(Ω/Ω_r)/Ω_r − atan(Ω/Ω_c)/Ω_c], and for Ω_r = 0,
        ∫S = A·[−1/Ω − atan(Ω/Ω_c)/Ω_c]: the FRA variance is inf when Ω_min = 0.
        """
        lo, hi = _band(Omega_min, Omega_max, 'wavenumber (rad/m)')
        c, r = self.Omega_c, self.Omega_r
        scale = self.A * c * c / (c * c - r * r)
        return (scale * (_atan_step(lo, hi, r) - _atan_step(lo, hi, c)))[()]

    def variance_f(self, f_min_hz: ArrayLike, f_max_hz: ArrayLike, V: float) -> np.ndarray:
        """Return ∫G_f df over [f_min, f_max] (Hz) at speed V (m/s) in m², i.e. over Ω = 2πf/V."""
        lo, hi = _band(f_min_hz, f_max_hz, 'frequency (Hz)')
        speed = _speed(V)
        return self.variance(2.0 * np.pi * lo / speed, 2.0 * np.pi * hi / speed)


def _atan_step(lo: np.ndarray, hi: np.ndarray, a: float) -> np.ndarray:
    """Return (atan(hi/a) − atan(lo/a))/a without cancellation; its a → 0 limit is 1/lo − 1/hi."""
    with np.errstate(divide='ignore'):
        if a == 0.0:
            return 1.0 / lo - 1.0 / hi
        finite_hi = np.where(np.isinf(hi), 0.0, hi)
        step = np.arctan(a * (finite_hi - lo) / (a * a + lo * finite_hi))
    return np.where(np.isinf(hi), 0.5 * np.pi - np.arctan(lo / a), step) / a


def _nonnegative(values: ArrayLike, what: str) -> np.ndarray:
    """Return values as a float array, refusing NaN and negatives (the PSDs are one-sided)."""
    arr = np.asarray(values, dtype=float)
    if np.isnan(arr).any() or (arr < 0.0).any():
        raise RideVibrationError(
            f'{what} must be >= 0 and not NaN: the track PSDs are one-sided')
    return arr


def _speed(V: float) -> float:
    """Return V as a float, refusing a speed at which eq 39 is undefined."""
    speed = float(V)
    if not (math.isfinite(speed) and speed > 0.0):
        raise RideVibrationError(f'speed V must be positive and finite (m/s), got {V!r}')
    return speed


def _band(lo: ArrayLike, hi: ArrayLike, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Return (lo, hi) as float arrays with 0 ≤ lo < hi ≤ inf, or raise naming the band."""
    lo_a, hi_a = np.broadcast_arrays(np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))
    if not np.all((lo_a >= 0.0) & (lo_a < hi_a)):
        raise RideVibrationError(
            f'{what} band must satisfy 0 <= min < max, got ({lo!r}, {hi!r})')
    return lo_a, hi_a


def _ore(name: str, quality: str, A: float) -> TrackSpectrum:
    """Return the paper's eq 38 spectrum with its Ω_c, Ω_r and the given A (rad·m)."""
    return TrackSpectrum(
        name=name,
        description=f'ORE/German vertical level, {quality} (eq 38), A = {A:g} rad·m',
        A=A, Omega_c=0.8246, Omega_r=0.0206,
        source='Dumitriu, eq 38 (ORE C 116); German high-speed spectra')


def _fra(track_class: int, A_v_cm2: float) -> TrackSpectrum:
    """Return FRA class vertical profile 0.25·A_v·Ω_c²/(Ω²(Ω² + Ω_c²)), A_v in cm²·rad/m."""
    return TrackSpectrum(
        name=f'fra-{track_class}',
        description=(f'US FRA class {track_class} vertical profile, A_v = {A_v_cm2:g} cm²·rad/m '
                     '(diverges as Ω → 0: needs a lower wavenumber cut-off)'),
        A=0.25 * A_v_cm2 * _CM2_TO_M2, Omega_c=0.8245, Omega_r=0.0,
        source='FRA track classes, as in docs/comfort-notes.md')


_FRA_A_V_CM2 = (1.2107, 1.0181, 0.6816, 0.5376, 0.2095, 0.0339)

_SPECTRA = {s.name: s for s in (
    _ore('ore-good', 'high quality / low interference', 4.032e-7),
    _ore('ore-poor', 'lower quality / high interference', 1.080e-6),
    *(_fra(k, a) for k, a in enumerate(_FRA_A_V_CM2, start=1)),
)}

TRACK_NAMES: tuple[str, ...] = tuple(_SPECTRA)


def track_spectrum(name: str) -> TrackSpectrum:
    """Return the named track spectrum, or raise naming the valid choices."""
    try:
        return _SPECTRA[name]
    except (KeyError, TypeError):
        raise RideVibrationError(
            f'unknown track spectrum {name!r}; choose one of: {", ".join(TRACK_NAMES)}'
        ) from None
