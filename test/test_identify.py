"""
``identify BAG``: the damping that explains measured accelerations, per bogie where determined.

The sessions are simulated with a *true* vehicle (``simulate --measured --true-zeta-*``) whose
damping the estimator is not told; it starts from the nominal reference vehicle and never sees
the track spectrum, only the recorded profile (its level estimated). The true values are the
simulation's inputs, not the estimator's outputs.

The issue's full set (10-min sessions at 160 and 200 km/h, three ζ_c, two seeds each, and two
halved rear dampers) runs in memory (``session_testing``): the session ``simulate --measured``
would write, handed to the fit as the bag's readers return it. The bag's round trip changes
no number of the result (``test_identify_in_memory_is_identify_of_the_bag``), and it cost
about half of each of those 14 tests (a 10-min bag written and read: 3 s of 7 s alone). The
command itself, on bags, runs a 5-min worn rear damper (with ``--plot`` and
``--write-config``), a case where noisy sensors leave the front/rear split undetermined, and
the bad bags and options.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

import pytest

from ride_vibration.analysis.identify import IdentifyOptions, identify, identify_spectra, spectra
from ride_vibration.analysis.measured import measure
from ride_vibration.analysis.session import SessionOptions, SpeedProfile, generate_session
from ride_vibration.analysis.session_bag import write_session
from ride_vibration.bag import open_bag
from ride_vibration.cli import main
from ride_vibration.live.imu_sensor import ImuOptions
from ride_vibration.params import load_params, reference_params
from session_testing import measured_session, measured_signals, recorded_inputs


def _session(path: pathlib.Path, speed: int, zeta_c: str, zeta_b: str, seed: int,
             duration: int, noise: float = 0.02) -> pathlib.Path:
    assert main(['simulate', '--speed-kmh', str(speed), '--duration', str(duration),
                 '--track', 'ore-good', '--seed', str(seed), '--out', str(path), '--measured',
                 '--imu-noise', str(noise), '--true-zeta-c', zeta_c,
                 '--true-zeta-b', zeta_b]) == 0
    return path


def _identify(capsys, bag: pathlib.Path, *extra: str) -> dict:
    capsys.readouterr()
    assert main(['identify', str(bag), '--json', *extra]) == 0
    return json.loads(capsys.readouterr().out)


def _check(result: dict, zeta_c: tuple[float, float], zeta_b: tuple[float, float]) -> None:
    """Front/rear estimates within ±10 % (ζ_c) and ±20 % (ζ_b) of the truth."""
    est = result['estimates']
    for level, truth, tol in (('zeta_c', zeta_c, 0.10), ('zeta_b', zeta_b, 0.20)):
        for side, value in zip(('front', 'rear'), truth):
            name = f'{level}_{side}' if f'{level}_{side}' in est else level
            assert est[name]['determined'], f'{name} not determined: {est[name]["note"]}'
            assert est[name]['value'] == pytest.approx(value, rel=tol), \
                f'{name}: {est[name]["value"]:.4f}, true {value}'


@pytest.mark.slow  # 27 s in a loaded 2-core run
def test_halved_rear_secondary_damping_is_attributed_to_the_rear(tmp_path, capsys):
    bag = _session(tmp_path / 'worn', 200, '0.12,0.06', '0.22', seed=3, duration=300)
    out = tmp_path / 'identified.yaml'
    plot = tmp_path / 'psd.png'
    result = _identify(capsys, bag, '--write-config', str(out), '--plot', str(plot))
    assert result['structure']['zeta_c'] == 'per_bogie'
    _check(result, (0.12, 0.06), (0.22, 0.22))
    front, rear = (result['estimates'][f'zeta_c_{s}'] for s in ('front', 'rear'))
    assert rear['high'] < front['low']          # the rear, not the front, is the worn one
    assert 0.9 < result['track_level']['value'] < 1.1
    assert plot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    # The written vehicle file: loads, carries the identified values and their provenance.
    params = load_params(out)
    assert params.bogie_zeta(2)[1] == pytest.approx(rear['value'])
    assert params.bogie_zeta(1)[1] == pytest.approx(front['value'])
    text = out.read_text()
    assert str(bag.resolve()) in text and '95 % interval' in text and 'jackknife' in text
    assert params.k_zc == load_params().k_zc     # stiffnesses stay nominal


@pytest.mark.slow  # 32 s in a loaded 2-core run
def test_noisy_sensors_leave_the_front_rear_split_undetermined(tmp_path, capsys):
    bag = _session(tmp_path / 'noisy', 160, '0.12', '0.22', seed=12, duration=300, noise=1.0)
    out = tmp_path / 'identified.yaml'
    result = _identify(capsys, bag, '--write-config', str(out))
    assert result['structure'] == {'zeta_c': 'common', 'zeta_b': 'common'}
    assert {'zeta_c_front', 'zeta_c_rear', 'zeta_b_front', 'zeta_b_rear'} <= \
        set(result['undetermined'])
    assert any('stiffnesses' in item for item in result['undetermined'])
    assert result['estimates']['zeta_c']['value'] == pytest.approx(0.12, rel=0.10)
    assert 'rear_bogie' not in out.read_text()
    assert load_params(out).is_symmetric


def test_bad_bags_and_options_are_one_line(tmp_path, capsys):
    plain = tmp_path / 'plain'
    assert main(['simulate', '--speed-kmh', '120', '--duration', '20', '--out',
                 str(plain)]) == 0
    short = tmp_path / 'short'
    assert main(['simulate', '--speed-kmh', '120', '--duration', '60', '--out', str(short),
                 '--measured']) == 0
    for argv, message in (([str(plain)], 'no measured accelerations'),
                          ([str(short)], 'needs at least'),
                          ([str(short), '--fmin', '5', '--fmax', '2'], 'the band must'),
                          ([str(short), '--plot', 'x.svg'], '.png'),
                          ([str(tmp_path / 'missing')], 'missing')):
        capsys.readouterr()
        assert main(['identify', *argv]) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err


CASES = [(speed, zeta_c, zeta_b, seed)
         for speed in (160, 200)
         for zeta_c, zeta_b, seeds in ((0.06, 0.30, (1, 2)), (0.12, 0.22, (3, 4)),
                                       (0.24, 0.15, (5, 6)))
         for seed in seeds]


def _identify_in_memory(nominal, session, imu) -> dict:
    """Return ``identify --json``'s result for a ``measured_session``, in memory."""
    sp = spectra(measured_signals(imu), recorded_inputs(session), nominal, IdentifyOptions(),
                 'in memory')
    return identify_spectra(sp, nominal).summary()


