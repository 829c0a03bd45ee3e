"""
Track profiles that do not end: a synthetic profile extended seamlessly, served by chainage.

A simulated run longer than its track must not run off its end into zero excitation.
:class:`ExtendedProfile` continues a synthetic profile for as long as it is asked: realisation
0 is exactly :func:`synthesize_profile` with the given seed; realisation j ≥ 1 is another
independent realisation of the same spectrum and band, seeded from (seed, j), so the
extension is reproducible. Realisation j starts ``crossfade_m`` before realisation j − 1 ends
and the two are blended over that overlap with power-complementary weights cos θ and sin θ
(θ from 0 to π/2): two independent profiles of one spectrum blended so keep the variance
exactly and the spectrum to within the slow modulation of the weights (a correlation factor
cos(π/2·τ/crossfade) at lag τ, 0.99 at the 200-m longest default wavelength over 2 km). There
is no step and no repetition. The first ``length_m − crossfade_m`` metres are the bounded profile
(:func:`synthesize_profile`) sample for sample.

:class:`ProfileStream` serves any profile (an extended one, or fixed arrays such as a survey
file, which end) to a publisher by global sample index, extending ahead and trimming behind so
that memory stays bounded on a run of any length.
"""

from __future__ import annotations

import math

import numpy as np

from ride_vibration.errors import RideVibrationError
from ride_vibration.track.profile import synthesize_profile
from ride_vibration.track.spectra import TrackSpectrum

#: Default overlap of consecutive realisations, m (ten times the longest default wavelength).
DEFAULT_CROSSFADE_M = 2000.0


class ExtendedProfile:
    """A seeded synthetic profile of unbounded length (see the module docstring)."""

    def __init__(self, spectrum: TrackSpectrum, length_m: float, spacing_m: float, seed: int,
                 wavelength_band_m: tuple[float, float] | None = None, start_m: float = 0.0,
                 crossfade_m: float = DEFAULT_CROSSFADE_M) -> None:
        """
        Take the arguments of :func:`synthesize_profile`; ``length_m`` is one realisation's.

        ``crossfade_m`` (m) must be at most half a realisation.
        """
        self._args = (spectrum, float(length_m), float(spacing_m))
        self._band = wavelength_band_m
        self._seed = seed
        self.start_m = float(start_m)
        self.spacing_m = float(spacing_m)
        first = self._realisation(0)  # validates every argument
        self._chunk = first.size
        fade = round(float(crossfade_m) / self.spacing_m) if math.isfinite(crossfade_m) else -1
        if not 1 <= fade <= self._chunk // 2:
            raise RideVibrationError(f'crossfade_m must be one sample to half of length_m '
                                     f'({length_m:g} m), got {crossfade_m!r}')
        self._fade = fade
        self._stride = self._chunk - fade
        self._cache = {0: first}
        theta = 0.5 * math.pi * (np.arange(fade) + 0.5) / fade
        self._w_old, self._w_new = np.cos(theta), np.sin(theta)

    @property
    def end_m(self) -> float:
        """Return the end of the profile: infinite."""
        return math.inf

    def _realisation(self, j: int) -> np.ndarray:
        seed = self._seed if j == 0 else int(np.random.SeedSequence(
            (int(self._seed), j)).generate_state(1)[0])
        spectrum, length, spacing = self._args
        return synthesize_profile(spectrum, length, spacing, seed,
                                  wavelength_band_m=self._band)[1]

    def _get(self, j: int) -> np.ndarray:
        if j not in self._cache:
            if len(self._cache) > 2:
                del self._cache[min(self._cache)]
            self._cache[j] = self._realisation(j)
        return self._cache[j]

    def eta(self, i0: int, i1: int) -> np.ndarray:
        """Return η (m) of the global samples i0 ≤ i < i1 (chainage start_m + i·spacing_m)."""
        if i0 < 0 or i1 < i0:
            raise RideVibrationError(f'bad sample range {i0}..{i1}')
        out = np.empty(i1 - i0)
        i = i0
        while i < i1:
            j, local = divmod(i, self._stride)
            if j > 0 and local < self._fade:
                stop = min(i1, i + self._fade - local)
                n = stop - i
                old = self._get(j - 1)[self._stride + local:self._stride + local + n]
                new = self._get(j)[local:local + n]
                out[i - i0:stop - i0] = (self._w_old[local:local + n] * old
                                         + self._w_new[local:local + n] * new)
            else:
                stop = min(i1, (j + 1) * self._stride)
                out[i - i0:stop - i0] = self._get(j)[local:local + stop - i]
            i = stop
        return out


