"""
The vertical level under the carbody from its accelerations: a spatial-domain inversion.

The three carbody points see the one profile η(s) (under the carbody centre at chainage s)
through known transfer functions: at speed v a spatial frequency κ (cycle/m) is a harmonic
of f = κv, and point p reads A_p(κ) = H_p(κ) E(κ) with

    H_p(κ) = −ω² Σ_j G_pj(ω) e^{i2πκ d_j},   ω = 2πκv,

G_pj the carbody displacement per unit input at axle j (``model/coupled.py``) and d_j the
axle offsets of eq 2, fixed in space whatever the speed. On the chainage grid the
accelerations are cut into Hann windows (half-overlapping, so that they sum to one), each
window is Fourier transformed and solved, bin by bin, as the weighted least-squares problem
of the three outputs,

    Ê = Σ_p H_p* A_p / N_p  /  r,   r = Σ_p |H_p|² / N_p,

with N_p each sensor's noise density on the grid (its temporal density times v). Its noise
density is 1/r. A bin is **invertible** where an ORE-good track (the quietest line it is meant
to measure, eq 38) would stand above that noise, S_ORE·r ≥ ``SNR_MIN``, and the bin lies
below the anti-alias cut-off; other bins are left out and reported. The windows' estimates
are overlap-added. Each window uses its own mean speed: speed changes within a window (1 km)
shift only the dynamic part's frequency, never the axle geometry.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np
import scipy.fft
import scipy.signal

from ride_vibration.model import coupled
from ride_vibration.model.points import point_positions
from ride_vibration.params import POINTS, VehicleParams
from ride_vibration.track.profile import axle_offsets
from ride_vibration.track.spatial_psd import ORE_GOOD
from ride_vibration.track.survey import EN13848_BANDS_M

#: Bands reported, in order (EN 13848-1 longitudinal level), and the band the profile holds.
BANDS = tuple(EN13848_BANDS_M)
OUTPUT_BAND_M = (min(lo for lo, _ in EN13848_BANDS_M.values()),
                 max(hi for _, hi in EN13848_BANDS_M.values()))
#: Wavelengths inverted per window (m), fully inside, tapered to zero outside (raised cosine
#: in log wavelength over a factor TAPER): wider than the output band, whose sharp limits
#: apply to the whole stretch. The inverse of an acceleration integrates twice, so a sharp
#: limit per window would ring far beyond the window and wrap around its transform.
INVERTED_BAND_M = (OUTPUT_BAND_M[0] / 1.25, 1.5 * OUTPUT_BAND_M[1])
TAPER = 2.0
#: Order of each band's Butterworth filter, and the reach of its response in the band's
#: longest wavelengths (where it has decayed to well under 1 %).
FILTER_ORDER = 4
FILTER_REACH = 2.0
#: A bin is invertible where the prior's power over the estimate's noise is at least this.
SNR_MIN = 1.0


def prior_density(kappa: np.ndarray) -> np.ndarray:
    """Return the ORE-good level's one-sided density per cycle/m at κ (cycle/m): 2π·S(2πκ)."""
    return 2.0 * math.pi * ORE_GOOD.S(2.0 * math.pi * np.asarray(kappa, dtype=float))


