"""
The node's measured inputs, without rclpy: checks, streaming resampling, measured comfort.

The resampler is held against scipy (the same low-pass in one call; ``resample_poly``'s
anti-aliased FIR for the amplitudes), the measured comfort against the offline ``comfort``
command on the same samples (a process, through its CSV input).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import scipy.signal

from ride_vibration import topics as tp
from ride_vibration.events import Event
from ride_vibration.measured_inputs import (ANTI_ALIAS_FRACTION, ANTI_ALIAS_ORDER,
                                            MeasuredConfig, MeasuredInputs, StreamingResampler)
from ride_vibration.params import reference_params
from ride_vibration.pipeline import NS, Block, PipelineConfig

T0 = 7 * NS


def _amplitude(x: np.ndarray, fs: float, f: float) -> float:
    """Return the amplitude of the sine at ``f`` in ``x`` (least squares)."""
    t = np.arange(x.size) / fs
    basis = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)])
    coef = np.linalg.lstsq(basis, x, rcond=None)[0]
    return float(np.hypot(*coef))


def _push_in_chunks(resampler, t, z, rng):
    js, vs = [], []
    start = 0
    while start < t.size:
        n = int(rng.integers(1, 40))
        j, v, _ = resampler.push(t[start:start + n], z[start:start + n])
        js.append(j)
        vs.append(v)
        start += n
    return np.concatenate(js), np.concatenate(vs)


def test_streaming_resampler_is_the_one_shot_filter_and_interpolation():
    rng = np.random.default_rng(3)
    rate = 1000
    t = T0 + np.arange(5000) * (NS // rate) + rng.integers(-50_000, 50_000, 5000)  # jitter
    z = rng.normal(size=t.size)
    j, v = _push_in_chunks(StreamingResampler(rate, 200, T0), t, z, rng)
    sos = scipy.signal.butter(ANTI_ALIAS_ORDER, ANTI_ALIAS_FRACTION * 200, fs=rate,
                              output='sos')
    y = scipy.signal.sosfilt(sos, z, zi=scipy.signal.sosfilt_zi(sos) * z[0])[0]
    grid = T0 + (j * NS) // 200
    assert np.all(np.diff(j) == 1) and grid[0] >= t[0] and grid[-1] <= t[-1]
    np.testing.assert_allclose(v, np.interp(grid - T0, t - T0, y), rtol=0, atol=1e-9)


@pytest.mark.parametrize('rate', [500, 1000, 2000])
def test_resampled_amplitudes_match_scipy_resample_poly_and_aliases_are_removed(rate):
    rng = np.random.default_rng(4)
    n = rate * 20
    t = np.arange(n) / rate
    # 3 Hz and 40 Hz pass; 170 Hz would fold onto 30 Hz at 200 Hz without the low-pass.
    z = (np.sin(2 * np.pi * 3 * t) + 0.5 * np.sin(2 * np.pi * 40 * t)
         + 0.8 * np.sin(2 * np.pi * 170 * t))
    stamps = T0 + np.arange(n, dtype=np.int64) * (NS // rate)
    _, v = _push_in_chunks(StreamingResampler(rate, 200, T0), stamps, z, rng)
    g = math.gcd(rate, 200)
    reference = scipy.signal.resample_poly(z, 200 // g, rate // g)
    ours, ref = v[400:-10], reference[400:v.size - 10]
    # Linear interpolation between the IMU's samples loses cos(pi f / rate) half-way between
    # two: < 0.2 % in the suspension bands, up to 2 % at 40 Hz from 500 Hz.
    for f, rel in ((3.0, 0.002), (40.0, 0.025)):
        assert _amplitude(ours, 200, f) == pytest.approx(_amplitude(ref, 200, f), rel=rel)
    assert _amplitude(ours, 200, 30.0) < 0.01 * 0.8      # the alias: over 40 dB down
    assert _amplitude(ref, 200, 30.0) < 0.01 * 0.8


@pytest.fixture
def make_inputs():
    """Return a maker of MeasuredInputs (and the events it noted); close them after."""
    made = []

    def make(**measured) -> tuple[MeasuredInputs, list]:
        events = []
        inputs = MeasuredInputs(reference_params(), PipelineConfig(),
                                MeasuredConfig(**measured),
                                lambda event, count=1, detail='': events.append((event, count)))
        inputs.follow(T0)
        made.append(inputs)
        return inputs, events
    yield make
    for inputs in made:
        inputs.close()


def test_bad_samples_are_rejected_and_counted_as_events(make_inputs):
    inputs, events = make_inputs()
    t = T0 + np.arange(10, dtype=np.int64) * 5_000_000
    z = np.full(10, tp.GRAVITY)
    z[2], z[3] = np.nan, 200.0                      # non-finite, beyond 16 g
    t[6] = t[5]                                     # repeated stamp
    t[8] = t[4]                                     # stamped back
    assert inputs.offer('rear', t, z, T0) == 6
    counts = inputs.sensors['rear'].counts
    assert (counts['non_finite'], counts['saturated'], counts['duplicate_stamp'],
            counts['out_of_order'], counts['accepted']) == (1, 1, 1, 1, 6)
    assert {e for e, _ in events} == {Event.IMU_NON_FINITE, Event.IMU_SATURATED,
                                      Event.IMU_DUPLICATE_STAMP, Event.IMU_OUT_OF_ORDER}
    inputs.shed('rear', 5)                          # overwritten in the middleware's queue
    assert Event.IMU_SHED in {e for e, _ in events}
    status = {s.name: s for s in inputs.statuses(T0)}['measured inputs']
    assert status.level == tp.WARN and status.values['rear_rejected_saturated'] == 1
    assert status.values['rear_rejected_shed'] == 5 and status.values['rear_received'] == 15
    assert 'center_received' not in status.values     # a missing sensor is absent


def test_a_rate_outside_100_to_2000_hz_is_refused(make_inputs):
    inputs, events = make_inputs()
    t = T0 + np.arange(100, dtype=np.int64) * (NS // 50)      # 50 Hz
    inputs.offer('front', t, np.full(100, tp.GRAVITY), T0)
    assert inputs.sensors['front'].counts['rate'] > 0 and inputs.comfort_points() == []
    assert Event.IMU_RATE in {e for e, _ in events}


def test_without_imus_there_is_no_status(make_inputs):
    inputs, _ = make_inputs()
    assert inputs.statuses(T0) == [] and inputs.comfort_points() == []


def test_measured_comfort_equals_the_offline_comfort_of_the_same_samples(tmp_path, make_inputs):
    rng = np.random.default_rng(5)
    n = 200 * 40
    t = np.arange(n) / 200
    a = (0.4 * np.sin(2 * np.pi * 1.1 * t) + 0.2 * np.sin(2 * np.pi * 7.0 * t)
         + 0.05 * rng.normal(size=n))
    stamps = T0 + np.arange(n, dtype=np.int64) * (NS // 200)
    inputs, _ = make_inputs()
    for start in range(0, n, 7):                      # messages of a few samples
        inputs.offer('center', stamps[start:start + 7], a[start:start + 7] + tp.GRAVITY, T0)
    (point, monitor), = inputs.comfort_points()
    live = monitor.snapshot()
    csv = tmp_path / 'center.csv'
    np.savetxt(csv, np.column_stack([t, a]), delimiter=',', header='t,a', comments='')
    out = subprocess.run([sys.executable, '-m', 'ride_vibration', 'comfort', '--input',
                          str(csv), '--json'], capture_output=True, text=True, check=True)
    offline = json.loads(out.stdout)
    assert point == 'center' and live.duration_s == pytest.approx(offline['duration_s'],
                                                                  abs=0.01)
    assert live.cc_z == pytest.approx(offline['cc_z']['value'][-1], rel=1e-6)
    assert live.sperling_wz == pytest.approx(offline['sperling_wz'], rel=1e-6)
    assert live.n_mv_z_partial == pytest.approx(offline['n_mv_z_partial'], rel=1e-6)


def test_predicted_and_measured_pair_on_their_stamps_into_the_health_monitor(make_inputs):
    inputs, _ = make_inputs()
    n = 200 * 12
    stamps = T0 + np.arange(n, dtype=np.int64) * (NS // 200)
    rng = np.random.default_rng(6)
    accel = rng.normal(size=(n, 3))
    for start in range(0, n, 20):       # IMUs at the grid rate: the samples come back exactly
        sl = slice(start, start + 20)
        now = int(stamps[sl][-1])
        for i, point in enumerate(('center', 'front', 'rear')):
            inputs.offer(point, stamps[sl], accel[sl, i] + tp.GRAVITY, now)
        inputs.take_block(Block(stamps[sl], accel[sl], np.ones(20, bool)), 50.0, now)
    health = inputs.health
    assert health is not None and health.points == ('center', 'front', 'rear')
    ratio, _ = health.ratios()['bounce']
    np.testing.assert_allclose(ratio, 1.0, rtol=1e-6)   # measured = predicted, sample by sample
    status = {s.name: s for s in inputs.statuses(int(stamps[-1]))}['suspension_health']
    assert status.level == tp.OK and status.values['warming_up'] is True


def _feed(inputs, seconds: float, speed: float, covered: bool, start_j: int,
          gain: float = 2.0) -> int:
    """Feed predicted (low-passed noise) and measured = gain × predicted, 1-s blocks."""
    rng = np.random.default_rng(start_j)
    sos = scipy.signal.butter(4, 15.0, fs=200, output='sos')
    n = int(seconds * 200)
    accel = scipy.signal.sosfilt(sos, rng.normal(size=(n, 3)), axis=0)
    stamps = T0 + (np.arange(start_j, start_j + n, dtype=np.int64) * NS) // 200
    for start in range(0, n, 200):
        sl = slice(start, start + 200)
        now = int(stamps[sl][-1])
        for i, point in enumerate(('center', 'front', 'rear')):
            inputs.offer(point, stamps[sl], gain * accel[sl, i] + tp.GRAVITY, now)
        inputs.take_block(Block(stamps[sl], accel[sl], np.full(stamps[sl].size, covered)),
                          speed, now)
    return start_j + n


def test_health_raises_nothing_at_low_speed_or_over_a_gap_and_alarms_on_evidence(make_inputs):
    from ride_vibration.analysis.health import HealthConfig
    health = HealthConfig(min_observation_s=10.0, window_s=10.0, hold_s=2.0)
    inputs, _ = make_inputs(health=health)
    j = _feed(inputs, 30.0, speed=5.0, covered=True, start_j=0)         # below 10 m/s
    j = _feed(inputs, 30.0, speed=50.0, covered=False, start_j=j)       # profile gap
    status = {s.name: s for s in inputs.statuses(T0)}['suspension_health']
    assert status.level == tp.OK and status.values['warming_up'] is True
    assert status.values['rejected_low_speed'] > 0 and status.values['rejected_profile_gap'] > 0
    _feed(inputs, 20.0, speed=50.0, covered=True, start_j=j)            # 4x the energy
    status = {s.name: s for s in inputs.statuses(T0)}['suspension_health']
    assert status.level == tp.ERROR, status.message
    assert status.values['bounce_rear_ratio'] == pytest.approx(4.0, rel=0.05)
