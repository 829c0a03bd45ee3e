"""
Profile samples queued on their way into the profile buffer: one update per few ticks.

Each buffer update copies the stored span, so the samples of many messages go in together:
when ``MAX_PENDING_PROFILE`` are queued, when they have waited ``PROFILE_FLUSH_NS``, or as
soon as one lies within reach of the leading axle.
"""

from __future__ import annotations

import numpy as np

from ride_vibration.units import NS

#: Queued profile samples are moved into the buffer at least every this many.
MAX_PENDING_PROFILE = 20000
#: Queued profile samples wait at most this long (node clock) before reaching the buffer,
#: unless they lie within reach of the leading axle sooner (PROFILE_FLUSH_REACH_S of travel):
#: one buffer update per few ticks instead of one per tick (each copies the stored span).
PROFILE_FLUSH_NS = NS // 10
PROFILE_FLUSH_REACH_S = 0.5


class ProfileQueue:
    """Queued profile samples (chainage, η) and when the queue last reached the buffer."""

    def __init__(self) -> None:
        """Start empty."""
        self._x: list[np.ndarray] = []
        self._z: list[np.ndarray] = []
        self.size = 0
        #: Node clock of the last timed move into the buffer, ns (None: never).
        self.flushed_ns: int | None = None

    def add(self, chainage: np.ndarray, eta: np.ndarray) -> bool:
        """Queue samples of equal shape; return whether ``MAX_PENDING_PROFILE`` are queued."""
        self._x.append(chainage)
        self._z.append(eta)
        self.size += chainage.size
        return self.size >= MAX_PENDING_PROFILE

    def take(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the queued chainages and irregularities, and empty the queue."""
        x = np.concatenate(self._x)
        z = np.concatenate(self._z)
        self._x, self._z, self.size = [], [], 0
        return x, z

    def due(self, now_ns: int, reach_m: float) -> bool:
        """
        Return whether the queued samples must reach the buffer now (clock ``now_ns``).

        They must once they have waited ``PROFILE_FLUSH_NS`` (or the clock went back), or when
        one lies at or before ``reach_m``.
        """
        if not self.size:
            return False
        if self.flushed_ns is None or not 0 <= now_ns - self.flushed_ns < PROFILE_FLUSH_NS:
            return True
        return any(x.size and x.min() <= reach_m for x in self._x)