class SpatialResponse:
    """
    H_p(κ) of the module docstring for one vehicle and a set of carbody points.

    In modal form (``coupled.modal_form``) H_p = −ω² Σ_k S_pk Q_k(κ) / (iω − λ_k) with
    Q_k(κ) = Σ_j (V⁻¹B)_kj e^{i2πκ d_j}: the axle delays are fixed in space, so Q on a κ grid
    serves every speed (:meth:`on`), and a speed costs one division per mode and bin. Modes
    that no axle excites (eq 34's relative longitudinal wheelset motion) add nothing and are
    left out. The sums over modes are numpy's own loops, not BLAS: a threaded BLAS spends
    more on its threads than on these few columns.
    """

    def __init__(self, params: VehicleParams, points: tuple[str, ...] = POINTS) -> None:
        """Decompose the vehicle's model once; ``points`` name the carbody points read."""
        x = point_positions(params)[[POINTS.index(p) for p in points]]
        eigenvalues, shapes, inputs = coupled.modal_form(params, x)
        excited = np.any(inputs != 0, axis=1)
        self._eigenvalues, self._shapes = eigenvalues[excited], shapes[:, excited]
        self._inputs = inputs[excited]
        self._offsets = axle_offsets(params.a_c, params.a_b)

    def on(self, kappa: np.ndarray) -> Callable[[float], np.ndarray]:
        """Return speed (m/s) -> the acceleration per unit η at κ (cycle/m), (n_κ, n_points)."""
        kappa = np.asarray(kappa, dtype=float)
        delays = np.exp(2j * math.pi * kappa[:, None] * self._offsets[None, :])
        inputs = np.einsum('fj,kj->fk', delays, self._inputs)   # Q (n_κ, modes)

        def at(speed_mps: float) -> np.ndarray:
            omega = 2.0 * math.pi * kappa * speed_mps
            with np.errstate(divide='ignore', invalid='ignore'):
                poles = inputs / (1j * omega[:, None] - self._eigenvalues[None, :])
            return -omega[:, None] ** 2 * np.einsum('fk,xk->fx', poles, self._shapes)

        return at

    def __call__(self, kappa: np.ndarray, speed_mps: float) -> np.ndarray:
        """Return the acceleration per unit η at κ (cycle/m) and speed, (n_κ, n_points)."""
        return self.on(kappa)(speed_mps)


def inverted_band(kappa: np.ndarray) -> np.ndarray:
    """Return the weight (0..1) of each κ (cycle/m) in the per-window inversion."""
    lam = 1.0 / np.asarray(kappa, dtype=float)
    lo, hi = INVERTED_BAND_M
    x = np.clip(np.maximum(np.log(lo / lam), np.log(lam / hi)) / math.log(TAPER), 0.0, 1.0)
    return np.cos(0.5 * math.pi * x) ** 2


def band_gains(kappa: np.ndarray, spacing_m: float) -> dict[str, np.ndarray]:
    """Return, per band, the power gain of its zero-phase filter at κ (cycle/m): |B|⁴."""
    return {band: power ** 2 for band, power in _band_powers(kappa, spacing_m).items()}


def _band_powers(kappa: np.ndarray, spacing_m: float) -> dict[str, np.ndarray]:
    """
    Return, per band, |B|² of :func:`band_filter` at κ (cycle/m), in closed form.

    ``butter`` maps the analog Butterworth band-pass onto the grid by the bilinear transform
    with its edges prewarped, so at ω = 2πκΔ (rad/sample) |B|² = 1 / (1 + x^(2N)) with
    x = (Ω² − Ω₀²) / (ΔΩ Ω), Ω = 4 tan(ω/2), Ω₀² and ΔΩ the prewarped edges' product and
    difference: no polynomial to evaluate per bin (``sosfreqz`` over an hour's bins is
    most of a second, and rounds to 1e-11 near its narrow bands' poles).
    """
    omega = 4.0 * np.tan(math.pi * np.asarray(kappa, dtype=float) * spacing_m)
    out = {}
    for band, (lo, hi) in EN13848_BANDS_M.items():
        edges = 4.0 * np.tan(math.pi * spacing_m / np.array([hi, lo]))
        with np.errstate(divide='ignore', over='ignore'):
            x = (omega ** 2 - edges[0] * edges[1]) / ((edges[1] - edges[0]) * omega)
            out[band] = 1.0 / (1.0 + x ** (2 * FILTER_ORDER))
    return out


@dataclasses.dataclass
class StretchInverse:
    """
    The inversion of one stretch, on its chainage grid (n samples).

    ``eta`` is the estimate in ``INVERTED_BAND_M`` (invertible bins only), m. Per band, as
    the overlap-added window values at each sample: ``noise_var`` is the variance the sensor
    noise adds to the band-passed estimate (m², ∫gN dκ with g the band's power gain and N the
    estimate's noise density), ``observed`` the share of the band's prior (ORE) power in
    invertible bins, and ``noise_sq`` (∫(gN)² dκ) and ``cross`` (∫g²S N dκ / ∫gS dκ, S the
    prior) the integrals that the scatter of a variance estimated over a length needs.
    ``excluded`` lists, per window, its speed (m/s) and the wavelength intervals (m) of the
    inverted band it could not invert.
    """

    eta: np.ndarray
    noise_var: dict[str, np.ndarray]
    observed: dict[str, np.ndarray]
    noise_sq: dict[str, np.ndarray]
    cross: dict[str, np.ndarray]
    excluded: list[tuple[float, list[tuple[float, float]]]]