class FixedProfile:
    """A profile of given samples (a survey file, a bounded synthetic track): it ends."""

    def __init__(self, chainage_m: np.ndarray, eta_m: np.ndarray) -> None:
        """Keep the samples (chainage increasing, m; η, m)."""
        self.chainage = np.asarray(chainage_m, dtype=float)
        self.values = np.asarray(eta_m, dtype=float)
        if self.chainage.shape != self.values.shape or self.chainage.size == 0:
            raise RideVibrationError('a profile needs as many chainages as η values, at least one')
        self.start_m = float(self.chainage[0])

    @property
    def end_m(self) -> float:
        """Return the chainage of the last sample, m."""
        return float(self.chainage[-1])


class ProfileStream:
    """
    A profile served by global sample index: extended ahead on demand, trimmed behind.

    ``index_after(x)`` is the number of samples with chainage ≤ x (as searchsorted 'right' on
    the whole profile), ``index_from(x)`` of those < x; ``samples(i0, i1)`` returns them.
    """

    #: Samples generated per extension.
    BLOCK = 1 << 16

    def __init__(self, source: ExtendedProfile | FixedProfile) -> None:
        """Serve ``source``."""
        self.source = source
        self._base = 0
        if isinstance(source, FixedProfile):
            self._x, self._z = source.chainage, source.values
        else:
            self._x, self._z = np.empty(0), np.empty(0)

    @property
    def end_m(self) -> float:
        """Return where the profile ends, m (infinite for an extended one)."""
        return self.source.end_m

    @property
    def bounded(self) -> bool:
        """Return whether the profile ends."""
        return math.isfinite(self.source.end_m)

    def _extend(self, x: float) -> None:
        """Generate samples until the stored ones reach past chainage ``x``."""
        if self.bounded:
            return
        src = self.source
        while not self._x.size or self._x[-1] <= x:
            i0 = self._base + self._x.size
            i1 = i0 + self.BLOCK
            self._x = np.concatenate((self._x, src.start_m + src.spacing_m * np.arange(i0, i1)))
            self._z = np.concatenate((self._z, src.eta(i0, i1)))

    def index_after(self, x: float) -> int:
        """Return the global index of the first sample with chainage > x."""
        self._extend(x)
        return self._base + int(np.searchsorted(self._x, x, 'right'))

    def index_from(self, x: float) -> int:
        """Return the global index of the first sample with chainage ≥ x."""
        self._extend(x)
        return self._base + int(np.searchsorted(self._x, x, 'left'))

    def samples(self, i0: int, i1: int) -> tuple[np.ndarray, np.ndarray]:
        """Return (chainage, η) of the global samples i0 ≤ i < i1 (those still stored)."""
        lo, hi = max(i0 - self._base, 0), max(i1 - self._base, 0)
        return self._x[lo:hi], self._z[lo:hi]

    def discard_before(self, x: float) -> None:
        """Forget the samples behind chainage ``x`` (an extended profile only)."""
        if self.bounded:
            return
        drop = int(np.searchsorted(self._x, x, 'left'))
        if drop > self.BLOCK:  # compact rarely: a copy per block of samples behind
            self._x, self._z = self._x[drop:].copy(), self._z[drop:].copy()
            self._base += drop
