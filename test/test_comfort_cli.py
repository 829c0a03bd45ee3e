"""The ``weighting`` and ``comfort`` commands: JSON contract, plots, one-line errors."""

import json
import math

import numpy as np
import pytest

from ride_vibration.cli import main

FS = 200.0


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_weighting_json_matches_iso2631_table3(capsys):
    code, out, _ = _run(capsys, 'weighting', '--filter', 'wk', '--freqs', '1,2,4,8', '--json')
    assert code == 0
    data = json.loads(out)
    assert data['filter'] == 'wk' and data['frequencies_hz'] == [1.0, 2.0, 4.0, 8.0]
    # ISO 2631-1 Table 3, Wk at nominal 1, 2, 4, 8 Hz.
    np.testing.assert_allclose(data['magnitude'], [0.482, 0.531, 0.967, 1.036], rtol=6e-3)


@pytest.mark.slow  # 15 s in a loaded 2-core run
def test_weighting_digital_error_and_plot(capsys, tmp_path):
    plot = tmp_path / 'w.png'
    code, out, _ = _run(capsys, 'weighting', '--filter', 'wb-iso', '--freqs', '1,16,150',
                        '--fs', '200', '--json', '--plot', str(plot))
    assert code == 0
    digital = json.loads(out)['digital']
    assert digital['magnitude'][2] is None  # above Nyquist
    assert max(abs(e) for e in digital['relative_error'][:2]) < 5e-3
    assert plot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_weighting_bad_plot_name_exits_2(capsys):
    code, _, err = _run(capsys, 'weighting', '--filter', 'wd', '--plot', 'w.svg')
    assert code == 2 and err.count('\n') == 1


def _write(path, header, rows):
    path.write_text(header + '\n' + ''.join(','.join(repr(float(v)) for v in row) + '\n'
                                            for row in rows))
    return str(path)


def _tone(seconds, amplitude=0.5, f=2.0, t0=0.0):
    t = np.arange(int(seconds * FS)) / FS
    return t0 + t, amplitude * np.sin(2 * np.pi * f * t)


@pytest.mark.slow  # 12 s in a loaded 2-core run
def test_comfort_json_contract(capsys, tmp_path):
    t, a = _tone(40.0, t0=100.0)
    path = _write(tmp_path / 'r.csv', 't,a', zip(t, a))
    code, out, _ = _run(capsys, 'comfort', '--input', path, '--json')
    assert code == 0
    data = json.loads(out)
    for key in ('weighting', 'fs_hz', 'duration_s', 'weighted_rms', 'cc_z', 'n_mv_z',
                'n_mv_z_partial', 'sperling_wz', 'class'):
        assert key in data
    assert data['weighting'] == 'wb-en12299'
    assert data['fs_hz'] == pytest.approx(FS) and data['duration_s'] == pytest.approx(40.0)
    assert data['cc_z']['t'][0] == pytest.approx(105.0)  # times on the file's clock
    assert len(data['cc_z']['t']) == len(data['cc_z']['value']) == 36
    assert data['n_mv_z'] == [] and data['class_source'] == 'n_mv_z_partial'
    # |Wb(2 Hz)| * A / sqrt(2) after warm-up (Wb-EN12299 closed form at 2 Hz, 0.43668).
    settled = [v for v, w in zip(data['cc_z']['value'], data['cc_z']['warmup']) if not w]
    np.testing.assert_allclose(settled, 0.43668 * 0.5 / math.sqrt(2), rtol=5e-3)
    assert data['n_mv_z_partial'] == pytest.approx(6 * 0.43668 * 0.5 / math.sqrt(2), rel=5e-3)


@pytest.mark.slow  # 10 s in a loaded 2-core run
def test_comfort_single_column_with_fs_and_plot(capsys, tmp_path):
    _, a = _tone(12.0)
    path = _write(tmp_path / 'a.csv', 'a', ((v,) for v in a))
    plot = tmp_path / 'c.png'
    code, out, _ = _run(capsys, 'comfort', '--input', path, '--fs', '200',
                        '--weighting', 'wb-iso', '--plot', str(plot))
    assert code == 0 and 'wb-iso' in out
    assert plot.read_bytes()[:4] == b'\x89PNG'


@pytest.mark.parametrize('case, message', [
    ('no_a', 'no column "a"'), ('no_t_no_fs', '--fs'), ('backwards', 'not increasing'),
    ('nan', 'NaN'), ('short', 'shorter than one'), ('jitter', 'not uniformly'),
    ('fs_mismatch', 'disagrees'), ('missing', 'cannot read'), ('text', 'r.csv')])
def test_comfort_bad_input_is_one_line_and_exit_2(capsys, tmp_path, case, message):
    t, a = _tone(20.0)
    rows, header, extra = list(zip(t, a)), 't,a', []
    if case == 'no_a':
        header = 't,b'
    elif case == 'no_t_no_fs':
        header, rows = 'a', [(v,) for v in a]
    elif case == 'backwards':
        rows[50], rows[51] = rows[51], rows[50]
    elif case == 'nan':
        rows[70] = (rows[70][0], float('nan'))
    elif case == 'short':
        rows = rows[:int(4 * FS)]
    elif case == 'jitter':
        rows[10] = (rows[10][0] + 0.3 / FS, rows[10][1])
    elif case == 'fs_mismatch':
        extra = ['--fs', '100']
    path = _write(tmp_path / 'r.csv', header, rows)
    if case == 'missing':
        path = str(tmp_path / 'absent.csv')
    elif case == 'text':
        (tmp_path / 'r.csv').write_text('t,a\n0,1\n0.005,oops\n')
    code, out, err = _run(capsys, 'comfort', '--input', path, *extra)
    assert code == 2 and out == ''
    assert err.count('\n') == 1 and message in err, err
