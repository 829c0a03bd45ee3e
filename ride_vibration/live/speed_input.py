"""
The speed the pipeline holds: each sample checked, the last accepted one held.

A sample is refused when it is not finite, negative, above the highest speed, or not stamped
after the one held. A zero stamp (``ros2 topic pub`` leaves the header empty) is taken as the
arrival time, so hand-made messages are not duplicates. The speed held goes stale when no
sample was accepted within the timeout; a stale hold takes a stamp that goes back as a source
that restarted its stamps instead of refusing it.
"""

from __future__ import annotations

import math
from typing import Callable

from ride_vibration.events import Event
from ride_vibration.units import NS

#: What the pipeline's ``note(event, detail=...)`` is: it counts an event.
Note = Callable[..., None]


class SpeedInput:
    """The speed held (zero-order hold) with the stamp and arrival of its sample."""

    def __init__(self, max_speed: float, timeout_s: float) -> None:
        """Hold nothing yet; refuse speeds above ``max_speed`` m/s, stale after ``timeout_s``."""
        self.max_speed, self.timeout_s = max_speed, timeout_s
        self.speed: float | None = None
        self.stamp: int | None = None
        self.arrival: int | None = None
        self._by_arrival = False  # the held speed's stamp is its arrival time
        self._was_stale = False

    def offer(self, stamp_ns: int, speed: float, now_ns: int, note: Note) -> Event | None:
        """
        Take a speed sample (m/s); return None if accepted, else the rejection (noted).

        A zero stamp is taken as ``now_ns`` (noted as Event.SPEED_ZERO_STAMP): several taken
        in one tick (one ``now_ns``) keep their arrival order, 1 ns apart.
        """
        by_arrival = stamp_ns == 0 and now_ns > 0
        if by_arrival:
            stamp_ns = now_ns
            if self._by_arrival and self.stamp is not None:
                stamp_ns = max(stamp_ns, self.stamp + 1)
            note(Event.SPEED_ZERO_STAMP)
        reason = None
        if not math.isfinite(speed):
            reason = Event.SPEED_NON_FINITE
        elif speed < 0.0:
            reason = Event.SPEED_NEGATIVE
        elif speed > self.max_speed:
            reason = Event.SPEED_ABOVE_MAX
        elif self.stamp is not None and stamp_ns <= self.stamp:
            if self.stale(now_ns):
                # The source restarted its stamps (e.g. a replayed bag without /clock): after
                # the hold has gone stale, re-anchor on the new sequence instead of refusing.
                note(Event.SPEED_STAMP_RESTART)
            else:
                reason = (Event.SPEED_DUPLICATE_STAMP if stamp_ns == self.stamp
                          else Event.SPEED_OUT_OF_ORDER)
        if reason is not None:
            note(reason, detail=f'{speed!r} m/s stamped {stamp_ns / NS:.6f} s')
            return reason
        self.speed = float(speed)
        self.stamp = int(stamp_ns)
        self.arrival = int(now_ns)
        self._by_arrival = by_arrival
        self._was_stale = False
        return None

    def stale(self, now_ns: int) -> bool:
        """Return whether no speed was accepted within the timeout."""
        if self.arrival is None:
            return True
        return now_ns - self.arrival > self.timeout_s * NS

    def newly_stale(self, now_ns: int) -> bool:
        """Return True once when the hold has gone stale (again after each accepted sample)."""
        if self.stale(now_ns) and not self._was_stale:
            self._was_stale = True
            return True
        return False
