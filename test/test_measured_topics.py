"""
``simulate --measured``: IMU topics of a true vehicle, with gravity, bias and noise.

Checked against what the bag's own predicted topics say: with the true vehicle equal to the
nominal one, IMU − gravity − bias equals the predicted acceleration at the shared stamps to
within the sensor noise (and not better: the noise is there); with a worn rear damper the rear
IMU departs from the prediction far beyond the noise, the front much less.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

from ride_vibration import topics as tp
from ride_vibration.analysis.measured import read_measured
from ride_vibration.analysis.session_bag import MEASURED_KEY
from ride_vibration.bag import open_bag
from ride_vibration.cli import main
from ride_vibration.errors import RideVibrationError
from ride_vibration.params import POINTS

NOISE = 0.02


def _simulate(path: pathlib.Path, *extra: str) -> pathlib.Path:
    assert main(['simulate', '--speed-kmh', '160', '--duration', '40', '--seed', '3',
                 '--out', str(path), '--measured', '--imu-noise', str(NOISE), *extra]) == 0
    return path


@pytest.fixture(scope='module')
def bags(tmp_path_factory) -> dict[str, pathlib.Path]:
    """Nominal truth, and the rear secondary damping halved."""
    root = tmp_path_factory.mktemp('measured')
    return {'nominal': _simulate(root / 'nominal'),
            'worn': _simulate(root / 'worn', '--true-zeta-c', '0.12,0.06')}


def _raw(path: pathlib.Path) -> dict:
    with open_bag(path) as reader:
        types = {name: info.msgtype for name, info in reader.topics.items()}
        imu = reader.read_arrays_many({tp.IMU[p]: ['header.stamp', 'linear_acceleration.z']
                                       for p in POINTS})
        accel = reader.read_arrays_many({tp.ACCEL[p]: ['header.stamp', 'accel.linear.z']
                                         for p in POINTS})
        first = next(iter(reader.messages([tp.IMU['rear']])))[2]
        custom = json.loads(reader.metadata.custom_data[MEASURED_KEY])
    return {'types': types, 'imu': imu, 'accel': accel, 'first': first, 'custom': custom}


def _departure(raw: dict, point: str) -> tuple[float, float]:
    """Return (mean of IMU − prediction, r.m.s. of its fluctuation) at the shared stamps."""
    imu, accel = raw['imu'][tp.IMU[point]], raw['accel'][tp.ACCEL[point]]
    common, i, j = np.intersect1d(imu['header.stamp'], accel['header.stamp'],
                                  return_indices=True)
    assert common.size > 3000
    d = imu['linear_acceleration.z'][i] - accel['accel.linear.z'][j]
    return float(d.mean()), float(d.std())


@pytest.mark.slow  # 5 s in a loaded 2-core run
def test_imu_topics_are_sensor_msgs_imu_at_the_imu_rate_with_gravity(bags):
    raw = _raw(bags['nominal'])
    for point in POINTS:
        assert raw['types'][tp.IMU[point]] == 'sensor_msgs/msg/Imu'
        stamps = raw['imu'][tp.IMU[point]]['header.stamp']
        assert np.all(np.diff(stamps) == 2_000_000)        # 500 Hz on the model grid
        mean, fluctuation = _departure(raw, point)
        # Gravity is included (REP 145) plus a constant bias of a few cm/s².
        assert abs(mean - tp.GRAVITY) < 0.2 and abs(mean - tp.GRAVITY) > 1e-4
        assert fluctuation == pytest.approx(NOISE, rel=0.05)
    msg = raw['first']
    assert msg.header.frame_id == tp.IMU_FRAMES['rear']
    assert msg.orientation_covariance[0] == -1.0
    assert msg.linear_acceleration_covariance[8] == pytest.approx(NOISE ** 2)


@pytest.mark.slow  # 5 s in a loaded 2-core run
def test_a_worn_rear_damper_shows_at_the_rear_sensor(bags):
    raw = _raw(bags['worn'])
    excess = {p: np.sqrt(_departure(raw, p)[1] ** 2 - NOISE ** 2) for p in ('front', 'rear')}
    assert excess['rear'] > 2.5 * NOISE and excess['rear'] > 1.2 * excess['front']
    assert raw['custom']['true_zeta']['rear'] == pytest.approx({'zeta_b': 0.22, 'zeta_c': 0.06})


@pytest.mark.slow  # 5 s in a loaded 2-core run
def test_read_measured_removes_gravity_and_bias(bags):
    with open_bag(bags['nominal']) as reader:
        measured = read_measured(reader)
        predicted = reader.read_arrays(tp.ACCEL['center'], ['header.stamp', 'accel.linear.z'])
    assert set(measured.accel) == set(POINTS)
    assert measured.rate_hz['center'] == pytest.approx(500.0)
    a = measured.accel['center']
    assert abs(a.mean()) < 1e-12
    rms = float(np.sqrt(np.mean(predicted['accel.linear.z'] ** 2)))
    assert np.sqrt(np.mean(a ** 2)) == pytest.approx(np.hypot(rms, NOISE), rel=0.05)


@pytest.mark.parametrize('argv, message', [
    (['--true-zeta-c', '0.1'], '--true-zeta-c needs --measured'),
    (['--measured', '--imu-rate', '300'], 'must divide the model rate'),
    (['--measured', '--imu-rate', '50'], 'IMU rate must be'),
    (['--measured', '--true-zeta-b', '0.1,0.2,0.3'], 'FRONT,REAR'),
])
def test_bad_measured_options_are_one_line(tmp_path, capsys, argv, message):
    code = main(['simulate', '--speed-kmh', '100', '--duration', '2', '--out',
                 str(tmp_path / 'b'), *argv]) if '--true-zeta-b' not in argv else None
    if code is None:
        with pytest.raises(SystemExit) as exit_info:
            main(['simulate', '--speed-kmh', '100', '--duration', '2', '--out',
                  str(tmp_path / 'b'), *argv])
        code = exit_info.value.code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def _imu_bag(path: pathlib.Path, stamps: np.ndarray, z: np.ndarray) -> pathlib.Path:
    from ride_vibration.bag import BagWriter, encode_rows
    with BagWriter(path) as bag:
        bag.add_topic(tp.IMU['front'], tp.IMU_TYPE, tp.INPUT_QOS)
        bag.write_rows(tp.IMU['front'], stamps, encode_rows(
            tp.IMU_TYPE, stamps, {'linear_acceleration.z': z}, tp.IMU_FRAMES['front']))
    return path


def test_read_measured_takes_jitter_and_drops_bad_samples(tmp_path):
    rng = np.random.default_rng(5)
    n = 4000
    t = (np.arange(n) * 2.5e6 + rng.uniform(-2e5, 2e5, n)).astype(np.int64) + 10 ** 18
    z = tp.GRAVITY + 0.1 * np.sin(2 * np.pi * 1.2 * (t - t[0]) / 1e9)
    z[100] = np.nan
    t[200] = t[199]                      # a repeated stamp
    with open_bag(_imu_bag(tmp_path / 'jitter', t, z)) as reader:
        measured = read_measured(reader)
    assert set(measured.accel) == {'front'} and measured.rate_hz['front'] == 400.0
    assert '2 samples dropped' in ' '.join(measured.notes)
    grid = measured.stamps_ns['front']
    assert np.all(np.diff(grid) == 2_500_000)       # 400 Hz, integer ns
    expected = 0.1 * np.sin(2 * np.pi * 1.2 * (grid - t[0]) / 1e9)
    a = measured.accel['front']
    np.testing.assert_allclose(a - a.mean(), expected - expected.mean(), atol=2e-3)


def test_read_measured_refuses_a_rate_outside_100_to_2000_hz(tmp_path):
    t = (np.arange(200) * 20e6).astype(np.int64) + 10 ** 18      # 50 Hz
    z = tp.GRAVITY + 0.1 * np.sin(np.arange(200) / 7.0)           # measuring (not frozen)
    with open_bag(_imu_bag(tmp_path / 'slow', t, z)) as reader:
        with pytest.raises(RideVibrationError, match='100..2000 Hz'):
            read_measured(reader)