def _intervals(kappa: np.ndarray, bad: np.ndarray) -> list[tuple[float, float]]:
    """Return the wavelength intervals (m, short first) of the runs of ``bad`` bins."""
    flags = np.r_[False, bad, False].astype(np.int8)
    edges = np.flatnonzero(np.diff(flags))
    return [(float(1.0 / kappa[b - 1]), float(1.0 / kappa[a]))
            for a, b in zip(edges[0::2].tolist(), edges[1::2].tolist())]


def _solver(H: np.ndarray, v: float, noise_psd: np.ndarray, kappa: np.ndarray,
            prior: np.ndarray, gains: dict[str, np.ndarray], cutoff_hz: float, dk: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, dict[str, float]]]:
    """
    Return the least-squares solve of the points at speed ``v`` (m/s), per bin ``kappa``.

    ``H`` (bins, points) is the spatial response there. Returns the invertible bins, the
    weights conj(H)/N_p, their normaliser Σ|H_p|²/N_p, and per band the integrals of
    :class:`StretchInverse` (``prior`` the ORE density, ``gains`` the bands' power gains,
    ``dk`` the bin width in cycles/m).
    """
    weight = 1.0 / (noise_psd[None, :] * v)         # 1/N_p on the grid, per cycle/m
    r = np.sum(np.abs(H) ** 2 * weight, axis=1)
    good = (prior * r >= SNR_MIN) & (kappa * v <= cutoff_hz)
    values = {}
    for band, g in gains.items():
        band_prior = float(np.sum(prior * g))
        gn = g[good] / r[good]
        values[band] = {'noise_var': np.sum(gn) * dk,
                        'observed': np.sum(prior[good] * g[good]) / band_prior,
                        'noise_sq': np.sum(gn ** 2) * dk,
                        'cross': np.sum(g[good] * prior[good] * gn) / band_prior}
    return good, np.conj(H) * weight, r, values


def invert_stretch(accel: np.ndarray, speed: np.ndarray, spacing_m: float,
                   noise_psd: np.ndarray, cutoff_hz: float, response: SpatialResponse,
                   window: int) -> StretchInverse:
    """
    Invert one stretch: accelerations (n, points) and speed (n,) on a uniform chainage grid.

    ``noise_psd`` is each point's one-sided temporal noise density ((m/s²)²/Hz), ``cutoff_hz``
    the anti-alias low-pass applied before the grid, ``window`` the window length (samples,
    even). See the module docstring.
    """
    n, points = accel.shape
    hop = window // 2
    taper = 0.5 - 0.5 * np.cos(2.0 * math.pi * np.arange(window) / window)  # periodic Hann
    nfft = 2 * window
    kappa_all = np.fft.rfftfreq(nfft, spacing_m)
    lo, hi = INVERTED_BAND_M
    use = np.flatnonzero((kappa_all > 1.0 / (TAPER * hi)) & (kappa_all < TAPER / lo))
    kappa = kappa_all[use]
    keep = inverted_band(kappa)
    dk = 1.0 / (nfft * spacing_m)
    prior = prior_density(kappa)
    gains = band_gains(kappa, spacing_m)
    out = np.zeros(n + 3 * window)
    names = [(name, b) for name in ('noise_var', 'observed', 'noise_sq', 'cross') for b in BANDS]
    sums = np.zeros((len(names), n + 3 * window))   # a row per (integral, band)
    excluded = []
    response_at, v_last = response.on(kappa), math.nan
    for start in range(-hop, n, hop):
        a, b = max(start, 0), min(start + window, n)
        if b <= a:
            continue
        w = taper[a - start:b - start]
        v = float(np.sum(w * speed[a:b]) / np.sum(w))
        seg = accel[a:b] - (w @ accel[a:b]) / np.sum(w)
        padded = np.zeros((nfft, points))
        padded[hop + a - start:hop + b - start] = w[:, None] * seg
        spectrum = np.fft.rfft(padded, axis=0)[use]
        if v != v_last:    # whole windows of one speed share all but their spectrum
            v_last = v
            good, solve, r, values = _solver(response_at(v), v, noise_psd, kappa, prior,
                                             gains, cutoff_hz, dk)
            intervals = _intervals(kappa, ~good)
            column = np.array([[float(values[b][name])] for name, b in names])
        estimate = np.zeros(kappa_all.size, complex)
        with np.errstate(divide='ignore', invalid='ignore'):
            estimate[use] = np.where(good, keep * np.sum(solve * spectrum, axis=1) / r, 0.0)
        at = start - hop + window                              # out index of padded[0]
        out[at:at + nfft] += np.fft.irfft(estimate, nfft)
        sums[:, a + window:b + window] += w * column
        excluded.append((v, intervals))
    inner = slice(window, window + n)
    integrals: dict[str, dict[str, np.ndarray]] = {}
    for (name, band), row in zip(names, sums):
        integrals.setdefault(name, {})[band] = row[inner]
    return StretchInverse(out[inner], **integrals, excluded=excluded)


