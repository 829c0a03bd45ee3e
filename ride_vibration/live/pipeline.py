"""
The node's logic without rclpy: input checks, chainage, exact model steps, comfort, health.

The ROS node converts messages to numbers and calls :class:`Pipeline`; everything here runs
(and is tested) without ROS. Time is integer nanoseconds of the node's clock. The model runs
at ``model_rate`` on the grid t_k = t0 + k/model_rate from the model start t0 (the first clock
reading after the first accepted speed); every ``model_rate // output_rate``-th step, starting
with k = 0, is an output sample stamped t_k. Chainage of the carbody centre: s_0 = origin,
s_{k+1} = s_k + c·v·dt with v the last accepted speed (zero-order hold), the odometer scale c
and small position-fix corrections slewed in (:mod:`ride_vibration.track.chainage`; c = 1 and
no slew without fixes). The vehicle physics is
the core's (:class:`StreamingStepper`, :class:`ProfileBuffer`, the comfort monitor).

Rejections and handled conditions are :class:`~ride_vibration.events.Event` s: counted in
``counts`` under the event (whose value is the count's name) and returned, with what the last
one was, by :meth:`Pipeline.take_notices` for the node to log.

Memory is bounded by the parameters, not by the input: the profile buffer keeps at most one
sample per ``profile_resolution`` over at most ``profile_max_length``
(:meth:`PipelineConfig.max_profile_samples`, 16 bytes each), queued profile samples reach the
buffer at every ``MAX_PENDING_PROFILE`` samples (:mod:`ride_vibration.live.profile_queue`),
and the node takes a bounded number of messages per tick (the rest is shed by the
middleware's history and counted). Speed samples are checked and held in
:mod:`ride_vibration.live.speed_input`.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Callable

import numpy as np

from ride_vibration.comfort.monitor import CoveredComfortMonitor
from ride_vibration.errors import RideVibrationError
from ride_vibration.events import Event, Notice
from ride_vibration.live.pipeline_status import Health, PipelineStatus
from ride_vibration.live.profile_queue import PROFILE_FLUSH_REACH_S, ProfileQueue
from ride_vibration.live.speed_input import SpeedInput
from ride_vibration.model.statespace import POINTS, StreamingStepper
from ride_vibration.params import VehicleParams
from ride_vibration.track.chainage import REANCHORED, ChainageEstimator, FixPolicy
from ride_vibration.track.profile import ProfileBuffer, axle_offsets
from ride_vibration.track.survey import MAX_ABS_ETA_M
from ride_vibration.units import NS

#: A clock that goes back by more than this restarts the model (bag loop); less: it waits.
CLOCK_JUMP_BACK_NS = NS // 10
#: Profile kept behind the rear axle, m.
KEEP_BEHIND_M = 5.0
#: Output samples queued for the comfort monitors before they are updated (0.1 s at 200 Hz).
COMFORT_BATCH = 20
#: Bytes per stored profile sample (chainage and η, float64).
PROFILE_SAMPLE_BYTES = 16
_PROFILE_EVENTS = {'non_finite': Event.PROFILE_NON_FINITE, 'absurd': Event.PROFILE_ABSURD,
                   'duplicate': Event.PROFILE_DUPLICATE, 'behind': Event.PROFILE_BEHIND,
                   'ahead': Event.PROFILE_AHEAD}


@dataclasses.dataclass(frozen=True)
class PipelineConfig:
    """The node's numeric parameters (SI units; rates in Hz, times in s, lengths in m)."""

    model_rate: int = 1000
    output_rate: int = 200
    chainage_origin: float = 0.0
    max_speed: float = 100.0
    speed_timeout: float = 0.5
    max_catchup: float = 1.0
    profile_max_gap: float = 1.0
    profile_max_length: float = 20000.0
    profile_resolution: float = 0.01
    min_lookahead: float = 10.0
    comfort_window: float = 5.0
    comfort_period: float = 1.0
    weighting: str = 'wb-en12299'
    fix_slew_max: float = 20.0
    fix_reanchor_max: float = 2000.0
    fix_max_age: float = 10.0

    def fix_policy(self) -> FixPolicy:
        """Return how position fixes are taken (track/chainage.py)."""
        return FixPolicy(slew_max_m=self.fix_slew_max, reanchor_max_m=self.fix_reanchor_max,
                         max_age_s=self.fix_max_age)

    def __post_init__(self) -> None:
        """Refuse rates the step grid cannot honour."""
        if self.model_rate <= 0 or self.output_rate <= 0:
            raise RideVibrationError('model_rate and output_rate must be positive')
        if self.model_rate % self.output_rate:
            raise RideVibrationError(f'output_rate ({self.output_rate} Hz) must divide '
                                     f'model_rate ({self.model_rate} Hz)')

    def max_profile_samples(self) -> int:
        """Return the most profile samples the buffer can hold (the memory bound / 16 B)."""
        return int(math.ceil(self.profile_max_length / self.profile_resolution)) + 2

    @property
    def decimation(self) -> int:
        """Return the model steps per output sample."""
        return self.model_rate // self.output_rate

    def comfort_monitor(self) -> CoveredComfortMonitor:
        """Return a comfort monitor of one point (covered samples only), at the output rate."""
        return CoveredComfortMonitor(fs=float(self.output_rate), weighting=self.weighting,
                                     window_s=self.comfort_window, step_s=self.comfort_period)


