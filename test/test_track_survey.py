"""
Survey files: every form reads to the same profile, bad files are one line, simulate runs on one.

The reference profile is synthesized here and written in each form by hand (numpy text
output, not the reader's code), so a reader that scales, averages or orders wrongly fails.
"""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

from ride_vibration.analysis.session import SessionOptions, SpeedProfile, generate_session
from ride_vibration.analysis.session_bag import cloud_bytes
from ride_vibration import topics as tp
from ride_vibration.bag import BagWriter, open_bag
from ride_vibration.cli import main
from ride_vibration.errors import RideVibrationError
from ride_vibration.params import load_params
from ride_vibration.track.profile import ProfileBuffer
from ride_vibration.track.survey import read_survey

RNG = np.random.default_rng(7)
# An irregularly spaced 2-km line: 0.2-0.3 m steps, from chainage 12 345 m.
X = np.round(12_345.0 + np.cumsum(RNG.uniform(0.2, 0.3, 8000)), 4)
Z = np.round(1e-3 * np.sin(2 * np.pi * X / 37.0) + RNG.normal(0.0, 5e-4, X.size), 7)


def _write(path: pathlib.Path, header: str, columns, fmt: str = '%.15g',
           comment: str = '') -> pathlib.Path:
    np.savetxt(path, np.column_stack(columns), delimiter=',', header=header, comments='',
               fmt=fmt)
    if comment:
        text = path.read_text().splitlines(keepends=True)
        text.insert(0, comment)
        text.insert(len(text) // 2, '# a comment in the middle of the data\n')
        path.write_text(''.join(text))
    return path


def _bag(path: pathlib.Path) -> pathlib.Path:
    """Write the profile as overlapping clouds, as a measuring train's recording would be."""
    with BagWriter(path) as bag:
        bag.add_topic(tp.PROFILE_SEGMENTS, tp.CLOUD_TYPE, tp.INPUT_QOS)
        for i, start in enumerate(range(0, X.size, 500)):
            part = slice(max(0, start - 50), start + 500)   # 50 samples re-sent each time
            stamp = (i + 1) * 10**9
            bag.write(tp.PROFILE_SEGMENTS, stamp, cloud_bytes(stamp, X[part], Z[part]))
    return path


@pytest.fixture(scope='module')
def forms(tmp_path_factory):
    d = tmp_path_factory.mktemp('forms')
    return {
        'eta_m': _write(d / 'm.csv', 'chainage_m,eta_m', (X, Z)),
        'eta_mm, comments': _write(d / 'mm.csv', 'chainage_m,eta_mm', (X, 1e3 * Z),
                                   comment='# recording car 4711, 2026-05-01\n'),
        'km, extra column': _write(d / 'km.csv', 'gauge_mm,chainage_km,eta_mm',
                                   (np.full(X.size, 1435.0), X / 1e3, 1e3 * Z)),
        # The rails differ by a cross level that the mean must remove.
        'left/right': _write(d / 'lr.csv', 'chainage_m,left_level_mm,right_level_mm',
                             (X, 1e3 * Z + 2.0 * np.cos(X), 1e3 * Z - 2.0 * np.cos(X))),
        'bag': _bag(d / 'profile_bag'),
    }


@pytest.mark.parametrize('form', ['eta_m', 'eta_mm, comments', 'km, extra column',
                                  'left/right', 'bag'])
def test_every_form_reads_to_the_same_profile(forms, form):
    survey = read_survey(forms[form])
    np.testing.assert_allclose(survey.chainage_m, X, rtol=0, atol=1e-9)
    np.testing.assert_allclose(survey.eta_m, Z, rtol=0, atol=1e-12)
    assert survey.missing == 0


def test_excel_export_with_bom_and_crlf_reads(tmp_path):
    path = tmp_path / 'excel.csv'
    path.write_bytes(b'\xef\xbb\xbfchainage_m,eta_mm\r\n0,1\r\n0.25,2\r\n0.5,\r\n0.75,1\r\n')
    survey = read_survey(path)
    assert survey.chainage_m.tolist() == [0.0, 0.25, 0.75] and survey.missing == 1
    np.testing.assert_allclose(survey.eta_m, [1e-3, 2e-3, 1e-3])


def test_window_is_a_view_with_the_interval_covered(forms):
    survey = read_survey(forms['eta_m'])
    x, z = survey.window(13_000.0, 13_100.0)
    assert np.shares_memory(x, survey.chainage_m) and np.shares_memory(z, survey.eta_m)
    assert x[0] <= 13_000.0 < x[1] and x[-2] < 13_100.0 <= x[-1]


def test_missing_cells_are_gaps_never_bridged_beyond_max_gap(tmp_path):
    x = np.arange(0.0, 100.0, 0.25)
    text = ['# a gap of 5 m at 40-45 m and one missing sample at 10 m', 'chainage_m,eta_mm']
    for xi in x:
        cell = '' if 40.0 < xi < 45.0 else 'NaN' if xi == 10.0 else f'{np.sin(xi):.6f}'
        text.append(f'{xi:g},{cell}')
    path = tmp_path / 'gaps.csv'
    path.write_text('\n'.join(text) + '\n')
    survey = read_survey(path)
    assert survey.missing == 19 + 1
    assert survey.gaps(1.0).tolist() == [[40.0, 45.0]]
    buffer = ProfileBuffer(max_gap_m=1.0)
    buffer.add(survey.chainage_m, survey.eta_m)
    _, covered = buffer.sample(np.array([10.0, 42.5]))
    assert covered.tolist() == [True, False]     # 0.5 m bridged, 5 m not


BAD = {
    'decreasing': ('chainage_m,eta_mm\n0,1\n0.5,1\n0.25,1\n', 4, 'decreasing chainage'),
    'duplicated': ('# c\nchainage_m,eta_mm\n0,1\n0.25,1\n0.25,2\n', 5, 'duplicated chainage'),
    'unit': ('chainage_m,eta_inch\n0,1\n', 1, "unknown unit 'inch'"),
    'chainage unit': ('chainage_ft,eta_mm\n0,1\n', 1, 'unknown unit'),
    'non-numeric': ('chainage_m,eta_mm\n0,1\n0.25,1\n0.5,1.2.3\n', 4, 'not a number'),
    'short row': ('chainage_m,eta_mm\n0,1\n0.25\n', 3, 'cells'),
    'no level column': ('chainage_m,speed\n0,1\n', 1, 'needs eta_m'),
    'mm labelled m': ('chainage_m,eta_m\n0,1.5\n0.25,2\n', 2, 'absurd'),
    'missing chainage': ('chainage_m,eta_mm\n0,1\n,2\n', 3, 'chainage missing'),
    'semicolons': ('chainage_m;eta_mm\n0;1\n', 1, 'separated by ";"'),
}


@pytest.mark.parametrize('case', sorted(BAD))
def test_bad_file_is_one_line_naming_file_and_line(tmp_path, capsys, case):
    text, line, problem = BAD[case]
    path = tmp_path / 'bad.csv'
    path.write_text(text)
    with pytest.raises(RideVibrationError, match=problem):
        read_survey(path)
    code = main(['simulate', '--speed-kmh', '100', '--duration', '1', '--track-file',
                 str(path), '--out', str(tmp_path / 'bag')])
    err = capsys.readouterr().err
    assert code == 2 and err.count('\n') == 1 and 'Traceback' not in err
    assert f'{path}:{line}: ' in err and problem in err


def test_simulate_on_a_file_equals_the_synthetic_session_on_the_same_line(tmp_path):
    """A survey holding the synthetic profile gives the synthetic session sample for sample."""
    params = load_params(None)
    speed = SpeedProfile(np.array([0.0, 20.0]), np.array([40.0, 60.0]))
    synthetic = generate_session(params, SessionOptions(duration_s=20.0, speed=speed, seed=3))
    # The profile the synthetic session published, written to a file in mm (15 digits).
    path = _write(tmp_path / 'line.csv', 'chainage_m,eta_mm',
                  (synthetic.profile_x, 1e3 * synthetic.profile_z), fmt='%.15g')
    assert main(['simulate', '--speed-profile', str(_speed_csv(tmp_path)), '--duration', '20',
                 '--track-file', str(path), '--start-chainage', '0', '--out',
                 str(tmp_path / 'bag')]) == 0
    with open_bag(tmp_path / 'bag') as reader:
        got = reader.read_arrays(tp.ACCEL['front'], ['accel.linear.z'])['accel.linear.z']
    np.testing.assert_allclose(got, synthetic.accel[:, 1], rtol=0,
                               atol=1e-9 * np.abs(synthetic.accel).max())


def _speed_csv(tmp_path: pathlib.Path) -> pathlib.Path:
    path = tmp_path / 'speed.csv'
    path.write_text('t,speed_mps\n0,40\n20,60\n')
    return path


def test_start_chainage_off_the_survey_is_refused(forms, tmp_path, capsys):
    assert main(['simulate', '--speed-kmh', '100', '--duration', '1', '--track-file',
                 str(forms['eta_m']), '--start-chainage', '0', '--out',
                 str(tmp_path / 'b')]) == 2
    assert 'off the survey' in capsys.readouterr().err


def test_bag_without_profile_is_an_error(tmp_path):
    path = tmp_path / 'empty_bag'
    with BagWriter(path) as bag:
        bag.add_topic(tp.SPEED, tp.TWIST_TYPE, tp.INPUT_QOS)
    with open_bag(path):
        pass
    with pytest.raises(RideVibrationError, match='no samples'):
        read_survey(path)
