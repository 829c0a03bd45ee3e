"""
Synthetic sessions, ROS-free: what telemetry_sim and the node would publish, as arrays.

A session is the node's computation done offline, in blocks (:class:`BlockSimulator`, not
the streaming stepper), with the node's timing rules (``live/pipeline.py``):

- speed messages every 1/``speed_rate`` s from the start t0, each the speed profile at its
  stamp; the model runs on the grid t_k = t0 + k/model_rate (integer ns, as the node) and
  holds the last speed stamped at or before t_k (zero-order hold);
- carbody-centre chainage s_0 = origin, s_(k+1) = s_k + v_k/model_rate;
- the profile under the four axles (eq 2 offsets) by the node's :class:`ProfileBuffer`
  (linear interpolation, gaps over ``profile_max_gap`` are zero excitation);
- every (model_rate/output_rate)-th model step, starting with k = 0, is an output sample
  stamped t_k (decimation by picking, no anti-alias filter: what the node publishes);
- ride comfort every ``comfort_period`` s from one :class:`ComfortMonitor` per point fed with
  the output samples stamped up to then (the node's monitors and their parameters).

The profile is published as telemetry_sim does: a seeded synthetic profile from a track
spectrum, or a surveyed line (``survey``, a :class:`Survey` read by ``track.survey``; the
session then starts with the carbody centre at ``chainage_origin_m`` on the line). The first
part (from ``BEHIND_M`` behind the rear axle to ``lookahead`` ahead of the leading one) goes
out ``profile_preload`` s before the first speed message, then the samples the look-ahead
reaches, every ``segment_period`` s as one segment (PointCloud2) or at each speed tick as
single samples (PointStamped). ``run_model`` is shared with the re-simulation of a recorded
session (``analyze --resimulate``).
"""

from __future__ import annotations

import csv
import dataclasses
import math
import pathlib
from typing import Sequence

import numpy as np

from ride_vibration.analysis.session_chainage import held_speed
from ride_vibration.bounded_file import open_bounded_text
from ride_vibration.comfort.monitor import ComfortSnapshot
from ride_vibration.errors import RideVibrationError
from ride_vibration.live.pipeline import PipelineConfig
from ride_vibration.model.statespace import BlockSimulator
from ride_vibration.params import POINTS, VehicleParams
from ride_vibration.track.profile import ProfileBuffer, axle_offsets, synthesize_profile
from ride_vibration.track.spectra import track_spectrum
from ride_vibration.track.survey import Survey
from ride_vibration.units import NS

#: Stamp of the first speed message of a simulated session: 2024-01-01T00:00:00Z, fixed so
#: that one set of options always gives the same bag.
START_NS = 1_704_067_200 * NS
#: telemetry_sim's defaults: profile behind the rear axle at the start (m), preload time (s).
BEHIND_M = 10.0
PROFILE_PRELOAD_S = 1.0
PROFILE_FORMS = ('segments', 'samples')
#: Single profile samples go out at most at this rate (telemetry_sim's MAX_SAMPLE_RATE).
MAX_SAMPLE_RATE = 2500.0
#: Model steps per block of the offline run (bounded temporaries on long sessions).
_CHUNK_STEPS = 1 << 16


#: The largest speed-profile CSV read (a day at 10 Hz is ~20 MB): its rows are parsed into
#: Python lists, about ten times the file's size in memory.
MAX_SPEED_PROFILE_BYTES = 64 * 2 ** 20


