"""
The carbody-centre chainage from the integrated speed and position fixes, ROS-free.

Dead reckoning s_(k+1) = s_k + c·v_k/rate (the node's chainage, with the odometer scale c,
1 until fixes tell otherwise) drifts with any speed error: a sensor 1 % fast is 10 m off
after 1 km. A position fix (a balise, GNSS map matching) gives the chainage x_f of the
carbody centre at a stamp t_f; the error e = x_f − ŝ(t_f) against the estimate ŝ at that
stamp (still to be slewed corrections included) is handled by its size:

- |e| ≤ ``slew_max_m``: **slewed** out, never jumped. The correction is spread over the
  run, at most ``slew_fraction`` of the distance travelled (5 %: at 200 km/h 2.8 m/s), so
  the axles move continuously along the profile and the excitation has no step; the model
  is not reset.
- up to ``reanchor_max_m``: **re-anchored**: the estimate jumps to the fix (the caller
  restarts the model from rest, since its state belongs to another place, and flags it).
- beyond, or non-finite, stale (older than ``max_age_s``) or from the future (stamped after
  the clock by more than ``max_lead_s``): **rejected** with its reason.

Before the model starts (no speed yet) a fix within ``reanchor_max_m`` of the estimate (the
origin, or an earlier such fix) is **anchored**: the estimate becomes it. A fix further off is
rejected as absurd there too: one message (x = 1e308, a fix of another line) must not set the
origin, from where every correct fix would be absurd.

Odometer scale: after each accepted fix, c = (x_f − x_f0)/(d − d0) over the fixes kept
(``scale_fixes``, since the last re-anchor; the origin counts as the first), d being the raw
integrated speed, once they span ``scale_min_m``; clamped to ``scale_limits``. A constant
speed-sensor error (wheel diameter) is then removed, so the drift between fixes vanishes
instead of being slewed out each time.
The estimate at a stamp between model steps assumes the speed held since the stamp.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

from ride_vibration.errors import RideVibrationError
from ride_vibration.units import NS

#: What offer() does with a fix.
SLEWED, REANCHORED, ANCHORED = 'slewed', 'reanchored', 'anchored'
#: Why a fix is rejected.
FIX_REASONS = ('non_finite', 'stale', 'future', 'absurd')


@dataclasses.dataclass(frozen=True)
class FixPolicy:
    """How fixes are taken (lengths m, times s; see the module docstring)."""

    slew_max_m: float = 20.0
    reanchor_max_m: float = 2000.0
    slew_fraction: float = 0.05
    max_age_s: float = 10.0
    max_lead_s: float = 1.0
    scale_fixes: int = 10
    scale_min_m: float = 200.0
    scale_limits: tuple[float, float] = (0.9, 1.1)

    def __post_init__(self) -> None:
        """Refuse a policy whose thresholds are out of order or non-positive."""
        if not (0 < self.slew_max_m < self.reanchor_max_m and 0 < self.slew_fraction < 1
                and self.max_age_s > 0 and self.max_lead_s >= 0 and self.scale_fixes >= 2
                and 0 < self.scale_limits[0] <= 1 <= self.scale_limits[1]):
            raise RideVibrationError(f'inconsistent position-fix policy {self}')


@dataclasses.dataclass(frozen=True)
class FixResult:
    """What a fix did: action (slewed, reanchored, anchored) or rejection reason; error, m."""

    action: str | None
    reason: str | None
    error_m: float

    @property
    def accepted(self) -> bool:
        """Return whether the fix was taken."""
        return self.reason is None


class ChainageEstimator:
    """The chainage of the next model step, advanced by the speed and corrected by fixes."""

    def __init__(self, origin_m: float, policy: FixPolicy = FixPolicy()) -> None:
        """Start at ``origin_m`` (m) with scale 1 and no fix."""
        self.policy = policy
        self._s = float(origin_m)
        self._odometer = 0.0  # raw integrated speed, m
        self._pending = 0.0  # correction still to slew in, m
        self._scale = 1.0
        self._fixes: collections.deque = collections.deque(maxlen=policy.scale_fixes)
        self._fixes.append((self._s, 0.0))  # the origin is the first known position
        self._t_next: int | None = None  # stamp of the step whose chainage is _s
        self._v = 0.0  # the speed of the last advance, m/s (raw)
        self.last_fix_ns: int | None = None
        self.last_correction_m = math.nan
        self.last_action = 'none'

    @property
    def chainage(self) -> float:
        """Return the chainage of the next model step, m (the slew still pending excluded)."""
        return self._s

    @property
    def pending_m(self) -> float:
        """Return the correction not yet slewed in, m."""
        return self._pending

    @property
    def scale(self) -> float:
        """Return the odometer scale c (true distance / integrated speed)."""
        return self._scale

    def advance(self, speed_mps: float, n: int, rate_hz: float, t_first_ns: int) -> np.ndarray:
        """
        Return the chainage of n model steps from the next one (stamped t_first_ns), m.

        Each step moves c·v/rate plus its share of the pending correction, at most
        slew_fraction of the step's distance: the slew is continuous and vectorised
        (s_k = s_0 + k·ds + sign·min(|pending|, k·ds·slew_fraction)).
        """
        ds = self._scale * float(speed_mps) / rate_hz
        k = np.arange(n, dtype=float)
        slew = math.copysign(1.0, self._pending) * np.minimum(
            abs(self._pending), k * ds * self.policy.slew_fraction)
        s = self._s + k * ds + slew
        applied = math.copysign(min(abs(self._pending), n * ds * self.policy.slew_fraction),
                                self._pending)
        self._s = float(self._s + n * ds + applied)
        self._pending -= applied
        self._odometer += n * float(speed_mps) / rate_hz
        self._v = float(speed_mps)
        self._t_next = int(t_first_ns) + int(round(n * NS / rate_hz))
        return s

    def skip(self, speed_mps: float, seconds: float) -> None:
        """Move on by speed × seconds without steps (a clock leap: the model restarts)."""
        self._s += self._scale * speed_mps * seconds
        self._odometer += speed_mps * seconds
        if self._t_next is not None:
            self._t_next += int(round(seconds * NS))

    def estimate_at(self, stamp_ns: int) -> float:
        """Return the corrected estimate ŝ at a stamp near the model time (speed held), m."""
        s = self._s + self._pending
        if self._t_next is None:
            return s
        return s - self._scale * self._v * (self._t_next - int(stamp_ns)) / NS

    def offer(self, stamp_ns: int, chainage_m: float, now_ns: int) -> FixResult:
        """Take or reject a fix of the carbody-centre chainage at a stamp (see the module)."""
        p = self.policy
        x = float(chainage_m)
        if not math.isfinite(x):
            return FixResult(None, 'non_finite', math.nan)
        if now_ns - stamp_ns > p.max_age_s * NS:
            return FixResult(None, 'stale', math.nan)
        if stamp_ns - now_ns > p.max_lead_s * NS:
            return FixResult(None, 'future', math.nan)
        error = x - self.estimate_at(stamp_ns)
        if abs(error) > p.reanchor_max_m:  # before the start too: one fix sets no origin
            return FixResult(None, 'absurd', error)
        if self._t_next is None:  # the model has not started: the fix is the origin
            self._s, self._pending = x, 0.0
            self._reset_scale(stamp_ns, x)
            return self._taken(ANCHORED, error, stamp_ns)
        if abs(error) > p.slew_max_m:
            self._s += self._pending + error
            self._pending = 0.0
            self._reset_scale(stamp_ns, x)
            return self._taken(REANCHORED, error, stamp_ns)
        self._pending += error
        self._fixes.append((x, self._odometer_at(stamp_ns)))
        first_x, first_d = self._fixes[0]
        span = self._odometer_at(stamp_ns) - first_d
        if span >= p.scale_min_m:
            lo, hi = p.scale_limits
            self._scale = min(hi, max(lo, (x - first_x) / span))
        return self._taken(SLEWED, error, stamp_ns)

    def _odometer_at(self, stamp_ns: int) -> float:
        if self._t_next is None:
            return self._odometer
        return self._odometer - self._v * (self._t_next - int(stamp_ns)) / NS

    def _reset_scale(self, stamp_ns: int, x: float) -> None:
        """Start the scale estimate afresh from this fix (keep the scale learnt so far)."""
        self._fixes.clear()
        self._fixes.append((x, self._odometer_at(stamp_ns)))

    def _taken(self, action: str, error: float, stamp_ns: int) -> FixResult:
        self.last_fix_ns = int(stamp_ns)
        self.last_correction_m = error
        self.last_action = action
        return FixResult(action, None, error)
