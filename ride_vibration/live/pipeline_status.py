"""
The pipeline's four /diagnostics statuses, ROS-free: speed, track profile, model, chainage.

Each status says what the pipeline holds now (values: every count since the start) and what
changed since the last report (the level and message: rejections, gaps, clock jumps,
re-anchors counted since then), so that one bad period raises WARN or ERROR for that period
only. The ROS node publishes them (ros/node.py); the pipeline builds them on request
(:meth:`ride_vibration.live.pipeline.Pipeline.health`).
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from ride_vibration.events import FIX_REJECTIONS, PROFILE_REJECTIONS, SPEED_REJECTIONS, Event
from ride_vibration.topics import ERROR, OK, WARN
from ride_vibration.units import NS

if TYPE_CHECKING:
    from ride_vibration.live.pipeline import Pipeline

#: A clock that has not moved for this long (steady time) is reported as stopped, s.
CLOCK_STOPPED_S = 1.0


@dataclasses.dataclass
class Health:
    """One diagnostic status, ROS-free: name, level, message, key values."""

    name: str
    level: int
    message: str
    values: dict


class PipelineStatus:
    """The statuses of one pipeline, each with what changed since the last report."""

    def __init__(self, pipeline: Pipeline) -> None:
        """Report on ``pipeline`` (read only: its counts, inputs, model and chainage)."""
        self._pipeline = pipeline
        self._reported: collections.Counter = collections.Counter()

    def report(self, now_ns: int) -> list[Health]:
        """Return the statuses of speed, profile, model and chainage since the last call."""
        statuses = [self._speed_health(now_ns), self._profile_health(),
                    self._model_health(now_ns), self._chainage_health(now_ns)]
        self._reported = collections.Counter(self._pipeline.counts)
        return statuses

    def _delta(self, key: str) -> int:
        return self._pipeline.counts[key] - self._reported[key]

    def _rejections(self, events: tuple[Event, ...]) -> tuple[dict, list[str]]:
        pipe = self._pipeline
        values, recent = {}, []
        for event in events:
            values[f'rejected_{event.reason}'] = pipe.counts[event]
            if self._delta(event):
                recent.append(f'{event.reason} x{self._delta(event)}')
        return values, recent

    def _speed_health(self, now_ns: int) -> Health:
        pipe = self._pipeline
        values = {'received': pipe.counts['speed_received'],
                  'accepted': pipe.counts['speed_accepted']}
        rejected, recent = self._rejections(SPEED_REJECTIONS)
        values.update(rejected)
        values['stamp_restarts'] = pipe.counts[Event.SPEED_STAMP_RESTART]
        values['zero_stamps_taken_as_now'] = pipe.counts[Event.SPEED_ZERO_STAMP]
        values['speed_mps'] = pipe.speed if pipe.speed is not None else float('nan')
        age = (now_ns - pipe.speed_arrival_ns) / NS if pipe.speed_arrival_ns is not None else None
        values['age_s'] = age if age is not None else float('nan')
        values['stale'] = pipe.speed_stale(now_ns)
        problems = []
        level = OK
        if pipe.speed is None:
            level, message = ERROR, 'no speed received: model not started'
        elif pipe.speed_stale(now_ns):
            level = ERROR
            message = f'speed stale ({age:.1f} s old): holding {pipe.speed:.2f} m/s'
        else:
            message = f'{pipe.speed:.2f} m/s'
        if recent:
            level = max(level, WARN)
            problems.append('rejected ' + ', '.join(recent))
        if problems:
            message += '; ' + '; '.join(problems)
        return Health('speed input', level, message, values)

    def _profile_health(self) -> Health:
        pipe = self._pipeline
        coverage = pipe.profile_buffer.coverage()
        lead = pipe.chainage + pipe.lead_offset_m
        ahead = pipe.profile_buffer.ahead_of(lead) if coverage else 0.0
        values = {'received': pipe.counts['profile_received'],
                  'accepted': pipe.counts['profile_accepted'],
                  'replaced': pipe.counts['profile_replaced']}
        rejected, recent = self._rejections(PROFILE_REJECTIONS)
        values.update(rejected)
        values['dropped_over_max_length'] = pipe.counts['profile_dropped']
        values['stored_samples'] = len(pipe.profile_buffer)
        values['max_stored_samples'] = pipe.config.max_profile_samples()
        values['coverage_start_m'] = coverage[0] if coverage else float('nan')
        values['coverage_end_m'] = coverage[1] if coverage else float('nan')
        values['leading_axle_chainage_m'] = lead
        values['coverage_ahead_of_leading_axle_m'] = ahead
        values['steps_uncovered'] = pipe.counts[Event.STEPS_UNCOVERED]
        for axle in range(1, 5):
            values[f'steps_uncovered_axle{axle}'] = pipe.counts[f'steps_uncovered_axle{axle}']
        gap_axles = [str(a) for a in range(1, 5) if self._delta(f'steps_uncovered_axle{a}')]
        level, parts = OK, []
        if not coverage:
            level = ERROR
            parts.append('no profile received' if pipe.counts['profile_accepted'] == 0
                         else 'no profile stored (restarted or all behind)')
            parts[-1] += ': zero excitation assumed'
        elif gap_axles:
            level = ERROR
            parts.append(f'profile gap or no coverage under axle(s) {",".join(gap_axles)} '
                         f'({self._delta(Event.STEPS_UNCOVERED)} steps): zero excitation '
                         'there')
        elif ahead < pipe.config.min_lookahead:
            level = WARN
            parts.append(f'only {ahead:.1f} m of profile ahead of the leading axle '
                         f'(< min_lookahead {pipe.config.min_lookahead:g} m)')
        if recent:
            level = max(level, WARN)
            parts.append('rejected ' + ', '.join(recent))
        message = '; '.join(parts) if parts else f'{ahead:.1f} m ahead of the leading axle'
        return Health('track profile input', level, message, values)

    def _model_health(self, now_ns: int) -> Health:
        pipe = self._pipeline
        model_time = pipe.model_time_ns()
        lag_max_ns = max(pipe.lags, default=0)
        stopped_s = pipe.clock_stopped_s()
        values = {'model_rate_hz': pipe.config.model_rate,
                  'output_rate_hz': pipe.config.output_rate,
                  'zeta_b': pipe.stepper.params.zeta_b, 'zeta_c': pipe.stepper.params.zeta_c,
                  'steps': pipe.counts['steps'], 'outputs': pipe.counts['outputs'],
                  'chainage_m': pipe.chainage,
                  'lag_ms': pipe.lag_ns / 1e6 if pipe.lag_ns is not None else float('nan'),
                  'lag_max_ms': lag_max_ns / 1e6,
                  'lag_median_ms': (float(np.median(pipe.lags)) / 1e6 if pipe.lags
                                    else float('nan')),
                  'lag_p99_ms': (float(np.percentile(pipe.lags, 99)) / 1e6 if pipe.lags
                                 else float('nan')),
                  'clock_stopped_s': stopped_s,
                  'clock_jumps_back': pipe.counts[Event.CLOCK_JUMP_BACK],
                  'clock_jumps_forward': pipe.counts[Event.CLOCK_JUMP_FORWARD],
                  'last_reset': pipe.last_reset or 'none',
                  'damping_changed_at_ns': (pipe.damping_changed_ns
                                            if pipe.damping_changed_ns is not None
                                            else 'never')}
        level, parts = OK, []
        if now_ns <= 0:
            level = ERROR
            parts.append('clock not running (use_sim_time without /clock?)')
        elif stopped_s >= CLOCK_STOPPED_S:
            level = WARN
            parts.append(f'clock stopped {stopped_s:.1f} s ago (/clock paused or ended?): '
                         'model paused')
        elif model_time is None:
            level = WARN
            parts.append('waiting for speed to start the model')
        for event, what in ((Event.CLOCK_JUMP_BACK, 'back'),
                            (Event.CLOCK_JUMP_FORWARD, 'forward')):
            if self._delta(event):
                level = max(level, WARN)
                parts.append(f'clock jump {what} x{self._delta(event)}: restarted')
        if lag_max_ns > 0.1 * NS:
            level = max(level, WARN)
            parts.append(f'real-time lag up to {lag_max_ns / 1e6:.0f} ms')
        if not parts:
            parts.append(f'running, lag {values["lag_ms"]:.1f} ms')
        return Health('model and clock', level, '; '.join(parts), values)

    def _chainage_health(self, now_ns: int) -> Health:
        pipe = self._pipeline
        est = pipe.chainage_estimator
        age = (now_ns - est.last_fix_ns) / NS if est.last_fix_ns is not None else math.nan
        values = {'chainage_m': pipe.chainage, 'odometer_scale': est.scale,
                  'slew_pending_m': est.pending_m,
                  'fixes_received': pipe.counts['fix_received'],
                  'fixes_slewed': pipe.counts['fix_slewed'],
                  'fixes_reanchored': pipe.counts['fix_reanchored'],
                  'fixes_anchored': pipe.counts['fix_anchored']}
        rejected, recent = self._rejections(FIX_REJECTIONS)
        values.update(rejected)
        values['last_fix_action'] = est.last_action
        values['last_correction_m'] = est.last_correction_m
        values['last_fix_age_s'] = age
        level, parts = OK, []
        if est.last_fix_ns is None:
            parts.append(f'{pipe.chainage:.1f} m, dead reckoning (no position fix yet)')
        else:
            parts.append(f'{pipe.chainage:.1f} m; last fix {age:.1f} s ago, '
                         f'{est.last_action} {est.last_correction_m:+.2f} m')
        if self._delta(Event.FIX_REANCHORED):
            level = WARN
            parts.append(f're-anchored x{self._delta(Event.FIX_REANCHORED)} (model restarted)')
        if recent:
            level = WARN
            parts.append('rejected ' + ', '.join(recent))
        return Health('chainage', level, '; '.join(parts), values)
