"""
Synthetic track profiles from a spectrum, and the chainage buffer that feeds the axles (eq 2).

A profile is η(x), the vertical irregularity (longitudinal level, m, up positive) against track
chainage x (m). The train runs towards increasing chainage; axle 1 leads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft
from numpy.typing import ArrayLike

from ride_vibration.errors import RideVibrationError
from ride_vibration.track.spectra import TrackSpectrum

# Wavelengths 0.5-200 m: a wavelength λ excites f = V/λ, so this band holds the model's
# 0.5-30 Hz band at every speed from 15 m/s (54 km/h: 30 Hz at 0.5 m) to 100 m/s (360 km/h:
# 0.5 Hz at 200 m). Shorter wavelengths excite only the wheelset and rail modes (45, 500 Hz);
# longer ones pass quasi-statically below 0.5 Hz but would dominate var(η).
DEFAULT_WAVELENGTH_BAND_M = (0.5, 200.0)

# Refuse profiles whose arrays would not fit comfortably in memory (8 bytes a sample each).
MAX_SAMPLES = 50_000_000

# Two chainages closer than this (1 µm) are one point of the profile buffer.
SAME_CHAINAGE_M = 1.0e-6


@dataclass(frozen=True)
class HarmonicLines:
    """
    The cosines η(x) = Σ a_k·cos(Ω_k·(x − x_0) + φ_k) that make a synthetic profile.

    Ω_k = k·ΔΩ (k = index) lie on the uniform grid ΔΩ = 2π/(n_grid·spacing_m) that an inverse
    FFT of n_grid points sums exactly (the profile repeats after n_grid·spacing_m > its length).
    """

    index: np.ndarray
    amplitude: np.ndarray
    phase: np.ndarray
    n_grid: int
    spacing_m: float

    @property
    def wavenumber(self) -> np.ndarray:
        """Return Ω_k = k·ΔΩ in rad/m."""
        return self.index * (2.0 * math.pi / (self.n_grid * self.spacing_m))

    @property
    def variance(self) -> float:
        """Return Σ a_k²/2, the variance of η over one period of the grid."""
        return float(0.5 * np.sum(self.amplitude ** 2))


def harmonic_lines(spectrum: TrackSpectrum, length_m: float, spacing_m: float, seed: int,
                   wavelength_band_m: tuple[float, float] | None = None,
                   wavenumber_band: tuple[float, float] | None = None) -> HarmonicLines:
    """
    Return the harmonic lines of a profile (see synthesize_profile for the arguments).

    Line k carries the exact share of the variance of its grid cell
    [Ω_k − ΔΩ/2, Ω_k + ΔΩ/2] ∩ band, a_k = √(2·∫_cell S dΩ) ≈ √(2·S(Ω_k)·ΔΩ): a cosine of
    amplitude a has variance a²/2, so Σ a_k²/2 is exactly ∫S dΩ over the band (S one-sided),
    even where the FRA spectra rise steeply at low Ω. Phases are uniform on [0, 2π) from
    numpy's default_rng(seed), so one seed gives one profile.
    """
    if not isinstance(spectrum, TrackSpectrum):
        raise RideVibrationError(
            f'spectrum must be a TrackSpectrum (see track_spectrum()), got {type(spectrum)}')
    length = _positive(length_m, 'profile length_m')
    spacing = _positive(spacing_m, 'profile spacing_m')
    n_samples = _sample_count(length, spacing)
    lo, hi = _wavenumber_band(wavelength_band_m, wavenumber_band, length, spacing)
    rng = np.random.default_rng(_seed(seed))
    n_grid = _odd_fast_length(n_samples)
    d_omega = 2.0 * math.pi / (n_grid * spacing)
    # An odd grid has no Nyquist line: cells k = 1 .. (n_grid-1)/2 tile [ΔΩ/2, π/spacing].
    k_lo = max(1, math.floor(lo / d_omega + 0.5))
    k_hi = min((n_grid - 1) // 2, math.ceil(hi / d_omega - 0.5))
    k = np.arange(k_lo, k_hi + 1)
    cell_lo = np.maximum(lo, (k - 0.5) * d_omega)
    cell_hi = np.minimum(hi, (k + 0.5) * d_omega)
    keep = cell_hi > cell_lo
    k, cell_lo, cell_hi = k[keep], cell_lo[keep], cell_hi[keep]
    amplitude = np.sqrt(2.0 * spectrum.variance(cell_lo, cell_hi))
    phase = rng.uniform(0.0, 2.0 * math.pi, size=k.size)
    return HarmonicLines(k, amplitude, phase, n_grid, spacing)


def synthesize_profile(spectrum: TrackSpectrum, length_m: float, spacing_m: float, seed: int,
                       wavelength_band_m: tuple[float, float] | None = None,
                       wavenumber_band: tuple[float, float] | None = None,
                       start_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (chainage, η) in m: a seeded random profile whose one-sided PSD is S in a band.

    Harmonic superposition with random phases (docs/comfort-notes.md), summed by one inverse real
    FFT: 10 km at 0.05 m takes a few tens of ms. Chainage runs from start_m in steps of
    spacing_m up to start_m + length_m. The band is either wavelength_band_m = (λ_min, λ_max)
    in m or wavenumber_band = (Ω_min, Ω_max) in rad/m, never both; by default wavelengths
    DEFAULT_WAVELENGTH_BAND_M = 0.5-200 m (0.5-30 Hz at 54-360 km/h, f = V/λ). It must lie
    inside Nyquist (λ_min ≥ 2·spacing) and within the profile (λ_max ≤ length), and it must
    have a lower cut-off: S of the FRA classes diverges as Ω → 0. var(η) is then ∫S dΩ over
    the band (spectrum.variance); the same seed and arguments give the same profile.
    """
    lines = harmonic_lines(spectrum, length_m, spacing_m, seed, wavelength_band_m,
                           wavenumber_band)
    start = float(start_m)
    if not math.isfinite(start):
        raise RideVibrationError(f'profile start_m must be finite, got {start_m!r}')
    n_samples = _sample_count(float(length_m), lines.spacing_m)
    coeffs = np.zeros(lines.n_grid // 2 + 1, dtype=complex)
    coeffs[lines.index] = 0.5 * lines.n_grid * lines.amplitude * np.exp(1j * lines.phase)
    eta = scipy.fft.irfft(coeffs, n=lines.n_grid)[:n_samples]
    chainage = start + lines.spacing_m * np.arange(n_samples)
    return chainage, eta


def axle_offsets(a_c: float, a_b: float) -> np.ndarray:
    """
    Return the chainage offsets (m) of axles 1-4 from the carbody centre, eq 2.

    [a_c + a_b, a_c − a_b, −a_c + a_b, −a_c − a_b] with a_c half the bogie-centre distance and
    a_b half the bogie wheelbase: axle 1 leads, the train running towards increasing chainage.
    """
    half_base = _positive(a_c, 'a_c (half bogie-centre distance, m)')
    half_wheelbase = _positive(a_b, 'a_b (half bogie wheelbase, m)')
    if half_wheelbase >= half_base:
        raise RideVibrationError(
            f'a_b = {a_b!r} m must be smaller than a_c = {a_c!r} m: the two bogies overlap')
    return np.array([half_base + half_wheelbase, half_base - half_wheelbase,
                     -half_base + half_wheelbase, -half_base - half_wheelbase])


@dataclass(frozen=True)
class AddResult:
    """What ProfileBuffer.add did with one block: received = accepted + rejected."""

    received: int
    accepted: int  # stored; includes the replacements
    replaced: int  # accepted samples that replaced a stored one at the same chainage
    non_finite: int  # rejected: chainage or η NaN/inf
    duplicate: int  # rejected: a later sample of the same block had the same chainage
    behind: int  # rejected: chainage behind the last discard_before() limit
    dropped: int  # samples (stored or just accepted) removed from the rear for max_length_m
    absurd: int = 0  # rejected: |η| above max_abs_eta_m
    ahead: int = 0  # rejected: chainage beyond the refuse_beyond() limit

    @property
    def rejected(self) -> int:
        """Return the number of samples not stored (non-finite, absurd, duplicate, ...)."""
        return self.non_finite + self.absurd + self.duplicate + self.behind + self.ahead


class ProfileBuffer:
    """
    A chainage-indexed store of (chainage, η) samples that answers η under each axle.

    Samples may arrive in blocks of any size, in any order, and ahead of the train; they are
    kept as sorted numpy arrays (no per-sample Python loops: add() sorts only the new block and
    the stored samples it overlaps, then copies the n stored ones, O(m log m + n)). Rules:

    - η between two samples is linearly interpolated, if they are at most max_gap_m apart.
    - A point outside the stored span, or inside a wider gap, gets η = 0 and covered = False:
      zero excitation, flagged. A query exactly at a stored sample is covered.
    - Re-sent overlapping segments: a sample within SAME_CHAINAGE_M (1 µm) of a stored one
      replaces its value (the newer wins; counted as replaced). Within one block, of samples
      that close the last in the array wins; the others count as duplicate. A re-sent
      segment sampled at other chainages interleaves with the stored samples instead.
    - With resolution_m, samples in one resolution cell (floor(x / resolution_m)) merge the
      same way: at most one sample per cell is kept, so the number stored is bounded by the
      span over the resolution (plus one), whatever the input (a dense or scattered cloud
      cannot grow memory). Samples at least resolution_m apart never merge.
    - Non-finite samples and samples behind the discard_before() limit are rejected and
      counted; add() never raises for bad telemetry.
    - With max_length_m, samples more than max_length_m behind the foremost one are dropped
      (the train runs towards increasing chainage).
    """

    def __init__(self, max_gap_m: float = 1.0, max_length_m: float | None = None,
                 max_abs_eta_m: float | None = None, resolution_m: float | None = None) -> None:
        """
        Create an empty buffer; max_gap_m (m) is the widest gap still interpolated.

        Samples with |η| above max_abs_eta_m (m), if given, are refused as absurd (corrupt);
        samples within one resolution_m cell (m), if given, merge (the newest kept).
        """
        self._max_gap = _positive(max_gap_m, 'max_gap_m')
        self._resolution = (None if resolution_m is None
                            else _positive(resolution_m, 'resolution_m'))
        self._max_abs_eta = (math.inf if max_abs_eta_m is None
                             else _positive(max_abs_eta_m, 'max_abs_eta_m'))
        self._max_length = (None if max_length_m is None
                            else _positive(max_length_m, 'max_length_m'))
        self.clear()

    @property
    def max_gap_m(self) -> float:
        """Return the widest gap (m) across which η is still interpolated."""
        return self._max_gap

    @property
    def max_length_m(self) -> float | None:
        """Return the longest span (m) kept, or None for no limit."""
        return self._max_length

    def __len__(self) -> int:
        """Return the number of stored samples."""
        return int(self._x.size)

    def clear(self) -> None:
        """Forget every sample and the discard limit (e.g. after a clock jump back)."""
        self._x = np.empty(0)
        self._z = np.empty(0)
        self._floor = -math.inf
        self._ceiling = math.inf
        self._gaps: tuple[np.ndarray, np.ndarray] | None = None

    def add(self, chainage: ArrayLike, eta: ArrayLike) -> AddResult:
        """
        Store a block of samples (chainage m, η m) and return what was accepted and why not.

        chainage and eta must have the same length (a caller error raises); bad values in
        them never raise, they are counted in the result.
        """
        x = np.atleast_1d(np.asarray(chainage, dtype=float))
        z = np.atleast_1d(np.asarray(eta, dtype=float))
        if x.ndim != 1 or x.shape != z.shape:
            raise RideVibrationError(
                f'chainage and eta must be 1-D and of one length, got shapes {x.shape} '
                f'and {z.shape}')
        finite = np.isfinite(x) & np.isfinite(z)
        sane = finite & (np.abs(z) <= self._max_abs_eta)
        within = sane & (x <= self._ceiling)
        fresh = within & (x >= self._floor)
        new_x, new_z = x[fresh], z[fresh]
        accepted = replaced = 0
        if new_x.size:
            # Only stored samples within SAME_CHAINAGE_M (or a resolution cell) of the
            # block's span can merge with it, so the rest is only copied.
            margin = max(SAME_CHAINAGE_M, self._resolution or 0.0)
            i0 = int(np.searchsorted(self._x, new_x.min() - margin, 'left'))
            i1 = int(np.searchsorted(self._x, new_x.max() + margin, 'right'))
            n_old = i1 - i0
            seg_x = np.concatenate((self._x[i0:i1], new_x))
            seg_z = np.concatenate((self._z[i0:i1], new_z))
            # Points closer than SAME_CHAINAGE_M (or in one resolution cell) form a group;
            # the latest arrival (the highest index: stored first, then the block) wins.
            order = np.argsort(seg_x, kind='stable')
            sorted_x = seg_x[order]
            apart = np.diff(sorted_x) > SAME_CHAINAGE_M
            if self._resolution is not None:
                cell = np.floor(sorted_x / self._resolution)
                apart &= np.diff(cell) != 0
            starts = np.flatnonzero(np.r_[True, apart])
            winner = np.maximum.reduceat(order, starts)
            new_winner = winner >= n_old
            accepted = int(np.count_nonzero(new_winner))
            replaced = int(np.count_nonzero(
                new_winner & (np.minimum.reduceat(order, starts) < n_old)))
            self._x = np.concatenate((self._x[:i0], seg_x[winner], self._x[i1:]))
            self._z = np.concatenate((self._z[:i0], seg_z[winner], self._z[i1:]))
        dropped = 0
        if self._max_length is not None and self._x.size:
            dropped = int(np.searchsorted(self._x, self._x[-1] - self._max_length, 'left'))
            if dropped:
                self._x, self._z = self._x[dropped:].copy(), self._z[dropped:].copy()
        self._gaps = None
        return AddResult(
            received=int(x.size), accepted=accepted, replaced=replaced,
            non_finite=int(np.count_nonzero(~finite)), duplicate=int(new_x.size) - accepted,
            behind=int(np.count_nonzero(within & ~fresh)), dropped=dropped,
            absurd=int(np.count_nonzero(finite & ~sane)),
            ahead=int(np.count_nonzero(sane & ~within)))

    def sample(self, chainage: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """
        Return (η m, covered) at chainages (m), any shape: interpolated, or 0 if not covered.

        Not covered: outside the stored span, inside a gap wider than max_gap_m, or NaN.
        """
        q = np.asarray(chainage, dtype=float)
        flat = q.ravel()
        if self._x.size == 0:
            return np.zeros(q.shape)[()], np.zeros(q.shape, dtype=bool)[()]
        left = np.searchsorted(self._x, flat, 'right') - 1
        safe = np.clip(left, 0, self._x.size - 1)
        in_span = (left >= 0) & (flat <= self._x[-1])
        right_ok, _ = self._gap_index()
        covered = in_span & ((self._x[safe] == flat) | right_ok[safe])
        eta = np.where(covered, np.interp(flat, self._x, self._z), 0.0)
        return eta.reshape(q.shape)[()], covered.reshape(q.shape)[()]

    def axle_inputs(self, s_center: ArrayLike,
                    offsets: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """
        Return (η, covered) of shape (..., 4) under the axles at carbody-centre chainage(s).

        offsets are the four axle offsets of eq 2 (axle_offsets()); s_center is one chainage
        or an array of them (e.g. one per model step), giving shape (4,) or (n, 4).
        """
        off = np.asarray(offsets, dtype=float)
        if off.shape != (4,) or not np.all(np.isfinite(off)):
            raise RideVibrationError(
                f'offsets must be four finite axle offsets (eq 2), got {offsets!r}')
        return self.sample(np.asarray(s_center, dtype=float)[..., np.newaxis] + off)

    def coverage(self) -> tuple[float, float] | None:
        """Return (first, last) stored chainage in m, or None when empty; gaps may lie inside."""
        if self._x.size == 0:
            return None
        return float(self._x[0]), float(self._x[-1])

    def ahead_of(self, chainage: float) -> float:
        """Return the metres of gap-free coverage ahead of a chainage (0 where not covered)."""
        c = float(chainage)
        if not self.sample(c)[1]:
            return 0.0
        i = int(np.searchsorted(self._x, c, 'right')) - 1
        _, breaks = self._gap_index()
        end = breaks[np.searchsorted(breaks, i, 'left')]
        return float(self._x[end] - c)

    def discard_before(self, chainage: float) -> int:
        """
        Drop samples behind a chainage (m) and refuse later ones there; return how many.

        The sample at or just before the chainage is kept, so η at and ahead of it is
        unchanged. Samples arriving behind the chainage count as behind until a later call
        moves the limit (or clear()).
        """
        c = float(chainage)
        if not math.isfinite(c):
            raise RideVibrationError(f'discard_before needs a finite chainage, got {chainage!r}')
        self._floor = c
        cut = max(0, int(np.searchsorted(self._x, c, 'right')) - 1)
        if cut:
            # A view is free; copy (freeing the memory behind) only once the part cut away
            # outweighs what is kept, so that a long look-ahead is not copied every tick.
            compact = 2 * cut > self._x.size
            self._x, self._z = self._x[cut:], self._z[cut:]
            if compact:
                self._x, self._z = self._x.copy(), self._z.copy()
            self._gaps = None
        return cut

    def refuse_beyond(self, chainage: float) -> None:
        """
        Refuse samples ahead of a chainage (m) from now on (counted as ahead).

        One wild chainage (a corrupt message) would otherwise become the front of the buffer
        and, with max_length_m, trim every real sample behind it.
        """
        c = float(chainage)
        if math.isnan(c):
            raise RideVibrationError('refuse_beyond needs a chainage, got NaN')
        self._ceiling = c

    def _gap_index(self) -> tuple[np.ndarray, np.ndarray]:
        """
        Return (right_ok, breaks): may sample i be interpolated to i + 1, and where not.

        Computed on the first query after a change, so bursts of small adds stay cheap.
        """
        if self._gaps is None:
            right_ok = np.append(np.diff(self._x) <= self._max_gap, False)
            self._gaps = right_ok, np.flatnonzero(~right_ok)
        return self._gaps


def _positive(value: float, what: str) -> float:
    """Return value as a float, or raise unless it is positive and finite."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise RideVibrationError(f'{what} must be a number, got {value!r}') from None
    if not (math.isfinite(number) and number > 0.0):
        raise RideVibrationError(f'{what} must be positive and finite, got {value!r}')
    return number


def _seed(seed: int) -> int:
    """Return the seed, refusing anything but a non-negative integer (reproducibility)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise RideVibrationError(f'seed must be a non-negative integer, got {seed!r}')
    return int(seed)


def _sample_count(length: float, spacing: float) -> int:
    """Return the number of samples from 0 to length at spacing, or raise if absurd."""
    count = math.floor(length / spacing * (1.0 + 1e-12)) + 1
    if count > MAX_SAMPLES:
        raise RideVibrationError(
            f'a profile of {length:g} m at {spacing:g} m spacing has {count} samples, more '
            f'than {MAX_SAMPLES}: use a shorter profile or a coarser spacing')
    return count


def _wavenumber_band(wavelength_band_m: tuple[float, float] | None,
                     wavenumber_band: tuple[float, float] | None,
                     length: float, spacing: float) -> tuple[float, float]:
    """Return the synthesis band (Ω_min, Ω_max) in rad/m, checked against Nyquist and length."""
    if wavelength_band_m is not None and wavenumber_band is not None:
        raise RideVibrationError('give either wavelength_band_m or wavenumber_band, not both')
    if wavenumber_band is None:
        lam_min, lam_max = _pair(wavelength_band_m or DEFAULT_WAVELENGTH_BAND_M,
                                 'wavelength_band_m (m)')
        lo, hi = 2.0 * math.pi / lam_max, 2.0 * math.pi / lam_min
    else:
        lo, hi = _pair(wavenumber_band, 'wavenumber_band (rad/m)')
    nyquist = math.pi / spacing
    if hi > nyquist * (1.0 + 1e-12):
        raise RideVibrationError(
            f'the band reaches {hi:.6g} rad/m (wavelength {2 * math.pi / hi:.6g} m), beyond '
            f'the Nyquist wavenumber {nyquist:.6g} rad/m of {spacing:g} m spacing: the shortest '
            f'wavelength needs at least two samples, use spacing <= {math.pi / hi:.6g} m')
    longest = 2.0 * math.pi / lo
    if longest > length * (1.0 + 1e-12):
        raise RideVibrationError(
            f'the band starts at {lo:.6g} rad/m (wavelength {longest:.6g} m), longer than the '
            f'{length:g} m profile: use a longer profile or a shorter longest wavelength')
    return lo, min(hi, nyquist)


def _pair(band: tuple[float, float], what: str) -> tuple[float, float]:
    """Return a band (lo, hi) as floats with 0 < lo < hi < inf, or raise naming it."""
    try:
        lo, hi = (float(v) for v in band)
    except (TypeError, ValueError):
        raise RideVibrationError(f'{what} must be a pair (min, max), got {band!r}') from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
        raise RideVibrationError(f'{what} must satisfy 0 < min < max < inf, got {band!r}')
    return lo, hi


def _odd_fast_length(n: int) -> int:
    """Return the smallest odd FFT-friendly length ≥ n (odd: the grid has no Nyquist line)."""
    m = scipy.fft.next_fast_len(n)  # 2, 3, 5, 7, 11-smooth: odd ones lie close above n
    while m % 2 == 0:
        m = scipy.fft.next_fast_len(m + 1)
    return m