def test_identify_in_memory_is_identify_of_the_bag(tmp_path):
    """The ten-minute set runs in memory: the bag's round trip changes no number of the fit."""
    nominal, session, imu = measured_session(200, 7, 120, (0.12, 0.06), (0.22, 0.22))
    write_session(session, tmp_path / 'bag', measured=imu)
    with open_bag(tmp_path / 'bag') as reader:
        assert 'ride_vibration.measured' in reader.metadata.custom_data   # the truth is there
        recorded = identify(reader, nominal)                             # but not read
    assert recorded.segments >= 2 and not recorded.notes
    assert _identify_in_memory(nominal, session, imu) == recorded.summary()


@pytest.mark.slow
@pytest.mark.parametrize('speed, zeta_c, zeta_b, seed', CASES)
def test_ten_minute_sessions_recover_the_true_damping(speed, zeta_c, zeta_b, seed):
    result = _identify_in_memory(*measured_session(speed, seed, 600, (zeta_c, zeta_c),
                                                   (zeta_b, zeta_b)))
    _check(result, (zeta_c, zeta_c), (zeta_b, zeta_b))


@pytest.mark.slow
@pytest.mark.parametrize('speed, seed', [(160, 21), (200, 22)])
def test_ten_minute_sessions_attribute_a_halved_rear_damper(speed, seed):
    _check(_identify_in_memory(*measured_session(speed, seed, 600, (0.12, 0.06), (0.22, 0.22))),
           (0.12, 0.06), (0.22, 0.22))


@pytest.mark.slow  # 7 s in a loaded 2-core run
def test_a_dead_sensor_is_left_out_and_said(tmp_path):
    nominal = reference_params()
    session = generate_session(nominal, SessionOptions(duration_s=100,
                                                       speed=SpeedProfile.constant(45.0)))
    measured = measure(session, nominal.with_damping(zeta_c=0.2), ImuOptions())
    measured.accel_z[:, 1] = 9.80665          # the front sensor stuck
    write_session(session, tmp_path / 'dead', measured=measured)
    with open_bag(tmp_path / 'dead') as reader:
        result = identify(reader, nominal)
    assert result.points == ('center', 'rear')
    assert any('front left out' in note for note in result.notes)
    estimate = result.estimates.get('zeta_c') or result.estimates['zeta_c_front']
    assert estimate.value == pytest.approx(0.2, rel=0.1)


@pytest.mark.slow
def test_a_chainage_off_by_25_m_changes_nothing_that_matters(tmp_path):
    """Spectral, not sample by sample: the truth ran 25 m further along than recorded."""
    nominal = reference_params()
    session = generate_session(nominal, SessionOptions(
        duration_s=300, speed=SpeedProfile.constant(200 / 3.6), seed=8))
    shifted = dataclasses.replace(session, profile_x=session.profile_x + 25.0)
    measured = measure(shifted, nominal.with_bogie_damping(2, zeta_c=0.06), ImuOptions(seed=8))
    write_session(session, tmp_path / 'shifted', measured=measured)
    with open_bag(tmp_path / 'shifted') as reader:
        result = identify(reader, nominal)
    assert result.estimates['zeta_c_front'].value == pytest.approx(0.12, rel=0.1)
    assert result.estimates['zeta_c_rear'].value == pytest.approx(0.06, rel=0.1)