@dataclasses.dataclass(frozen=True)
class SpeedProfile:
    """Train speed against time since the start: linear between points, held beyond them."""

    t_s: np.ndarray
    speed_mps: np.ndarray

    @classmethod
    def constant(cls, speed_mps: float) -> SpeedProfile:
        """Return a constant speed (m/s)."""
        return cls(np.array([0.0]), np.array([_speed(speed_mps, 'speed')]))

    @classmethod
    def from_csv(cls, path: str | pathlib.Path) -> SpeedProfile:
        """
        Read a CSV with a header: ``t`` (s) and ``speed_kmh`` or ``speed_mps``.

        t must be finite and strictly increasing, speeds finite and >= 0; other columns are
        ignored. Errors are one line naming the file and row.
        """
        path = pathlib.Path(path)
        try:
            with open_bounded_text(path, MAX_SPEED_PROFILE_BYTES, newline='') as f:
                rows = list(csv.reader(f))
        except (OSError, UnicodeDecodeError) as err:
            raise RideVibrationError(f'{path}: cannot read ({err})') from None
        rows = [row for row in rows if any(cell.strip() for cell in row)]
        if not rows:
            raise RideVibrationError(f'{path}: empty speed profile')
        header = [cell.strip().lower() for cell in rows[0]]
        unit = next((u for u in ('speed_mps', 'speed_kmh') if u in header), None)
        if 't' not in header or unit is None:
            raise RideVibrationError(f'{path}: header must name t and speed_kmh or speed_mps, '
                                     f'got {",".join(header)}')
        it, iv = header.index('t'), header.index(unit)
        t, v = [], []
        for line, row in enumerate(rows[1:], start=2):
            try:
                t.append(float(row[it]))
                v.append(float(row[iv]))
            except (IndexError, ValueError):
                raise RideVibrationError(f'{path}:{line}: expected numbers in t and {unit}, '
                                         f'got {",".join(row)}') from None
            if not (math.isfinite(t[-1]) and math.isfinite(v[-1])):
                raise RideVibrationError(f'{path}:{line}: t and {unit} must be finite')
            if v[-1] < 0:
                raise RideVibrationError(f'{path}:{line}: negative speed {v[-1]:g} {unit[6:]}')
            if len(t) > 1 and t[-1] <= t[-2]:
                raise RideVibrationError(f'{path}:{line}: t must increase strictly '
                                         f'({t[-1]:g} after {t[-2]:g})')
        if not t:
            raise RideVibrationError(f'{path}: no rows after the header')
        scale = 1.0 / 3.6 if unit == 'speed_kmh' else 1.0
        return cls(np.array(t), np.array(v) * scale)

    def at(self, t_s: np.ndarray) -> np.ndarray:
        """Return the speed (m/s) at times ``t_s`` since the start."""
        return np.interp(t_s, self.t_s, self.speed_mps)


@dataclasses.dataclass(frozen=True)
class SessionOptions:
    """What ``simulate`` asks for (SI units; rates in Hz)."""

    duration_s: float
    speed: SpeedProfile
    track: str = 'ore-good'
    seed: int = 1
    model_rate: int = 1000
    output_rate: int = 200
    speed_rate: float = 50.0
    profile_form: str = 'segments'
    profile_spacing_m: float = 0.25
    segment_period_s: float = 0.5
    lookahead_m: float = 100.0
    chainage_origin_m: float = 0.0
    weighting: str = 'wb-en12299'
    comfort_window_s: float = 5.0
    comfort_period_s: float = 1.0
    start_ns: int = START_NS
    survey: Survey | None = None

    def config(self) -> PipelineConfig:
        """Return the node's configuration with these rates, origin and comfort settings."""
        return PipelineConfig(model_rate=self.model_rate, output_rate=self.output_rate,
                              chainage_origin=self.chainage_origin_m,
                              comfort_window=self.comfort_window_s,
                              comfort_period=self.comfort_period_s, weighting=self.weighting)


@dataclasses.dataclass
class ModelRun:
    """Output samples of a model run: stamps (ns), accelerations (n, 3) m/s², coverage."""

    stamps_ns: np.ndarray
    accel: np.ndarray
    steps: int
    uncovered_steps: int
    #: Per output sample: predicted with profile under every axle (the node's Block.covered).
    covered: np.ndarray | None = None
    #: Per output sample: carbody-centre chainage, m.
    chainage_m: np.ndarray | None = None


@dataclasses.dataclass
class Session:
    """A synthetic session: every message's numbers, ready for the bag writer."""

    options: SessionOptions
    params: VehicleParams
    speed_ns: np.ndarray
    speed_mps: np.ndarray
    profile_x: np.ndarray
    profile_z: np.ndarray
    profile_ns: np.ndarray
    accel_ns: np.ndarray
    accel: np.ndarray
    comfort_ns: np.ndarray
    comfort: list[dict[str, ComfortSnapshot]]
    chainage_at_comfort: np.ndarray
    steps_at_comfort: np.ndarray
    uncovered_steps: int
    #: Per output sample: predicted with profile under every axle; and its chainage, m.
    covered: np.ndarray | None = None
    accel_chainage_m: np.ndarray | None = None


def step_times(t0_ns: int, n_steps: int, model_rate: int) -> np.ndarray:
    """Return the model step stamps t_k = t0 + k·1e9 // model_rate (int64 ns), as the node."""
    return t0_ns + (np.arange(n_steps, dtype=np.int64) * NS) // model_rate


