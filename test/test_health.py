"""
suspension_health, offline: measured against predicted in the suspension bands.

Sessions from ``simulate --measured`` with a true vehicle the monitor is not told about; it
compares the bag's predicted accelerations (nominal vehicle) with the IMUs. It must raise an
alarm within 120 s of observing a halved secondary damping, name the right bogie, and raise
none on nominal running (1 h, three seeds: slow), at low speed, or while warming up.

The hour-long sessions are generated in memory and replayed without a bag (``_replay``,
``session_testing``): the same numbers as the bag's
(``test_the_replay_in_memory_is_the_replay_of_the_bag``), less the bag's writing and reading
(an hour's test alone: 11 s instead of 17 s).
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib

import numpy as np
import pytest

from ride_vibration import topics as tp
from ride_vibration.analysis.health import health_timeline, replay_health
from ride_vibration.analysis.session_bag import RecordedOutputs
from ride_vibration.bag import open_bag
from ride_vibration.cli import main
from ride_vibration.live.suspension_health import HealthConfig
from ride_vibration.params import reference_params
from session_testing import measured_session, measured_signals


def _session(path: pathlib.Path, speed: int, zeta_c: str, seed: int, duration: int):
    assert main(['simulate', '--speed-kmh', str(speed), '--duration', str(duration), '--seed',
                 str(seed), '--out', str(path), '--measured', '--true-zeta-c', zeta_c]) == 0
    return path


def _timeline(bag: pathlib.Path, **config):
    with open_bag(bag) as reader:
        return health_timeline(reader, reference_params(),
                               dataclasses.replace(HealthConfig(), **config))


def _replay(speed: int, zeta_c: float, seed: int, duration: int, **config):
    """Replay the monitor over what ``_session`` would record, all in memory."""
    nominal, session, imu = measured_session(speed, seed, duration, zeta_c=(zeta_c, zeta_c))
    outputs = RecordedOutputs(session.accel_ns, session.accel,
                              float(session.options.output_rate), [])
    return replay_health(measured_signals(imu), outputs, session.speed_ns, session.speed_mps,
                         session.covered, nominal, dataclasses.replace(HealthConfig(), **config))


@pytest.mark.slow  # 20 s in a loaded 2-core run
def test_halved_rear_damper_raises_the_alarm_on_the_rear_within_120_s(tmp_path, capsys):
    bag = _session(tmp_path / 'worn', 160, '0.12,0.06', seed=11, duration=150)
    capsys.readouterr()
    assert main(['health', str(bag), '--json']) == 0
    result = json.loads(capsys.readouterr().out)
    assert result['first_alarm_s'] is not None and result['first_alarm_s'] <= 120
    assert result['changes'][0]['level'] == 'OK' and 'warming up' in \
        result['changes'][0]['message']
    final = result['final']
    assert final['level'] in ('WARN', 'ERROR')
    assert 'rear secondary damping low' in final['message']
    values = final['values']
    assert values['zeta_c_rear_eff'] == pytest.approx(0.06, rel=0.2)
    assert values['zeta_c_front_eff'] == pytest.approx(0.12, rel=0.15)


@pytest.mark.slow  # 12 s in a loaded 2-core run
def test_nominal_running_raises_nothing_and_ratios_are_one(tmp_path):
    timeline = _timeline(_session(tmp_path / 'ok', 200, '0.12', seed=13, duration=150))
    assert timeline.first_alarm_s() is None
    values = timeline.final['values']
    for band in ('bounce', 'bogie'):
        for point in ('center', 'front', 'rear'):
            assert values[f'{band}_{point}_ratio'] == pytest.approx(1.0, abs=0.06)


def test_the_replay_in_memory_is_the_replay_of_the_bag(tmp_path):
    # The same numbers by the same code in the same order: equal to the bit.
    window = {'window_s': 30.0, 'min_observation_s': 30.0}
    bag = _session(tmp_path / 'worn', 200, '0.06', seed=15, duration=80)
    recorded = _timeline(bag, **window)
    replayed = _replay(200, 0.06, seed=15, duration=80, **window)
    assert recorded.first_alarm_s() is not None  # a replay with something to compare
    np.testing.assert_array_equal(replayed.t_s, recorded.t_s)
    np.testing.assert_array_equal(replayed.levels, recorded.levels)
    assert replayed.messages == recorded.messages
    assert replayed.final == recorded.final


def test_no_alarm_at_low_speed_even_with_a_worn_damper(tmp_path):
    timeline = _timeline(_session(tmp_path / 'slow', 30, '0.06', seed=14, duration=120))
    assert timeline.first_alarm_s() is None
    values = timeline.final['values']
    assert values['warming_up'] and values['rejected_low_speed'] > 0
    assert timeline.final['level'] == tp.OK


@pytest.mark.slow
@pytest.mark.parametrize('seed', [31, 32, 33])
def test_an_hour_of_nominal_running_raises_no_alarm(seed):
    timeline = _replay(160 if seed % 2 else 200, 0.12, seed, 3600, estimate_period_s=math.inf)
    assert timeline.first_alarm_s() is None, timeline.messages[-1]


@pytest.mark.slow
@pytest.mark.parametrize('seed', [41, 42, 43])
def test_halved_secondary_damping_alarms_within_120_s(tmp_path, seed):
    bag = _session(tmp_path / 'worn', 200, '0.06', seed, duration=180)
    timeline = _timeline(bag, estimate_period_s=math.inf)
    assert timeline.first_alarm_s() is not None and timeline.first_alarm_s() <= 120
