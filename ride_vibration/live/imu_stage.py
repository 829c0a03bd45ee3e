"""
Measured carbody accelerations in the node, ROS-free: checks, resampling, comfort, health.

Each ``carbody/imu/<point>`` (sensor_msgs/Imu, vertical = ``linear_acceleration.z``, z up)
reaches :class:`MeasuredInputs` as (stamp ns, value) arrays. A sample is rejected, and counted
as an :class:`~ride_vibration.events.Event`, when its frame_id is not its point's
(``IMU_FRAMES``), it is not finite, at or beyond the sensor's range (``saturation``: a
clipped reading is no acceleration), stamped more than ``STAMP_LEAD_S`` ahead of the node's
clock or ``STAMP_AGE_S`` behind it (a stamp is untrusted: one far off would set the sensor's
order, and the span resampled, for good), or at or before the last accepted one. Gravity
(REP 145: an accelerometer reports +9.80665 m/s² up at rest) is removed unless the sensor
already removes it. The rate is found from the first ``RATE_SAMPLES`` intervals and must be
100-2000 Hz; each later window of as many intervals whose median departs by more than
``RATE_CHANGE`` is a rate change (counted): the rate is found again, and refused if out of
range.

Resampling onto the model's output grid: :mod:`ride_vibration.live.imu_resampler`.

Per measured point the same comfort monitor as the predicted one gives Cc_z, N_MV,z and Wz
(``ride_comfort``, status ``ride comfort measured: <frame>``); predicted and measured samples
of the same stamps feed :class:`~ride_vibration.live.suspension_health.SuspensionHealth`. A sensor
that stays silent for ``SILENT_S`` is left out of the health monitor (which then restarts on
the sensors that remain); one that never sent anything is absent from every output. A sensor
whose last message held no reading in range (all saturated or not finite, each rejected) is a
fault: it leaves the health monitor as a silent one does, and ``suspension_health`` is ERROR
naming it until it measures again (a frozen one the monitor finds itself). The same pairs,
with their speed and chainage, feed the live track estimate
(:mod:`~ride_vibration.live.track_quality`); its inversions and the damping estimate run in
one worker process (:mod:`~ride_vibration.live.estimation_worker`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from concurrent.futures import Future
from typing import Callable, Iterator, Sequence

import numpy as np

from ride_vibration import topics as tp
from ride_vibration.events import IMU_REJECTIONS, Event
from ride_vibration.live.estimation_worker import EstimationWorker
from ride_vibration.live.imu_resampler import GAP_INTERVALS, StreamingResampler
from ride_vibration.live.imu_sensor import IMU_RATE_RANGE, SATURATION, fault_message, sensor_fault
from ride_vibration.live.pipeline import Block, PipelineConfig
from ride_vibration.live.pipeline_status import Health
from ride_vibration.live.suspension_health import (NOISE_BAND, STATUS_NAME, HealthConfig,
                                                   SuspensionHealth)
from ride_vibration.live.track_quality import LiveTrackQuality
from ride_vibration.params import POINTS, VehicleParams
from ride_vibration.units import NS

#: Intervals that set a sensor's rate (their median).
RATE_SAMPLES = 32
#: A window of RATE_SAMPLES intervals whose median rate departs from the rate found by more
#: than this fraction is a rate change (jitter moves a median far less).
RATE_CHANGE = 0.1
#: Samples stamped further ahead of the node's clock than this are rejected, s: the clocks of
#: two machines agree far better (a position fix may lead by as much, FixPolicy.max_lead_s).
STAMP_LEAD_S = 1.0
#: Samples stamped further behind the node's clock than this are rejected, s: the queue of
#: an IMU topic holds 5 s at 200 Hz, and a sample older than the pairing ring is unused.
STAMP_AGE_S = 10.0
#: Characters of a rejected frame_id quoted in the log.
FRAME_QUOTE = 60
#: A sensor silent for this long leaves the health monitor, s.
SILENT_S = 2.0
#: Predicted samples wait this long for the measured ones of their stamps, s.
PAIR_WAIT_S = 1.0


@dataclasses.dataclass(frozen=True)
class MeasuredConfig:
    """The measured inputs' settings: gravity, range (m/s²), health monitor, track sections."""

    gravity_removed: bool = False
    saturation: float = SATURATION
    health: HealthConfig | None = None
    #: Length of the sections of the live track estimate, m (:mod:`.track_quality`).
    track_section_m: float = 200.0


