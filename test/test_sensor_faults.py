"""
A sensor that measures nothing is a fault, never health: offline, in the monitor, live.

Frozen (every reading the same: 0, 9.80665 as at rest, any constant) and saturated
(1e308, ±inf, NaN: no reading in the sensor's range) IMUs, all three or one at a time.
``health BAG`` must end ERROR naming the sensor (never "measured matches predicted");
``identify`` must refuse all-dead sensors in one line, exit 2; both run in a child under a
2 GiB memory cap. The monitor itself (``SuspensionHealth``, the code the node runs) says
the fault from its first segment, and the node's ``suspension_health`` status (through
``MeasuredInputs``, ROS-free, where saturated readings are rejected before the monitor)
says it too.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.signal

from capped_cli import run_capped
from ride_vibration import topics as tp
from ride_vibration.analysis.measured import measure
from ride_vibration.analysis.session import SessionOptions, SpeedProfile, generate_session
from ride_vibration.analysis.session_bag import write_session
from ride_vibration.live.imu_sensor import ImuOptions, sensor_fault
from ride_vibration.live.imu_stage import MeasuredConfig, MeasuredInputs
from ride_vibration.live.pipeline import Block, PipelineConfig
from ride_vibration.live.suspension_health import HealthConfig, SuspensionHealth
from ride_vibration.params import POINTS, reference_params
from ride_vibration.units import NS

#: Readings of a dead sensor: frozen at a constant, or out of any range.
FROZEN = (0.0, tp.GRAVITY, -3.5)
SATURATED = (1e308, -1e308, np.inf, np.nan)


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Write a 30-s measured session at 160 km/h with dead sensors of each kind."""
    root = tmp_path_factory.mktemp('dead')
    nominal = reference_params()
    session = generate_session(nominal, SessionOptions(duration_s=30.0,
                                                       speed=SpeedProfile.constant(160 / 3.6)))
    good = measure(session, nominal, ImuOptions())
    out = {}

    def write(name: str, value: float, columns: list[int]) -> None:
        measured = dataclasses.replace(good, accel_z=good.accel_z.copy())
        measured.accel_z[:, columns] = value
        write_session(session, root / name, measured=measured)
        out[name] = str(root / name)

    for value in FROZEN + SATURATED:
        write(f'all {value!r}', value, [0, 1, 2])
    for i, point in enumerate(POINTS):
        write(f'{point} frozen', tp.GRAVITY, [i])
    write('front saturated', 1e308, [1])
    write_session(session, root / 'good', measured=good)
    out['good'] = str(root / 'good')
    return out


def _final(outcome) -> str:
    assert outcome.code == 0 and outcome.err == '', (outcome.code, outcome.err)
    return next(line for line in outcome.out.splitlines() if 'final:' in line)


@pytest.mark.slow  # 26 s in a loaded 2-core run
def test_health_of_dead_sensors_is_an_error_naming_each(bags):
    names = [f'all {v!r}' for v in FROZEN + SATURATED] + [f'{p} frozen' for p in POINTS] + [
        'front saturated', 'good']
    results = dict(zip(names, run_capped([['health', bags[n]] for n in names])))
    for value in FROZEN + SATURATED:
        final = _final(results[f'all {value!r}'])
        kind = 'frozen' if value in FROZEN else 'saturated'
        assert 'final: ERROR: sensor fault:' in final, final
        for point in POINTS:
            assert f'{point} IMU {kind}' in final, final
    for point in POINTS:
        final = _final(results[f'{point} frozen'])
        assert f'final: ERROR: sensor fault: {point} IMU frozen at 9.80665' in final, final
        assert all(f'{p} IMU' not in final for p in POINTS if p != point), final
    final = _final(results['front saturated'])
    assert 'front IMU saturated' in final and 'first 1e+308' in final, final
    final = _final(results['good'])
    assert 'final: OK' in final and 'sensor fault' not in final


@pytest.mark.slow  # 24 s in a loaded 2-core run
def test_identify_refuses_dead_sensors_in_one_line(bags):
    names = [f'all {v!r}' for v in FROZEN + SATURATED]
    for name, outcome in zip(names, run_capped([['identify', bags[n]] for n in names])):
        line = outcome.one_line_refusal()
        assert 'sensor fault' in line and 'no measured acceleration to identify from' in line
        assert all(f'{p} IMU' in line for p in POINTS), line


