"""
What the node's pipeline counts and reports: input rejections and handled conditions, typed.

One registry: each :class:`Event` is the key of its count (its value, e.g.
``speed_rejected_non_finite``, is also the count's name in ``Pipeline.counts``), names the input
it concerns and the reason, and carries the line the node logs. The pipeline returns the
events of each call as :class:`Notice` objects (``Pipeline.take_notices``); the node hands
them to one :class:`RateLimitedLog`. No rclpy here.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from typing import Callable


class Event(enum.StrEnum):
    """A counted input rejection or handled condition; the value is its count's name."""

    def __new__(cls, key: str, text: str) -> 'Event':
        """Make a member whose value is ``key`` and whose log line is ``text``."""
        member = str.__new__(cls, key)
        member._value_ = key
        member.text = text
        return member

    SPEED_NON_FINITE = 'speed_rejected_non_finite', 'speed sample rejected (non-finite)'
    SPEED_NEGATIVE = 'speed_rejected_negative', 'speed sample rejected (negative)'
    SPEED_ABOVE_MAX = 'speed_rejected_above_max', 'speed sample rejected (above max_speed)'
    SPEED_DUPLICATE_STAMP = ('speed_rejected_duplicate_stamp',
                             'speed sample rejected (duplicate_stamp)')
    SPEED_OUT_OF_ORDER = 'speed_rejected_out_of_order', 'speed sample rejected (out_of_order)'
    SPEED_MALFORMED = 'speed_rejected_malformed', 'speed message rejected (truncated)'
    SPEED_SHED = ('speed_rejected_shed', 'speed samples shed: more than the node takes per tick '
                  '(the newest kept)')
    SPEED_STAMP_RESTART = ('speed_stamp_restart', 'speed stamps restarted after a stale '
                           'period: following the new sequence')
    SPEED_ZERO_STAMP = ('speed_zero_stamp', 'speed sample with a zero stamp (e.g. ros2 topic '
                        'pub): taken as stamped now')
    SPEED_STALE = 'speed_stale', 'speed stale: holding the last speed'
    PROFILE_NON_FINITE = 'profile_rejected_non_finite', 'profile samples rejected (non_finite)'
    PROFILE_ABSURD = 'profile_rejected_absurd', 'profile samples rejected (absurd)'
    PROFILE_DUPLICATE = ('profile_rejected_duplicate', 'profile samples merged (closer than '
                         'profile_resolution to a newer one, which is kept)')
    PROFILE_BEHIND = 'profile_rejected_behind', 'profile samples rejected (behind)'
    PROFILE_AHEAD = 'profile_rejected_ahead', 'profile samples rejected (ahead)'
    PROFILE_MALFORMED = ('profile_rejected_malformed',
                         'track/vertical_profile message rejected (malformed)')
    PROFILE_SHED = ('profile_rejected_shed', 'profile samples shed: more than the node takes '
                    'per tick')
    PROFILE_CLOUDS_SHED = ('profile_clouds_shed', 'track/vertical_profile messages shed: '
                           'more than the node takes per tick')
    STEPS_UNCOVERED = ('steps_uncovered', 'profile gap or no profile under the axles: zero '
                       'excitation assumed there (flagged in /diagnostics)')
    CLOCK_JUMP_BACK = 'clock_jump_back', 'clock jumped back: model restarted'
    CLOCK_JUMP_FORWARD = 'clock_jump_forward', 'clock jumped ahead: model restarted'
    FIX_NON_FINITE = 'fix_rejected_non_finite', 'position fix rejected (non-finite chainage)'
    FIX_STALE = 'fix_rejected_stale', 'position fix rejected (stale: older than fix_max_age)'
    FIX_FUTURE = 'fix_rejected_future', 'position fix rejected (stamped ahead of the clock)'
    FIX_ABSURD = ('fix_rejected_absurd', 'position fix rejected (absurd: further than '
                  'fix_reanchor_max from the estimate)')
    FIX_REANCHORED = ('fix_reanchored', 'position fix far from the estimate: chainage '
                      're-anchored, model restarted from rest')
    IMU_FRAME = ('imu_rejected_frame', 'IMU samples rejected (frame_id not the frame of the '
                 "topic's point)")
    IMU_NON_FINITE = 'imu_rejected_non_finite', 'IMU samples rejected (non-finite)'
    IMU_SATURATED = ('imu_rejected_saturated', 'IMU samples rejected (saturated: at or beyond '
                     'imu_saturation)')
    IMU_FUTURE = ('imu_rejected_future', "IMU samples rejected (stamped ahead of the node's "
                  'clock)')
    IMU_STALE = ('imu_rejected_stale', "IMU samples rejected (stamped long before the node's "
                 'clock)')
    IMU_DUPLICATE_STAMP = 'imu_rejected_duplicate_stamp', 'IMU samples rejected (duplicate_stamp)'
    IMU_OUT_OF_ORDER = 'imu_rejected_out_of_order', 'IMU samples rejected (stamped back)'
    IMU_RATE = ('imu_rejected_rate', 'IMU samples rejected (rate outside 100-2000 Hz)')
    IMU_SHED = ('imu_rejected_shed', 'IMU samples shed: more than the node takes per batch')
    IMU_MALFORMED = 'imu_rejected_malformed', 'IMU message rejected (truncated)'
    IMU_GAP = 'imu_gap', 'IMU gap: resampling restarted after it'
    IMU_RATE_CHANGED = ('imu_rate_changed', 'IMU rate changed after it was found: resampling '
                        'restarted, the rate found again')

    @property
    def source(self) -> str:
        """Return the input or part it concerns: speed, profile, steps, clock, fix or imu."""
        return self.value.split('_', 1)[0]

    @property
    def reason(self) -> str | None:
        """Return the reason of a rejection (``non_finite``, ...), None for a condition."""
        head, sep, tail = self.value.partition('_rejected_')
        return tail if sep else None


#: The rejection reasons of each input, in the order /diagnostics lists them.
SPEED_REJECTIONS = tuple(e for e in Event if e.source == 'speed' and e.reason)
PROFILE_REJECTIONS = tuple(e for e in Event if e.source == 'profile' and e.reason)
FIX_REJECTIONS = tuple(e for e in Event if e.source == 'fix' and e.reason)
IMU_REJECTIONS = tuple(e for e in Event if e.source == 'imu' and e.reason)


@dataclasses.dataclass(frozen=True)
class Notice:
    """``count`` occurrences of ``event`` since the last notices, with what the last one was."""

    event: Event
    count: int
    detail: str = ''

    def text(self) -> str:
        """Return the line to log (the event's text, then the detail)."""
        return f'{self.event.text}: {self.detail}' if self.detail else self.event.text


class RateLimitedLog:
    """
    Log each event's notices at most once per ``period_s``, with the count since the last.

    ``write`` takes one line (the node's logger.warning); ``clock`` gives seconds (monotonic).
    """

    def __init__(self, write: Callable[[str], None], period_s: float = 5.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        """Log nothing yet."""
        self._write, self._period, self._clock = write, period_s, clock
        self._last: dict[Event, tuple[float, int]] = {}

    def report(self, notice: Notice) -> bool:
        """Log the notice unless its event was logged within the period; return if logged."""
        now = self._clock()
        last, pending = self._last.get(notice.event, (-math.inf, 0))
        pending += notice.count
        if now - last < self._period:
            self._last[notice.event] = (last, pending)
            return False
        suffix = f' ({pending} times since the last report)' if pending > 1 else ''
        self._write(notice.text() + suffix)
        self._last[notice.event] = (now, 0)
        return True