class _Sensor:
    """One IMU: its checks, its rate, its resampler and its comfort monitor."""

    def __init__(self, point: str, make_comfort: Callable[[], object]) -> None:
        self.point = point
        self.make_comfort = make_comfort
        self.counts: dict[str, int] = {'received': 0, 'accepted': 0, 'gaps': 0,
                                       'rate_changes': 0}
        self.counts.update({e.reason: 0 for e in IMU_REJECTIONS})
        self.last_stamp: int | None = None
        self.last_arrival: int | None = None
        #: Why the last message measured nothing (no reading in range), or None.
        self.fault: str | None = None
        self.restart()

    def restart(self) -> None:
        self.find_rate()
        self.comfort = self.make_comfort()
        self.samples_out = 0

    def find_rate(self) -> None:
        """Forget the rate and the resampler: the next RATE_SAMPLES intervals find them."""
        self.rate_hz: float | None = None
        self.resampler: StreamingResampler | None = None
        self.held: list[tuple[np.ndarray, np.ndarray]] = []
        self.last_pushed: int | None = None
        self.intervals: list[np.ndarray] = []

    def rate_change(self, stamps: np.ndarray) -> float | None:
        """Return the rate of the window these stamps complete if it departs from the rate."""
        d = np.diff(stamps if self.last_pushed is None else
                    np.concatenate(([self.last_pushed], stamps)))
        self.last_pushed = int(stamps[-1])
        self.intervals.append(d)
        if sum(i.size for i in self.intervals) < RATE_SAMPLES:
            return None
        rate = NS / float(np.median(np.concatenate(self.intervals)))
        self.intervals = []
        return rate if abs(rate / self.rate_hz - 1.0) > RATE_CHANGE else None


