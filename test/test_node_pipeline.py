"""The node's ROS-free pipeline: model-time grid, input checks, clock handling, health."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ride_vibration.errors import RideVibrationError
from ride_vibration.events import Event, Notice, RateLimitedLog
from ride_vibration.live.pipeline import Pipeline, PipelineConfig
from ride_vibration.model.statespace import BlockSimulator
from ride_vibration.params import load_params
from ride_vibration.topics import ERROR, OK, WARN
from ride_vibration.track.profile import ProfileBuffer, axle_offsets, synthesize_profile
from ride_vibration.track.spectra import track_spectrum
from ride_vibration.units import NS

T0 = 100 * NS
MS = NS // 1000


@pytest.fixture(scope='module')
def params():
    return load_params()


@pytest.fixture(scope='module')
def profile():
    return synthesize_profile(track_spectrum('ore-poor'), 500.0, 0.25, seed=2, start_m=-30.0)


def _pipeline(params, **config) -> Pipeline:
    return Pipeline(params, PipelineConfig(**config))


def _health(pipeline: Pipeline, now: int) -> dict:
    return {h.name: h for h in pipeline.health(now)}


def test_output_rate_must_divide_model_rate():
    with pytest.raises(RideVibrationError, match='divide'):
        PipelineConfig(model_rate=1000, output_rate=300)


def test_steps_follow_the_clock_not_the_ticks(params, profile):
    pipe = _pipeline(params)
    pipe.offer_profile(*profile, T0)
    assert pipe.advance(T0) is None  # no speed yet: not started
    assert pipe.offer_speed(T0, 40.0, T0) is None
    blocks = [pipe.advance(T0 + jitter) for jitter in (0, 3 * MS, 3 * MS, 11 * MS + 7, 40 * MS)]
    stamps = np.concatenate([b.stamps for b in blocks if b is not None])
    # k = 0 at the first clock reading, then every 5 model steps, whatever the tick times.
    assert stamps.tolist() == [T0 + 5 * MS * i for i in range(9)]
    assert pipe.counts['steps'] == 41
    assert pipe.chainage == pytest.approx(40.0 * 41 / 1000)
    # Same numbers as the block simulator on the same axle inputs.
    buffer = ProfileBuffer()
    buffer.add(*profile)
    eta, covered = buffer.axle_inputs(40.0 * np.arange(41) / 1000,
                                      axle_offsets(params.a_c, params.a_b))
    reference = BlockSimulator(params, 1e-3).run(eta)[::5]
    accel = np.vstack([b.accel for b in blocks if b is not None])
    assert np.allclose(accel, reference, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize('stamp, speed, reason', [
    (T0 + MS, math.nan, 'non_finite'), (T0 + MS, math.inf, 'non_finite'),
    (T0 + MS, -0.1, 'negative'), (T0 + MS, 100.5, 'above_max'),
    (T0, 10.0, 'duplicate_stamp'), (T0 - MS, 10.0, 'out_of_order')])
def test_bad_speed_is_rejected_and_the_held_speed_kept(params, stamp, speed, reason):
    pipe = _pipeline(params)
    assert pipe.offer_speed(T0, 20.0, T0) is None
    assert pipe.offer_speed(stamp, speed, T0 + MS).reason == reason
    assert pipe.speed == 20.0
    assert pipe.counts[f'speed_rejected_{reason}'] == 1
    health = _health(pipe, T0 + 2 * MS)['speed input']
    assert health.level == WARN and reason in health.message


def test_stale_speed_is_flagged_and_a_restarted_sequence_followed(params):
    pipe = _pipeline(params, speed_timeout=0.5)
    pipe.offer_speed(T0, 20.0, T0)
    health = _health(pipe, T0 + NS)['speed input']
    assert health.level == ERROR and 'stale' in health.message
    # A source that restarted its stamps (older than the last) is followed once stale.
    assert pipe.offer_speed(T0 - 50 * NS, 25.0, T0 + NS) is None
    assert pipe.speed == 25.0 and pipe.counts['speed_stamp_restart'] == 1
    assert _health(pipe, T0 + NS)['speed input'].level == OK


def test_clock_jump_back_restarts_small_step_back_waits(params, profile):
    pipe = _pipeline(params)
    pipe.offer_profile(*profile, T0)
    pipe.offer_speed(T0, 30.0, T0)
    pipe.advance(T0)
    pipe.advance(T0 + 500 * MS)
    assert pipe.advance(T0 + 450 * MS) is None  # 50 ms back: waits, no restart
    assert pipe.counts['clock_jump_back'] == 0
    assert pipe.advance(T0 + 520 * MS) is not None
    pipe.advance(T0 - 5 * NS)                    # a bag loop
    assert pipe.counts['clock_jump_back'] == 1
    assert not pipe.started and pipe.speed is None and pipe.chainage == 0.0
    health = _health(pipe, T0 - 5 * NS)
    assert 'jump back' in health['model and clock'].message
    assert 'no profile' in health['track profile input'].message
    pipe.offer_speed(T0 - 5 * NS, 30.0, T0 - 5 * NS)
    block = pipe.advance(T0 - 5 * NS)
    assert block.stamps.tolist() == [T0 - 5 * NS]


def test_clock_leap_ahead_restarts_from_rest_with_the_train_moved(params, profile):
    pipe = _pipeline(params, max_catchup=1.0)
    pipe.offer_profile(*profile, T0)
    pipe.offer_speed(T0, 30.0, T0)
    pipe.advance(T0)
    pipe.advance(T0 + 100 * MS)
    block = pipe.advance(T0 + 5 * NS)
    assert pipe.counts['clock_jump_forward'] == 1
    assert block.stamps.tolist() == [T0 + 5 * NS]
    assert pipe.chainage == pytest.approx(30.0 * 5.0 + 0.03)
    assert 'jump forward' in _health(pipe, T0 + 5 * NS)['model and clock'].message


def test_profile_gap_bad_samples_and_no_profile_are_named(params, profile):
    pipe = _pipeline(params)
    pipe.offer_speed(T0, 50.0, T0)
    pipe.advance(T0)
    pipe.advance(T0 + 100 * MS)
    health = _health(pipe, T0 + 100 * MS)['track profile input']
    assert health.level == ERROR and 'no profile' in health.message
    x, z = profile
    keep = (x < 20.0) | (x > 40.0)
    z = np.where(np.arange(x.size) == x.size - 1, math.nan, z)
    pipe.offer_profile(x[keep], z[keep], T0 + 100 * MS)
    pipe.offer_profile(np.array([1.0, 2.0]), np.array([1.0]), T0 + 100 * MS)  # malformed
    pipe.advance(T0 + 200 * MS)
    health = _health(pipe, T0 + 200 * MS)['track profile input']
    assert health.values['rejected_non_finite'] == 1
    assert health.values['rejected_malformed'] == 2
    for t in range(300, 1300, 100):
        pipe.advance(T0 + t * MS)
    health = _health(pipe, T0 + 1300 * MS)['track profile input']
    assert health.level == ERROR and 'gap' in health.message and 'axle(s) 1,2' in health.message
    for t in range(1400, 2200, 100):
        pipe.advance(T0 + t * MS)
    _health(pipe, T0 + 2200 * MS)
    pipe.advance(T0 + 2300 * MS)
    assert _health(pipe, T0 + 2300 * MS)['track profile input'].level == OK  # past the gap


def test_damping_change_keeps_the_state(params, profile):
    pipe = _pipeline(params)
    pipe.offer_profile(*profile, T0)
    pipe.offer_speed(T0, 30.0, T0)
    pipe.advance(T0 + 300 * MS)
    assert pipe.set_damping(0.22, 0.4) == T0 + 301 * MS
    assert pipe.stepper.params.zeta_c == pytest.approx(0.4)
    block = pipe.advance(T0 + 302 * MS)
    assert block is None or np.all(np.isfinite(block.accel))


def test_corrupt_profile_values_cannot_break_the_model(params, profile):
    """
    |η| of 1e307 m (finite, absurd) and one wild chainage are refused, not stored.

    Stored, the first would drive the state to inf/NaN (and the comfort monitor refuses
    non-finite samples); the second would become the front of the buffer and trim every real
    sample behind it through profile_max_length.
    """
    pipe = _pipeline(params)
    pipe.offer_profile(*profile, T0)
    pipe.offer_profile(np.array([5.0, 6.0, 1e9]), np.array([1e307, -3.0, 0.001]), T0)
    pipe.offer_speed(T0, 40.0, T0)
    outputs = [pipe.advance(T0 + i * 10 * MS) for i in range(1, 200)]
    accel = np.concatenate([b.accel for b in outputs if b is not None])
    assert np.all(np.isfinite(accel)) and np.abs(accel).max() < 50.0
    assert pipe.counts['profile_rejected_absurd'] == 2
    assert pipe.counts['profile_rejected_ahead'] == 1
    assert pipe.counts['profile_dropped'] == 0
    assert all(b.covered.all() for b in outputs if b is not None)
    assert 'rejected_absurd' in _health(pipe, T0 + 2 * NS)['track profile input'].values


def test_zero_stamp_is_taken_as_now_and_counted(params):
    """``ros2 topic pub`` leaves the stamp at zero: each such speed is a fresh sample."""
    pipe = _pipeline(params)
    for i in range(5):
        assert pipe.offer_speed(0, 20.0 + i, T0 + i * 50 * MS) is None
    assert pipe.speed == 24.0 and pipe.counts[Event.SPEED_ZERO_STAMP] == 5
    assert pipe.counts[Event.SPEED_DUPLICATE_STAMP] == 0
    values = _health(pipe, T0 + NS // 4)['speed input'].values
    assert values['zero_stamps_taken_as_now'] == 5 and values['accepted'] == 5


def test_zero_stamped_speeds_taken_in_one_tick_are_all_fresh(params):
    """Two hand-made speeds can arrive between two ticks: the later one is not a duplicate."""
    pipe = _pipeline(params)
    for speed in (20.0, 21.0, 22.0):
        assert pipe.offer_speed(0, speed, T0) is None
    assert pipe.speed == 22.0 and pipe.counts[Event.SPEED_DUPLICATE_STAMP] == 0
    # A stamped sample at the same time is still a duplicate of a stamped one.
    assert pipe.offer_speed(T0 + MS, 23.0, T0 + MS) is None
    assert pipe.offer_speed(T0 + MS, 24.0, T0 + MS) is Event.SPEED_DUPLICATE_STAMP


def test_a_stopped_clock_is_reported_not_running_ok(params, profile):
    pipe = _pipeline(params)
    pipe.offer_profile(*profile, T0)
    pipe.offer_speed(T0, 30.0, T0)
    for i in range(50):                          # clock and steady time move together
        pipe.advance(T0 + i * 10 * MS, steady_ns=i * 10 * MS)
    assert _health(pipe, T0 + 490 * MS)['model and clock'].level == OK
    for i in range(50, 200):                     # /clock stopped: steady time goes on
        pipe.advance(T0 + 490 * MS, steady_ns=i * 10 * MS)
    health = _health(pipe, T0 + 490 * MS)['model and clock']
    assert health.level == WARN and 'clock stopped' in health.message
    assert health.values['clock_stopped_s'] == pytest.approx(1.5)


def test_events_are_counted_once_and_returned_as_notices(params):
    pipe = _pipeline(params)
    pipe.offer_speed(T0, 20.0, T0)
    assert pipe.offer_speed(T0, 21.0, T0 + MS) is Event.SPEED_DUPLICATE_STAMP
    pipe.shed(Event.PROFILE_SHED, 7)
    notices = {n.event: n for n in pipe.take_notices()}
    assert notices[Event.SPEED_DUPLICATE_STAMP].count == 1
    assert '21.0 m/s' in notices[Event.SPEED_DUPLICATE_STAMP].text()
    assert notices[Event.PROFILE_SHED].count == 7 and pipe.counts['profile_received'] == 7
    assert pipe.take_notices() == []
    assert _health(pipe, T0 + 2 * MS)['track profile input'].values['rejected_shed'] == 7


def test_rate_limited_log_reports_the_count_since_the_last_line():
    lines, now = [], [0.0]
    log = RateLimitedLog(lines.append, period_s=5.0, clock=lambda: now[0])
    assert log.report(Notice(Event.PROFILE_ABSURD, 1))
    assert lines == ['profile samples rejected (absurd)']
    now[0] = 1.0
    assert not log.report(Notice(Event.PROFILE_ABSURD, 3))
    assert not log.report(Notice(Event.PROFILE_ABSURD, 2))
    now[0] = 6.0
    assert log.report(Notice(Event.PROFILE_ABSURD, 1))
    assert lines[-1].endswith('(6 times since the last report)')


def test_scattered_dense_clouds_keep_the_buffer_within_its_bound(params):
    """
    Clouds of 20 000 samples at scattered chainages in the kept span cannot grow memory.

    At most one sample per profile_resolution is stored (the newest wins), so the count is
    bounded by profile_max_length / profile_resolution, whatever arrives.
    """
    config = dict(profile_max_length=200.0, profile_resolution=0.01)
    pipe = _pipeline(params, **config)
    bound = PipelineConfig(**config).max_profile_samples()
    rng = np.random.default_rng(7)
    pipe.offer_speed(T0, 0.0, T0)
    for i in range(30):
        x = rng.uniform(-10.0, 150.0, 20000)
        pipe.offer_profile(x, rng.normal(0.0, 1e-3, x.size), T0 + i * 10 * MS)
        pipe.advance(T0 + i * 10 * MS)
        assert pipe.stored_profile_samples <= bound
    assert pipe.stored_profile_samples >= 0.9 * 160.0 / 0.01  # nearly every cell filled
    values = _health(pipe, T0 + NS)['track profile input'].values
    assert values['rejected_duplicate'] > 0 and values['max_stored_samples'] == bound