def band_filter(band: str, spacing_m: float) -> np.ndarray:
    """
    Return the band's filter (second-order sections) on a grid of ``spacing_m``.

    A Butterworth band-pass of order ``FILTER_ORDER`` between the band's wavelength limits,
    applied forward and backward (zero phase, |B|²): unlike an ideal filter, whose 1/x tails
    make a section's value depend on the record kilometres away, its response decays within
    a few of the band's longest wavelengths.
    """
    lo, hi = EN13848_BANDS_M[band]
    return scipy.signal.butter(FILTER_ORDER, [1.0 / hi, 1.0 / lo], btype='bandpass',
                               fs=1.0 / spacing_m, output='sos')


def band_pass(eta: np.ndarray, spacing_m: float) -> dict[str, np.ndarray]:
    """Return η split into the EN 13848-1 bands (:func:`band_filter`, zero-padded stretch)."""
    n = eta.size
    pad = int(math.ceil(FILTER_REACH * OUTPUT_BAND_M[1] / spacing_m))
    nfft = scipy.fft.next_fast_len(n + 2 * pad, real=True)
    spectrum = np.fft.rfft(np.r_[np.zeros(pad), eta], nfft)
    kappa = np.fft.rfftfreq(nfft, spacing_m)
    return {band: np.fft.irfft(spectrum * power, nfft)[pad:pad + n]
            for band, power in _band_powers(kappa, spacing_m).items()}


def response_ratio(model: SpatialResponse, true: SpatialResponse, speed_mps: float,
                   noise_psd: np.ndarray, kappa: np.ndarray,
                   spacing_m: float) -> dict[str, float]:
    """
    Return, per band, the std the inversion with ``model`` reads when ``true`` is the vehicle.

    As a ratio to the true std on an ORE-shaped track: the estimate is E·T(κ) with
    T = Σ_p H_m,p* H_t,p / N_p / r_m, so the band's variance scales by the prior-weighted mean
    of |T|² over its invertible bins.
    """
    Hm, Ht = model(kappa, speed_mps), true(kappa, speed_mps)
    weight = 1.0 / noise_psd[None, :]
    r = np.sum(np.abs(Hm) ** 2 * weight, axis=1) / speed_mps
    T = np.sum(np.conj(Hm) * Ht * weight, axis=1) / speed_mps / r
    prior = prior_density(kappa)
    good = prior * r >= SNR_MIN
    weight = {band: np.where(good, prior * g, 0.0)
              for band, g in band_gains(kappa, spacing_m).items()}
    return {band: float(np.sqrt(np.sum(np.abs(T) ** 2 * w) / np.sum(w))) if np.any(w > 0)
            else math.nan for band, w in weight.items()}