def test_a_fault_reading_is_named_and_a_live_one_is_not():
    rng = np.random.default_rng(1)
    assert sensor_fault(tp.GRAVITY + 0.01 * rng.normal(size=1000)) is None
    assert sensor_fault(np.full(1000, tp.GRAVITY)).startswith('frozen at 9.80665')
    # Float rounding of a stuck value is still frozen: 1e-9 r.m.s. is under 1e-6 m/s².
    assert sensor_fault(tp.GRAVITY + 1e-9 * rng.normal(size=1000)).startswith('frozen')
    assert sensor_fault(np.full(1000, tp.GRAVITY), frozen=False) is None
    for value in SATURATED + (16.0 * tp.GRAVITY,):
        assert sensor_fault(np.full(1000, value)).startswith('saturated'), value
    # A few bad readings among live ones are samples to drop, not a dead sensor.
    mixed = tp.GRAVITY + 0.01 * rng.normal(size=1000)
    mixed[::10] = 1e308
    assert sensor_fault(mixed) is None


def _band_noise(n: int, seed: int) -> np.ndarray:
    sos = scipy.signal.butter(4, 15.0, fs=200, output='sos')
    return scipy.signal.sosfilt(sos, np.random.default_rng(seed).normal(size=(n, 3)), axis=0)


@pytest.mark.parametrize('value', FROZEN + SATURATED)
def test_the_monitor_says_the_fault_from_its_first_segment_and_clears(value):
    monitor = SuspensionHealth(reference_params(), POINTS, HealthConfig())
    predicted = _band_noise(200 * 12, 3)
    measured = predicted.copy()
    measured[:, 1] = value                            # the front sensor dead
    ones = np.ones(len(predicted))
    with np.errstate(all='raise'):                    # and no overflow on the way
        monitor.update(predicted, measured, 50.0 * ones, ones)
        level, message, values = monitor.status()
    kind = 'frozen' if value in FROZEN else 'saturated'
    assert level == tp.ERROR and message.startswith(f'sensor fault: front IMU {kind}'), message
    assert values['warming_up'] and values['front_sensor_fault'] and not \
        values['rear_sensor_fault']
    assert np.all(np.isfinite([values[f'bounce_{p}_ratio'] for p in POINTS]))
    monitor.update(predicted, predicted, 50.0 * ones, ones)     # measuring again
    level, message, _ = monitor.status()
    assert level == tp.OK and 'warming up' in message, message


def test_a_frozen_reading_at_rest_is_not_called_a_fault():
    # Below the monitor's speed nothing is predicted: a noiseless sensor reads one value.
    monitor = SuspensionHealth(reference_params(), POINTS, HealthConfig())
    predicted = np.zeros((200 * 12, 3))
    ones = np.ones(len(predicted))
    monitor.update(predicted, predicted, 0.0 * ones, ones)
    assert monitor.status()[0] == tp.OK and not monitor.faults


@pytest.mark.parametrize('reading', [tp.GRAVITY, 0.0, 1e308, -np.inf, np.nan])
def test_the_nodes_suspension_health_says_a_dead_sensor(reading):
    inputs = MeasuredInputs(reference_params(), PipelineConfig(), MeasuredConfig(),
                            lambda *args: None)
    try:
        t0 = 7 * NS
        inputs.follow(t0)
        n = 200 * 12
        accel = _band_noise(n, 4)
        stamps = t0 + (np.arange(n, dtype=np.int64) * NS) // 200
        for start in range(0, n, 200):
            sl = slice(start, start + 200)
            now = int(stamps[sl][-1])
            for i, point in enumerate(POINTS):
                z = np.full(200, reading) if point == 'rear' else accel[sl, i] + tp.GRAVITY
                inputs.offer(point, stamps[sl], z, now)
            inputs.take_block(Block(stamps[sl], accel[sl], np.ones(200, bool)), 50.0, now)
        status = {s.name: s for s in inputs.statuses(int(stamps[-1]))}['suspension_health']
    finally:
        inputs.close()
    kind = 'frozen' if reading in FROZEN else 'saturated'
    assert status.level == tp.ERROR, status.message
    assert status.message.startswith(f'sensor fault: rear IMU {kind}'), status.message
    assert status.values['rear_sensor_fault'] and not status.values['front_sensor_fault']
    # A saturated sensor's readings are rejected: the monitor goes on with the others.
    expected = 'center,front,rear' if kind == 'frozen' else 'center,front'
    assert status.values['points'] == expected