@dataclasses.dataclass
class Block:
    """Output samples of one advance: stamps (ns), accelerations (n, 3) m/s², input covered."""

    stamps: np.ndarray
    accel: np.ndarray
    covered: np.ndarray
    #: Carbody-centre chainage of each sample, m.
    chainage: np.ndarray | None = None


class Pipeline:
    """Speed and profile in, exact model steps and comfort out, with counted rejections."""

    def __init__(self, params: VehicleParams, config: PipelineConfig,
                 comfort_factory: Callable[[], object] | None = None) -> None:
        """Build the stepper at ``config.model_rate``; ``comfort_factory()`` makes a monitor."""
        self.config = config
        self._stepper = StreamingStepper(params, 1.0 / config.model_rate)
        self._offsets = axle_offsets(params.a_c, params.a_b)
        self._lead = float(self._offsets[0])
        self._rear = float(self._offsets[-1])
        self._comfort_factory = comfort_factory
        #: Event -> occurrences, and tallies by name (received, accepted, steps, outputs...).
        self.counts: collections.Counter = collections.Counter()
        self._notices: dict[Event, list] = {}
        self._last_now: int | None = None
        self._clock_moved_steady: int | None = None
        self._steady_ns: int | None = None
        self.last_reset = ''
        self.damping_changed_ns: int | None = None
        self._restart()
        self._status = PipelineStatus(self)

    # -- events -----------------------------------------------------------------------------
    def note(self, event: Event, count: int = 1, detail: str = '') -> None:
        """Count ``count`` occurrences of ``event``; ``detail`` says what the last one was."""
        if count <= 0:
            return
        self.counts[event] += count
        pending = self._notices.get(event)
        if pending is None:
            self._notices[event] = [count, detail]
        else:
            pending[0] += count
            pending[1] = detail or pending[1]

    def take_notices(self) -> list[Notice]:
        """Return the events counted since the last call (one notice per event), and forget."""
        notices = [Notice(event, count, detail)
                   for event, (count, detail) in self._notices.items()]
        self._notices = {}
        return notices

    # -- state ------------------------------------------------------------------------------
    def _restart(self) -> None:
        """Forget the session: model at rest, no speed, empty profile, fresh comfort."""
        self._stepper.reset()
        self._t0: int | None = None
        self._k_next = 0
        self._chainage = ChainageEstimator(self.config.chainage_origin, self.config.fix_policy())
        self._s_last: float | None = None
        self._speed_in = SpeedInput(self.config.max_speed, self.config.speed_timeout)
        self._buffer = ProfileBuffer(max_gap_m=self.config.profile_max_gap,
                                     max_length_m=self.config.profile_max_length,
                                     max_abs_eta_m=MAX_ABS_ETA_M,
                                     resolution_m=self.config.profile_resolution)
        self._limit_profile_ahead(self.chainage)
        self._queued = ProfileQueue()
        self._last_output_ns: int | None = None
        self.lag_ns: int | None = None
        self._lags: list[int] = []
        self._monitors = ({point: self._comfort_factory() for point in POINTS}
                          if self._comfort_factory else {})
        self._comfort_queue: list[Block] = []
        self._comfort_queued = 0

    @property
    def comfort(self) -> dict[str, object]:
        """Return the comfort monitor of each point, fed with every output sample so far."""
        self._feed_comfort()
        return self._monitors

    def _feed_comfort(self) -> None:
        """
        Give the queued output samples to the comfort monitors, in one update a point.

        A monitor update costs tens of µs whatever its length; the node makes one per
        COMFORT_BATCH samples instead of one per tick (the result is the same: the monitors
        take blocks of any size, comfort/monitor.py).
        """
        if not self._comfort_queue:
            return
        queue, self._comfort_queue, self._comfort_queued = self._comfort_queue, [], 0
        accel = np.concatenate([block.accel for block in queue])
        covered = np.concatenate([block.covered for block in queue])
        for i, point in enumerate(POINTS):
            monitor = self._monitors.get(point)
            if monitor is not None:
                monitor.update(accel[:, i], covered)

    @property
    def stepper(self) -> StreamingStepper:
        """Return the streaming stepper, whose parameters give the current damping."""
        return self._stepper

    @property
    def started(self) -> bool:
        """Return whether the model runs (a speed was accepted and the clock read)."""
        return self._t0 is not None

    @property
    def model_start_ns(self) -> int | None:
        """Return the model start t0 (the time of step 0), ns; None before the start."""
        return self._t0

    @property
    def chainage(self) -> float:
        """Return the carbody-centre chainage of the next model step, m."""
        return self._chainage.chainage

    def last_step_chainage(self) -> tuple[int, float] | None:
        """Return (model time ns, carbody-centre chainage m) of the last step, or None."""
        stamp = self.model_time_ns()
        return None if stamp is None or self._s_last is None else (stamp, self._s_last)

    @property
    def speed(self) -> float | None:
        """Return the speed held, m/s (None before the first accepted one)."""
        return self._speed_in.speed

    @property
    def speed_arrival_ns(self) -> int | None:
        """Return when (node clock, ns) the speed held arrived (None before the first)."""
        return self._speed_in.arrival

    @property
    def profile_buffer(self) -> ProfileBuffer:
        """Return the stored profile (its coverage and what lies ahead of a chainage)."""
        return self._buffer

    @property
    def lead_offset_m(self) -> float:
        """Return the leading axle's offset ahead of the carbody centre, m."""
        return self._lead

    @property
    def chainage_estimator(self) -> ChainageEstimator:
        """Return the chainage estimator (odometer scale, slew, last fix)."""
        return self._chainage

    @property
    def lags(self) -> list[int]:
        """Return each lag recorded since the last health report, ns."""
        return self._lags

    @property
    def stored_profile_samples(self) -> int:
        """Return the profile samples in the buffer (at most config.max_profile_samples())."""
        return len(self._buffer)

    def model_time_ns(self) -> int | None:
        """Return the time of the last computed model step, ns (None before the start)."""
        if self._t0 is None or self._k_next == 0:
            return None
        return self._step_time(self._k_next - 1)

    def _step_time(self, k: int | np.ndarray) -> int | np.ndarray:
        return self._t0 + (k * NS) // self.config.model_rate

    def set_damping(self, zeta_b: float, zeta_c: float) -> int | None:
        """
        Re-discretise with new damping ratios, keeping the physical state (no jump).

        Return the model time (ns) of the first step computed with them (None if the model
        has not started yet).
        """
        self._stepper.set_damping(zeta_b=zeta_b, zeta_c=zeta_c)
        self.damping_changed_ns = self._step_time(self._k_next) if self._t0 is not None \
            else None
        return self.damping_changed_ns

    def observe_clock(self, now_ns: int, steady_ns: int | None = None) -> bool:
        """
        Note the clock; on a jump back (bag loop) restart the session. Return True if so.

        ``steady_ns`` (a monotonic wall clock, if given) tells when the clock last moved, so
        that a stopped clock (``/clock`` paused or ended) is reported.
        """
        last = self._last_now
        self._last_now = now_ns
        if steady_ns is not None:
            self._steady_ns = steady_ns
            if now_ns != last or self._clock_moved_steady is None:
                self._clock_moved_steady = steady_ns
        if last is not None and now_ns < last - CLOCK_JUMP_BACK_NS:
            self.last_reset = (f'clock jumped back by {(last - now_ns) / NS:.3f} s: model, '
                               'speed, profile and comfort restarted')
            self.note(Event.CLOCK_JUMP_BACK, detail=self.last_reset)
            self._restart()
            return True
        return False

    def clock_stopped_s(self) -> float:
        """Return for how long (steady time, s) the clock has not moved; 0 if unknown."""
        if self._steady_ns is None or self._clock_moved_steady is None:
            return 0.0
        return (self._steady_ns - self._clock_moved_steady) / NS

    # -- inputs -----------------------------------------------------------------------------
    def offer_speed(self, stamp_ns: int, speed: float, now_ns: int) -> Event | None:
        """
        Take a speed sample (m/s); return None if accepted, else the rejection.

        A zero stamp (``ros2 topic pub`` leaves the header empty) is taken as ``now_ns``
        (counted as Event.SPEED_ZERO_STAMP), so hand-made messages are not duplicates:
        several taken in one tick (one ``now_ns``) keep their arrival order, 1 ns apart.
        """
        self.observe_clock(now_ns)
        self.counts['speed_received'] += 1
        reason = self._speed_in.offer(stamp_ns, speed, now_ns, self.note)
        if reason is None:
            self.counts['speed_accepted'] += 1
        return reason

    def shed(self, event: Event, count: int) -> None:
        """Count input the node could not take (received and rejected as shed)."""
        if count > 0:
            self.counts[event.source + '_received'] += count
            self.note(event, count)

    def speed_stale(self, now_ns: int) -> bool:
        """Return whether no speed was accepted within ``speed_timeout``."""
        return self._speed_in.stale(now_ns)

    def offer_profile(self, chainage: np.ndarray, eta: np.ndarray, now_ns: int) -> None:
        """Queue profile samples (m, m); they reach the buffer at the next advance."""
        self.observe_clock(now_ns)
        chainage = np.asarray(chainage, dtype=float).ravel()
        eta = np.asarray(eta, dtype=float).ravel()
        if chainage.shape != eta.shape:
            self.reject_profile_message(max(chainage.size, eta.size),
                                        'chainage and irregularity of different lengths')
            return
        if self._queued.add(chainage, eta):
            self.flush_profile()

    def reject_profile_message(self, count: int = 1, detail: str = '') -> None:
        """Count a profile message that could not be read at all (``count`` samples)."""
        self.counts['profile_received'] += count
        self.note(Event.PROFILE_MALFORMED, count, detail)

    def flush_profile(self) -> None:
        """Move the queued profile samples into the buffer, counting what it refused."""
        if not self._queued.size:
            return
        result = self._buffer.add(*self._queued.take())
        self.counts['profile_received'] += result.received
        self.counts['profile_accepted'] += result.accepted
        self.counts['profile_replaced'] += result.replaced
        self.counts['profile_dropped'] += result.dropped
        for reason, event in _PROFILE_EVENTS.items():
            self.note(event, getattr(result, reason))

    def _profile_due(self, now_ns: int) -> bool:
        """Return whether the queued profile must reach the buffer before this advance."""
        reach = (self.chainage + self._lead + self.config.profile_max_gap
                 + (self.speed or 0.0) * PROFILE_FLUSH_REACH_S)
        return self._queued.due(now_ns, reach)

    def _limit_profile_ahead(self, s_center: float) -> None:
        """Refuse profile samples more than profile_max_length ahead of the leading axle."""
        self._buffer.refuse_beyond(s_center + self._lead + self.config.profile_max_length)

    # -- model ------------------------------------------------------------------------------
    def advance(self, now_ns: int, steady_ns: int | None = None) -> Block | None:
        """Run every model step whose time is <= ``now_ns``; return the output samples."""
        self.observe_clock(now_ns, steady_ns)
        if self._profile_due(now_ns):
            self.flush_profile()
            self._queued.flushed_ns = now_ns
        speed = self._speed_in.speed
        if now_ns <= 0 or speed is None:
            return None
        if self._speed_in.newly_stale(now_ns):
            self.note(Event.SPEED_STALE, detail=f'{speed:.2f} m/s')
        rate = self.config.model_rate
        if self._t0 is None:
            self._t0 = now_ns
            self._k_next = 0
        k_last = ((now_ns - self._t0) * rate) // NS
        n = k_last - self._k_next + 1
        if n <= 0:
            return None
        if n > max(1, int(self.config.max_catchup * rate)):
            # The clock leapt ahead (a stall or a sim-time jump): do not compute minutes of
            # steps; move the train on with the held speed and restart the model from rest.
            gap_s = (now_ns - self._step_time(self._k_next)) / NS
            self.last_reset = (f'clock jumped ahead by {gap_s:.3f} s (> max_catchup): '
                               'model restarted from rest')
            self.note(Event.CLOCK_JUMP_FORWARD, detail=self.last_reset)
            self._chainage.skip(speed, gap_s)
            self._stepper.reset()
            self._t0, self._k_next, n = now_ns, 0, 1
        k = np.arange(self._k_next, self._k_next + n)
        s = self._chainage.advance(speed, n, rate, self._step_time(self._k_next))
        self._s_last = float(s[-1])
        self._k_next += n
        eta, covered = self._buffer.axle_inputs(s, self._offsets)
        all_covered = covered.all(axis=1)
        self.counts['steps'] += n
        uncovered = ~covered
        if uncovered.any():
            self.note(Event.STEPS_UNCOVERED, int(np.count_nonzero(~all_covered)))
            for axle in range(4):
                self.counts[f'steps_uncovered_axle{axle + 1}'] += int(
                    np.count_nonzero(uncovered[:, axle]))
        y = self._stepper.step_block(eta)
        pick = (k % self.config.decimation) == 0
        if not pick.any():
            return None
        stamps = np.asarray(self._step_time(k[pick]), dtype=np.int64)
        block = Block(stamps=stamps, accel=y[pick], covered=all_covered[pick],
                      chainage=s[pick])
        if self._monitors:
            self._comfort_queue.append(block)
            self._comfort_queued += stamps.size
            if self._comfort_queued >= COMFORT_BATCH:
                self._feed_comfort()
        self.counts['outputs'] += int(stamps.size)
        self._last_output_ns = int(stamps[-1])
        self._buffer.discard_before(float(s[-1]) + self._rear - KEEP_BEHIND_M)
        self._limit_profile_ahead(float(s[-1]))
        return block

    def offer_fix(self, stamp_ns: int, chainage: float, now_ns: int) -> Event | None:
        """
        Take a position fix (carbody-centre chainage m at a stamp); return the rejection.

        Small errors are slewed in (no jump), large ones re-anchor: the model restarts from
        rest (its state belongs to another place) and the profile is dropped if the train
        moved back (the track source re-sends it); see track/chainage.py.
        """
        self.observe_clock(now_ns)
        self.counts['fix_received'] += 1
        before = self.chainage
        result = self._chainage.offer(int(stamp_ns), chainage, now_ns)
        if not result.accepted:
            event = Event('fix_rejected_' + result.reason)
            self.note(event, detail=f'{chainage!r} m stamped {stamp_ns / NS:.6f} s'
                      + (f', {result.error_m:+.6g} m off' if math.isfinite(result.error_m)
                         else ''))
            return event
        if result.action != REANCHORED:  # a re-anchor is counted by its event
            self.counts['fix_' + result.action] += 1
        else:
            self.last_reset = (f'position fix {result.error_m:+.1f} m off the estimate: '
                               f'chainage re-anchored to {self.chainage:.1f} m, model '
                               'restarted from rest')
            self.note(Event.FIX_REANCHORED, detail=self.last_reset)
            self._stepper.reset()
            if self.chainage < before:
                self._buffer.clear()
            self._limit_profile_ahead(self.chainage)
        return None

    def note_lag(self, now_ns: int) -> None:
        """Record the lag from the clock to the last published sample (call after publishing)."""
        if self._last_output_ns is not None:
            self.lag_ns = now_ns - self._last_output_ns
            self._lags.append(self.lag_ns)

    # -- health -----------------------------------------------------------------------------
    def health(self, now_ns: int) -> list[Health]:
        """Return the statuses of speed, profile, model and chainage since the last call."""
        self.flush_profile()
        statuses = self._status.report(now_ns)
        self._lags = []
        return statuses
