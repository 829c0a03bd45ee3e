"""
One IMU onto the node's output grid, message by message, anti-aliased.

Onto the model's output grid t_j = t0 + j/output_rate (the stamps of
``carbody/accel/*``): an IMU faster than the grid is low-passed first by a causal Butterworth
(``ANTI_ALIAS_ORDER``, corner ``ANTI_ALIAS_FRACTION`` of the output rate; over 40 dB down
where it would fold below 80 Hz), its state kept across messages, then linearly interpolated
at the grid stamps (jitter costs nothing at the comfort and suspension frequencies; the
interpolation loses at most 1 - cos(π f / rate): < 0.2 % below 10.5 Hz, 2 % at 40 Hz
from 500 Hz). The filter delays by a few ms, which neither the comfort indices nor the band
energies of the health monitor see. A gap longer than ``GAP_INTERVALS`` intervals restarts
the filter and leaves the grid stamps inside it without a value (counted, Event.IMU_GAP).
"""

from __future__ import annotations

import numpy as np
import scipy.signal

from ride_vibration.units import NS

#: Anti-alias low-pass: order and corner as a fraction of the output rate.
ANTI_ALIAS_ORDER = 12
ANTI_ALIAS_FRACTION = 0.4
#: An IMU up to this much faster than the grid is interpolated without the low-pass.
NO_FILTER_MARGIN = 1.01
#: A silence longer than this many sample intervals is a gap (filter restarted).
GAP_INTERVALS = 10


class StreamingResampler:
    """
    One sensor onto the output grid, message by message (anti-aliased, see the module).

    ``push`` returns the grid indices j and values of the grid stamps the samples reached.
    """

    def __init__(self, rate_hz: float, output_rate: int, t0_ns: int) -> None:
        """Design the low-pass for ``rate_hz`` (none if the IMU is not faster than the grid)."""
        self.rate_hz, self.output_rate, self.t0_ns = float(rate_hz), int(output_rate), t0_ns
        self._sos = (scipy.signal.butter(ANTI_ALIAS_ORDER, ANTI_ALIAS_FRACTION * output_rate,
                                         fs=rate_hz, output='sos')
                     if rate_hz > NO_FILTER_MARGIN * output_rate else None)
        self._gap_ns = int(GAP_INTERVALS * NS / rate_hz)
        self._zi: np.ndarray | None = None
        self._last: tuple[int, float] | None = None
        self._next_j = 0

    def _filter(self, z: np.ndarray) -> np.ndarray:
        if self._sos is None:
            return z
        if self._zi is None:  # start in the steady state of the first value (no transient)
            self._zi = scipy.signal.sosfilt_zi(self._sos) * z[0]
        y, self._zi = scipy.signal.sosfilt(self._sos, z, zi=self._zi)
        return y

    def push(self, stamps_ns: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """Take samples (stamps increasing); return (grid j, values, whether a gap preceded)."""
        gap = self._last is not None and int(stamps_ns[0]) - self._last[0] > self._gap_ns
        if gap:
            self._zi, self._last = None, None
        y = self._filter(np.asarray(z, dtype=float))
        t = np.asarray(stamps_ns, dtype=np.int64)
        if self._last is not None:
            t = np.concatenate(([self._last[0]], t))
            y = np.concatenate(([self._last[1]], y))
        self._last = (int(t[-1]), float(y[-1]))
        out = self.output_rate
        first = max(self._next_j, -((-(int(t[0]) - self.t0_ns) * out) // NS))
        last = ((int(t[-1]) - self.t0_ns) * out) // NS
        if last < first:
            return np.zeros(0, np.int64), np.zeros(0), gap
        j = np.arange(first, last + 1, dtype=np.int64)
        grid = self.t0_ns + (j * NS) // out
        inside = (grid >= t[0]) & (grid <= t[-1])
        j, grid = j[inside], grid[inside]
        if j.size:
            self._next_j = int(j[-1]) + 1
        values = np.interp((grid - t[0]).astype(float), (t - t[0]).astype(float), y)
        return j, values, gap