def step_chainage(steps_ns: np.ndarray, speed_ns: np.ndarray, speed_mps: np.ndarray,
                  origin_m: float, model_rate: int) -> np.ndarray:
    """
    Return the carbody-centre chainage at each model step (speed held, zero-order).

    s_0 = origin, s_(k+1) = s_k + v_k/model_rate with v_k the last speed stamped at or before
    t_k (0 before the first one: the node does not start before a speed).
    """
    run = np.cumsum(held_speed(speed_ns, speed_mps, steps_ns) / model_rate)
    return origin_m + np.concatenate(([0.0], run[:-1]))


def run_model(params: VehicleParams, config: PipelineConfig, steps_ns: np.ndarray,
              chainage_m: np.ndarray, profile: ProfileBuffer,
              restarts: Sequence[int] = ()) -> ModelRun:
    """
    Run the model over the steps (stamps, centre chainage) on a profile; decimate as the node.

    Exact ZOH steps (:class:`BlockSimulator`) from rest at the model rate, and from rest
    again at each step index in ``restarts`` (where the node re-anchored its chainage); every
    ``config.decimation``-th step from the first is an output sample.
    """
    simulator = BlockSimulator(params, 1.0 / config.model_rate)
    rest = np.zeros_like(simulator.state)
    offsets = axle_offsets(params.a_c, params.a_b)
    k = config.decimation
    n = len(steps_ns)
    restart = {int(i) for i in restarts if 0 < int(i) < n}
    cuts = sorted({*range(0, n, _CHUNK_STEPS), *restart, n})
    accel, uncovered, flags = [], 0, []
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        if lo in restart:
            simulator.state = rest
        eta, covered = profile.axle_inputs(chainage_m[lo:hi], offsets)
        uncovered += int(np.count_nonzero(~covered.all(axis=1)))
        pick = slice(-lo % k, None, k)  # the steps of this piece whose index is a multiple of k
        accel.append(simulator.run(eta)[pick])
        flags.append(covered.all(axis=1)[pick])
    return ModelRun(np.asarray(steps_ns[::k]),
                    np.concatenate(accel) if accel else np.zeros((0, 3)), n,
                    uncovered, np.concatenate(flags) if flags else np.zeros(0, bool),
                    np.asarray(chainage_m[::k], dtype=float))


def generate_session(params: VehicleParams, options: SessionOptions) -> Session:
    """Simulate a session of ``options.duration_s`` s: inputs, outputs and comfort."""
    opt = options
    config = opt.config()
    _check(opt)
    t0 = int(opt.start_ns)
    n_steps = int(round(opt.duration_s * opt.model_rate))
    n_speed = int(math.floor(opt.duration_s * opt.speed_rate + 1e-9))
    speed_ns = t0 + np.round(np.arange(max(n_speed, 1)) * (NS / opt.speed_rate)).astype(np.int64)
    speed_mps = opt.speed.at((speed_ns - t0) / NS)
    if speed_mps.max() > config.max_speed:
        raise RideVibrationError(f'speed {speed_mps.max() * 3.6:.1f} km/h is above the node\'s '
                                 f'max_speed ({config.max_speed * 3.6:g} km/h)')
    steps_ns = step_times(t0, n_steps, opt.model_rate)
    s = step_chainage(steps_ns, speed_ns, speed_mps, opt.chainage_origin_m, opt.model_rate)
    offsets = axle_offsets(params.a_c, params.a_b)
    lead = float(offsets[0]) + opt.lookahead_m
    start_x = opt.chainage_origin_m + float(offsets[-1]) - BEHIND_M
    end_x = float(s[-1]) + opt.speed.speed_mps.max() / opt.model_rate + lead
    if opt.survey is not None:
        x, z = opt.survey.window(start_x, end_x)
    else:
        x, z = synthesize_profile(track_spectrum(opt.track), max(end_x - start_x, 1000.0) + 1.0,
                                  opt.profile_spacing_m, opt.seed, start_m=start_x)
    profile_ns, used = _profile_schedule(opt, x, steps_ns, s, lead)
    buffer = ProfileBuffer(max_gap_m=config.profile_max_gap)
    buffer.add(x, z)
    run = run_model(params, config, steps_ns, s, buffer)
    comfort_ns, snapshots, chainage, steps = _comfort(opt, config, run, steps_ns, s)
    return Session(opt, params, speed_ns, speed_mps, x[:used], z[:used], profile_ns[:used],
                   run.stamps_ns, run.accel, comfort_ns, snapshots, chainage, steps,
                   run.uncovered_steps, run.covered, run.chainage_m)