class MeasuredInputs:
    """
    The IMUs beside the model: measured comfort per point, suspension health, track quality.

    ``note(event, count, detail)`` is the pipeline's counter (Pipeline.note). Call
    :meth:`offer` with each point's samples, :meth:`take_block` with each predicted block,
    :meth:`take_track_sections` for the track sections finished.
    """

    def __init__(self, params: VehicleParams, config: PipelineConfig,
                 measured: MeasuredConfig, note: Callable[..., None],
                 make_comfort: Callable[[], object] | None = None) -> None:
        """Know the vehicle (for the health monitor) and the output grid's rate."""
        self.params, self.config, self.measured, self._note = params, config, measured, note
        self._make_comfort = make_comfort or config.comfort_monitor
        rate = float(config.output_rate)
        #: None when the output grid is too slow for the health monitor's noise band.
        self.health_config: HealthConfig | None = None
        if rate > 2 * NOISE_BAND[1]:
            self.health_config = dataclasses.replace(measured.health or HealthConfig(),
                                                     rate_hz=rate)
            # The monitor never estimates inline: _maybe_estimate runs it beside the loop.
            self._monitor_config = dataclasses.replace(self.health_config,
                                                       estimate_period_s=math.inf)
        self.sensors: dict[str, _Sensor] = {}
        self._t0: int | None = None
        self.worker = EstimationWorker()
        #: The live track estimate (None where the health monitor is off: no pairs).
        self.track = None if self.health_config is None else LiveTrackQuality(
            params, rate, measured.track_section_m, self.worker.submit)
        self._estimating: tuple[SuspensionHealth, Future] | None = None
        self._restart_grid(None)

    # -- grid -------------------------------------------------------------------------------
    def _restart_grid(self, t0: int | None) -> None:
        """Follow a new model start: resamplers, pairs, comfort, health, track stretch afresh."""
        self._t0 = t0
        if getattr(self, 'track', None) is not None:
            self.track.end_stretch()
        for sensor in self.sensors.values():
            sensor.restart()
        cap = int(4 * PAIR_WAIT_S * self.config.output_rate) + 1
        self._cap = cap
        self._pred = np.full((cap, 6), np.nan)   # accel x3, speed, covered, chainage
        self._meas = {point: np.full(cap, np.nan) for point in POINTS}
        self._j_pred = -1                        # newest predicted grid index
        self._j_pair = 0                         # next grid index to pair
        self.health: SuspensionHealth | None = None
        self._health_points: tuple[str, ...] = ()
        self._estimate_at = 0.0
        self._estimating = None

    def follow(self, model_start_ns: int | None) -> None:
        """Restart with the pipeline's model (a new t0: bag loop, clock jump, re-anchor)."""
        if model_start_ns != self._t0:
            self._restart_grid(model_start_ns)

    # -- input ------------------------------------------------------------------------------
    def offer(self, point: str, stamps_ns: np.ndarray, z: np.ndarray, now_ns: int,
              frames: Sequence[str] | None = None) -> int:
        """
        Check a point's samples (m/s², gravity included unless removed); return accepted.

        ``frames``: the samples' frame_id, each to be the point's (None: not checked).
        """
        sensor = self.sensors.get(point)
        if sensor is None:
            sensor = self.sensors[point] = _Sensor(point, self._make_comfort)
            self._start_worker()
        stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
        z = np.asarray(z, dtype=float)
        n = stamps_ns.size
        sensor.counts['received'] += n
        if n == 0:
            return 0
        sensor.last_arrival = now_ns
        if now_ns > 0 and sensor.last_stamp is not None and \
                sensor.last_stamp > now_ns + STAMP_LEAD_S * NS:
            sensor.last_stamp = None  # the clock went back (a bag loop): a new sequence
        bad: dict[Event, np.ndarray] = {}
        ok = np.ones(n, bool)
        for event, mask in self._checks(point, stamps_ns, z, now_ns, frames):
            bad[event] = ok & mask   # each sample counted once, under its first reason
            ok &= ~mask
        # No reading in range at all: a dead sensor (frozen ones are the monitor's to find).
        sensor.fault = sensor_fault(z, self.measured.saturation, frozen=False)
        # Stamps must increase: each must be later than every accepted one before it (the
        # running maximum of the valid stamps: a refused one never exceeds it).
        low = np.iinfo(np.int64).min
        running = np.maximum.accumulate(np.where(ok, stamps_ns, low))
        prior = np.concatenate(([low if sensor.last_stamp is None else sensor.last_stamp],
                                running[:-1]))
        prior = np.maximum(prior, low if sensor.last_stamp is None else sensor.last_stamp)
        keep = ok & (stamps_ns > prior)
        bad[Event.IMU_DUPLICATE_STAMP] = ok & (stamps_ns == prior)
        bad[Event.IMU_OUT_OF_ORDER] = ok & (stamps_ns < prior)
        if keep.any():
            sensor.last_stamp = int(running[-1])
        for event, mask in bad.items():
            count = int(np.count_nonzero(mask))
            if count:
                sensor.counts[event.reason] += count
                first = int(np.flatnonzero(mask)[0])
                self._note(event, count, _detail(point, event, int(stamps_ns[first]),
                                                 float(z[first]), now_ns,
                                                 frames[first] if frames is not None else ''))
        accepted = int(np.count_nonzero(keep))
        sensor.counts['accepted'] += accepted
        if accepted:
            value = z[keep] - (0.0 if self.measured.gravity_removed else tp.GRAVITY)
            self._take(sensor, stamps_ns[keep], value)
        return accepted

    def _checks(self, point: str, stamps_ns: np.ndarray, z: np.ndarray, now_ns: int,
                frames: Sequence[str] | None) -> Iterator[tuple[Event, np.ndarray]]:
        """Yield (rejection, samples it applies to) in the order of precedence."""
        if frames is not None:
            expected = tp.IMU_FRAMES[point]
            yield Event.IMU_FRAME, np.fromiter((f != expected for f in frames), bool, len(frames))
        yield Event.IMU_NON_FINITE, ~np.isfinite(z)
        with np.errstate(invalid='ignore'):
            saturated = np.abs(z) >= self.measured.saturation
        yield Event.IMU_SATURATED, saturated
        if now_ns > 0:  # a clock that runs (sim time before /clock reads 0)
            yield Event.IMU_FUTURE, stamps_ns > now_ns + int(STAMP_LEAD_S * NS)
            yield Event.IMU_STALE, stamps_ns < now_ns - int(STAMP_AGE_S * NS)

    def shed(self, point: str, count: int) -> None:
        """Count IMU samples the middleware overwrote before the node took them."""
        self._refuse(point, Event.IMU_SHED, count)

    def malformed(self, point: str, count: int) -> None:
        """Count IMU messages too short to hold their linear acceleration (truncated)."""
        self._refuse(point, Event.IMU_MALFORMED, count)

    def _refuse(self, point: str, event: Event, count: int) -> None:
        if count > 0:
            sensor = self.sensors.get(point)
            if sensor is None:
                sensor = self.sensors[point] = _Sensor(point, self._make_comfort)
            sensor.counts['received'] += count
            sensor.counts[event.reason] += count
            self._note(event, count, point)

    def _take(self, sensor: _Sensor, stamps: np.ndarray, value: np.ndarray) -> None:
        """Find the rate from the first samples, then resample onto the grid."""
        if self._t0 is None:
            return  # no grid before the model starts
        if sensor.resampler is not None:
            rate = sensor.rate_change(stamps)
            if rate is not None:
                sensor.counts['rate_changes'] += 1
                self._note(Event.IMU_RATE_CHANGED, 1, f'{sensor.point}: {rate:.1f} Hz after '
                           f'{sensor.rate_hz:.1f} Hz')
                sensor.find_rate()
        if sensor.resampler is None:
            sensor.held.append((stamps, value))
            t = np.concatenate([s for s, _ in sensor.held])
            if t.size <= RATE_SAMPLES:
                return
            rate = NS / float(np.median(np.diff(t)))
            lo, hi = IMU_RATE_RANGE
            if not lo * 0.99 <= rate <= hi * 1.01:
                sensor.counts['rate'] += t.size
                self._note(Event.IMU_RATE, t.size, f'{sensor.point} at {rate:.1f} Hz; '
                           f'measured accelerations must be {lo:g}..{hi:g} Hz')
                sensor.held = []
                return
            sensor.rate_hz = rate
            sensor.resampler = StreamingResampler(rate, self.config.output_rate, self._t0)
            sensor.last_pushed = int(t[-1])
            stamps = t
            value = np.concatenate([v for _, v in sensor.held])
            sensor.held = []
        j, values, gap = sensor.resampler.push(stamps, value)
        if gap:
            sensor.counts['gaps'] += 1
            self._note(Event.IMU_GAP, 1, f'{sensor.point}: no sample for more than '
                       f'{GAP_INTERVALS} intervals')
        if j.size:
            sensor.comfort.update(values, np.ones(j.size, bool))
            sensor.samples_out += int(j.size)
            self._store(self._meas[sensor.point], j, values)

    def _store(self, ring: np.ndarray, j: np.ndarray, values: np.ndarray) -> None:
        """Keep the values of grid indices not paired yet and within the ring's reach."""
        keep = (j >= self._j_pair) & (j < self._j_pair + self._cap)
        ring[j[keep] % self._cap] = values[keep]

    # -- pairing and health ----------------------------------------------------------------
    def take_block(self, block: Block | None, speed_mps: float | None, now_ns: int) -> None:
        """Pair a predicted block with the measured samples of its stamps; feed the health."""
        if self._t0 is None:
            return
        if block is not None and block.stamps.size:
            j = ((block.stamps - self._t0) * self.config.output_rate + NS // 2) // NS
            chainage = block.chainage if block.chainage is not None else np.full(j.size, np.nan)
            rows = np.column_stack([block.accel, np.full(j.size, speed_mps or 0.0),
                                    block.covered.astype(float), chainage])
            self._store(self._pred, j, rows)
            self._j_pred = max(self._j_pred, int(j[-1]))
        self._pair(now_ns)

    def _active_points(self, now_ns: int) -> tuple[str, ...]:
        return tuple(p for p in POINTS if p in self.sensors
                     and self.sensors[p].resampler is not None
                     and self.sensors[p].last_arrival is not None
                     and self.sensors[p].fault is None
                     and now_ns - self.sensors[p].last_arrival < SILENT_S * NS)

    def _pair(self, now_ns: int) -> None:
        points = self._active_points(now_ns)
        if self.health_config is None:
            points = ()
        if points != self._health_points:
            self._health_points = points
            self.health = (SuspensionHealth(self.params, points, self._monitor_config)
                           if points else None)
        if self._j_pred < self._j_pair:
            return
        if not points or self._j_pred - self._j_pair >= self._cap - 1:
            # Nothing to pair with, or the pairing fell a ring behind: start after the newest.
            self._pred[:] = np.nan
            for ring in self._meas.values():
                ring[:] = np.nan
            self._j_pair = self._j_pred + 1
            return
        wait = int(PAIR_WAIT_S * self.config.output_rate)
        first = self._j_pair % self._cap
        if self._j_pair >= self._j_pred - wait and not all(
                math.isfinite(self._meas[p][first]) for p in points):
            # The oldest row may still complete and is not measured yet: nothing pairs now
            # (the test below, on that row alone; the IMUs come in batches, so most ticks).
            self._maybe_estimate()
            return
        span = np.arange(self._j_pair, self._j_pred + 1, dtype=np.int64)
        idx = span % self._cap
        pred = self._pred[idx]
        meas = np.column_stack([self._meas[p][idx] for p in points])
        complete = np.isfinite(meas).all(axis=1)
        # Pair up to the first incomplete row that may still complete; older ones are lost.
        stale = span < self._j_pred - wait
        stop = np.flatnonzero(~complete & ~stale)
        end = int(stop[0]) if stop.size else span.size
        take = complete[:end]
        if take.any():
            self.health.update(pred[:end][take, :3], meas[:end][take], pred[:end][take, 3],
                               pred[:end][take, 4] > 0.5)
            self.track.add(span[:end][take], meas[:end][take], pred[:end][take, 3],
                           pred[:end][take, 5], points)
        self._pred[idx[:end]] = np.nan
        for p in POINTS:
            self._meas[p][idx[:end]] = np.nan
        self._j_pair += end
        self._maybe_estimate()

    def _maybe_estimate(self) -> None:
        """
        Estimate the effective damping beside the node's loop, in a worker process.

        The worker (:mod:`~ride_vibration.live.estimation_worker`) runs on a copy of the
        monitor.
        """
        health, cfg = self.health, self.health_config
        if health is None or health.observed_s < cfg.min_observation_s:
            return
        if self._estimating is not None and self._estimating[1].done():
            monitor, future = self._estimating
            self._estimating = None
            if future.exception() is None and monitor is health:
                health.adopt_estimate(future.result())
        if self._estimating is None and health.observed_s - self._estimate_at >= \
                cfg.estimate_period_s:
            self._start_worker()
            self._estimate_at = health.observed_s
            self._estimating = (health, self.worker.submit(_estimate, copy.deepcopy(health)))

    def _start_worker(self) -> None:
        """Start the estimation process at the first IMU sample (its imports take seconds)."""
        if self.health_config is not None:
            self.worker.start(_warm_up)

    def close(self) -> None:
        """Stop the estimation process now (:meth:`EstimationWorker.close`)."""
        self._estimating = None
        self.worker.close()

    def take_track_sections(self) -> list[dict]:
        """Return the live track estimate's sections finished since the last call."""
        return self.track.take() if self.track is not None else []

    # -- status -----------------------------------------------------------------------------
    def comfort_points(self) -> list[tuple[str, object]]:
        """Return (point, comfort monitor) of each sensor with resampled samples."""
        return [(p, self.sensors[p].comfort) for p in POINTS
                if p in self.sensors and self.sensors[p].samples_out]

    def statuses(self, now_ns: int) -> list[Health]:
        """Return the ``measured inputs`` and ``suspension_health`` status; none without IMUs."""
        if not self.sensors:
            return []
        values: dict[str, object] = {}
        parts, level = [], tp.OK
        for point in POINTS:
            sensor = self.sensors.get(point)
            if sensor is None:
                continue
            for key, count in sensor.counts.items():
                name = key if key in ('received', 'accepted', 'gaps', 'rate_changes') \
                    else f'rejected_{key}'
                values[f'{point}_{name}'] = count
            values[f'{point}_rate_hz'] = sensor.rate_hz if sensor.rate_hz else float('nan')
            rejected = sum(sensor.counts[e.reason] for e in IMU_REJECTIONS)
            silent = sensor.last_arrival is None or now_ns - sensor.last_arrival >= \
                SILENT_S * NS
            text = (f'{point} silent' if silent else
                    f'{point} {sensor.rate_hz:.0f} Hz' if sensor.rate_hz else
                    f'{point} finding its rate')
            if rejected:
                text += f' ({rejected} rejected)'
                level = max(level, tp.WARN)
            if sensor.counts['rate_changes']:
                text += f' (rate changed x{sensor.counts["rate_changes"]})'
                level = max(level, tp.WARN)
            if silent:
                level = max(level, tp.WARN)
            parts.append(text)
        values['gravity_removed_by_sensor'] = self.measured.gravity_removed
        values['saturation_mps2'] = self.measured.saturation
        if self.track is not None:
            values.update({f'track_sections_{k}': n for k, n in self.track.counts.items()})
        statuses = [Health('measured inputs', level, '; '.join(parts), values)]
        statuses.append(self._health_status())
        return statuses

    def _health_status(self) -> Health:
        faults = {p: s.fault for p, s in self.sensors.items() if s.fault is not None}
        status = self._monitor_status()
        if not faults:
            return status
        message = fault_message(faults) + (f'; {status.message}' if status.level else '')
        values = {**status.values, **{f'{p}_sensor_fault': why for p, why in faults.items()}}
        return Health(STATUS_NAME, tp.ERROR, message, values)

    def _monitor_status(self) -> Health:
        if self.health_config is None:
            return Health(STATUS_NAME, tp.OK, f'off: output_rate {self.config.output_rate} Hz '
                          f'is at or below {2 * NOISE_BAND[1]:g} Hz (the noise band)',
                          {'warming_up': True})
        if self.health is None:
            return Health(STATUS_NAME, tp.OK, 'no measured acceleration on the output grid '
                          'yet (model not started or IMU silent)', {'warming_up': True})
        level, message, values = self.health.status()
        values = {'points': ','.join(self._health_points), **values}
        return Health(STATUS_NAME, level, message, values)


def _detail(point: str, event: Event, stamp: int, value: float, now_ns: int, frame: str) -> str:
    """Return what a rejected sample was, for the log."""
    text = f'{point}: {value!r} m/s2 stamped {stamp / NS:.6f} s'
    if event is Event.IMU_FRAME:
        return text + f' in frame {frame[:FRAME_QUOTE]!r}, not {tp.IMU_FRAMES[point]!r}'
    if event in (Event.IMU_FUTURE, Event.IMU_STALE):
        return text + (f", {(stamp - now_ns) / NS:+.6g} s from the node's clock (taken: "
                       f'-{STAMP_AGE_S:g} to +{STAMP_LEAD_S:g} s)')
    return text


def _estimate(monitor: SuspensionHealth) -> dict[str, float]:
    """Return the monitor's effective damping (run in the worker process)."""
    return monitor.effective_damping()


def _warm_up() -> None:
    """Do nothing: the worker imports this module (the estimates' code) to run it."""