def survey_start(params: VehicleParams, survey: Survey) -> float:
    """Return the first carbody-centre chainage (m) with the whole train on the survey."""
    return survey.start_m - float(axle_offsets(params.a_c, params.a_b)[-1])


def _speed(value: float, what: str) -> float:
    value = float(value)
    if not (math.isfinite(value) and value >= 0):
        raise RideVibrationError(f'{what} must be finite and >= 0, got {value!r}')
    return value


def _check(opt: SessionOptions) -> None:
    if not (math.isfinite(opt.duration_s) and opt.duration_s * opt.model_rate >= 1):
        raise RideVibrationError(f'duration must be at least one model step, got '
                                 f'{opt.duration_s!r} s')
    track_spectrum(opt.track)  # raises naming the valid choices
    if opt.profile_form not in PROFILE_FORMS:
        raise RideVibrationError(f'profile form must be one of {PROFILE_FORMS}, got '
                                 f'{opt.profile_form!r}')
    for name in ('speed_rate', 'segment_period_s', 'profile_spacing_m', 'comfort_period_s'):
        value = getattr(opt, name)
        if not (math.isfinite(value) and value > 0):
            raise RideVibrationError(f'{name} must be > 0, got {value!r}')
    if opt.lookahead_m < 0:
        raise RideVibrationError(f'lookahead must be >= 0 m, got {opt.lookahead_m!r}')
    if opt.survey is not None and not (
            opt.survey.start_m <= opt.chainage_origin_m <= opt.survey.end_m):
        raise RideVibrationError(
            f'start chainage {opt.chainage_origin_m:g} m is off the survey '
            f'{opt.survey.source} ({opt.survey.start_m:g}-{opt.survey.end_m:g} m)')


def _profile_schedule(opt: SessionOptions, x: np.ndarray, steps_ns: np.ndarray,
                      s: np.ndarray, lead: float) -> tuple[np.ndarray, int]:
    """
    Return each profile sample's publication stamp and how many samples were published.

    A segment is the samples of one stamp (stamps grow from one segment to the next).

    Preload at t0 − profile_preload: everything up to the look-ahead of the start; then, at
    each publication time t (segment timer or speed tick), the samples up to s(t) + lead.
    """
    t0 = int(steps_ns[0])
    end_ns = int(steps_ns[-1])
    period = opt.segment_period_s if opt.profile_form == 'segments' else 1.0 / opt.speed_rate
    times = t0 + np.round(np.arange(0.0, (end_ns - t0) / NS + 1e-9, period) * NS).astype(np.int64)
    front = s[np.searchsorted(steps_ns, times, 'right') - 1] + lead
    ends = np.searchsorted(x, front, 'right')
    times = np.concatenate(([t0 - int(PROFILE_PRELOAD_S * NS)], times))
    ends = np.concatenate(([ends[0]], ends))
    stamps = np.zeros(x.size, np.int64)
    done = 0
    per_tick = max(1, int(MAX_SAMPLE_RATE / opt.speed_rate))
    for i, (t, end) in enumerate(zip(times.tolist(), ends.tolist())):
        if opt.profile_form == 'samples' and i > 0:
            end = min(end, done + per_tick)
        if end <= done:
            continue
        stamps[done:end] = t
        done = end
    return stamps, done


def _comfort(opt: SessionOptions, config: PipelineConfig, run: ModelRun, steps_ns: np.ndarray,
             s: np.ndarray) -> tuple[np.ndarray, list[dict], np.ndarray, np.ndarray]:
    """Return the ride_comfort stamps and snapshots, with the chainage and steps then."""
    monitors = {point: config.comfort_monitor() for point in POINTS}
    t0, end_ns = int(steps_ns[0]), int(steps_ns[-1])
    count = int((end_ns - t0) // round(config.comfort_period * NS))
    stamps = t0 + np.arange(1, count + 1, dtype=np.int64) * round(config.comfort_period * NS)
    ends = np.searchsorted(run.stamps_ns, stamps, 'right')
    snapshots, done = [], 0
    for end in ends.tolist():
        for i, point in enumerate(POINTS):
            monitors[point].update(run.accel[done:end, i], run.covered[done:end])
        done = end
        snapshots.append({point: monitors[point].snapshot() for point in POINTS})
    steps = np.searchsorted(steps_ns, stamps, 'right')
    chainage = s[np.minimum(steps, s.size - 1)]
    return stamps, snapshots, chainage, steps
