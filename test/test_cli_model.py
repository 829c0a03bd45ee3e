"""The command line contract of modes, response and psd: JSON shapes, units, exit codes."""

import argparse
import json
import subprocess
import sys

import numpy as np
import pytest

from ride_vibration.cli import build_parser, main
from ride_vibration.model.response import acceleration_psd, acceleration_response
from ride_vibration.params import reference_params
from ride_vibration.track.spectra import track_spectrum


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_modes_json(capsys):
    data = _json(capsys, ['modes', '--json'])
    systems = {m['system'] for m in data['modes']}
    assert systems == {'symmetric', 'antisymmetric', 'decoupled'}
    assert len(data['modes']) == 22
    bending = [m for m in data['modes'] if m['name'] == 'carbody symmetric bending']
    assert bending[0]['frequency_hz'] == pytest.approx(8.20, rel=0.01)


def test_response_json_matches_the_library(capsys):
    data = _json(capsys, ['response', '--speed-kmh', '200', '--zeta-c', '0.24',
                          '--freqs', '1.17,8.2,15', '--json'])
    assert data['speed_mps'] == pytest.approx(200 / 3.6)
    assert data['zeta_c'] == pytest.approx(0.24) and data['zeta_b'] == pytest.approx(0.22)
    assert data['frequencies_hz'] == [1.17, 8.2, 15.0]
    expected = np.abs(acceleration_response(reference_params().with_damping(zeta_c=0.24),
                                            200 / 3.6, [1.17, 8.2, 15]))
    for point, row in zip(('center', 'front', 'rear'), expected):
        # The same solve of eqs 41-44 in another call; JSON's repr round-trips floats exactly.
        np.testing.assert_allclose(data['points'][point], row, rtol=1e-12)


def test_psd_json_rms_is_the_integral(capsys):
    data = _json(capsys, ['psd', '--speed-kmh', '160', '--track', 'ore-poor', '--fmin', '0.5',
                          '--fmax', '20', '--df', '0.01', '--json'])
    f = np.asarray(data['frequencies_hz'])
    assert f[0] == pytest.approx(0.5) and f[-1] == pytest.approx(20.0)
    psd = acceleration_psd(reference_params(), 160 / 3.6, f, track_spectrum('ore-poor'))
    np.testing.assert_allclose(data['points']['rear'], psd[2], rtol=1e-12)  # as above
    for point in ('center', 'front', 'rear'):
        values = np.asarray(data['points'][point])
        assert data['rms'][point] == pytest.approx(np.sqrt(np.sum(
            (values[1:] + values[:-1]) / 2 * np.diff(f))), rel=1e-9)


def test_csv_and_plot(capsys, tmp_path):
    png = tmp_path / 'response.png'
    assert main(['response', '--speed-kmh', '100', '--fmin', '1', '--fmax', '2', '--df',
                 '0.5', '--csv', '--plot', str(png)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith('frequency_hz,center') and len(lines) == 4
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.parametrize('argv, message', [
    (['response', '--speed-kmh', '-5'], 'must be within 1-1000 km/h'),
    (['response', '--speed-kmh', 'nan'], 'must be finite'),
    (['response', '--speed-kmh', '200', '--freqs', '1,x'], 'not a number'),
    (['response', '--speed-kmh', '200', '--fmin', '5', '--fmax', '1'], 'must be above'),
    (['response', '--speed-kmh', '200', '--plot', 'out.jpg'], '.png'),
    (['psd', '--speed-kmh', '200', '--track', 'bumpy'], 'invalid choice'),
    (['psd', '--speed-kmh', '200', '--config', '/nonexistent.yaml'], 'cannot read'),
    (['response', '--speed-kmh', '200', '--zeta-c', '-1'], 'must be within 0-10'),
    (['modes', '--jsn'], 'unrecognized'),
    (['response', '--speed-kmh', '200', '--plot', '/proc/no/such/dir/r.png'], '/proc/no'),
    (['paper', '--out', '/proc/no/such/dir'], '/proc/no'),
])
def test_bad_arguments_one_line_exit_2(capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        code = main(argv)
        raise SystemExit(code)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and 'Traceback' not in err


def _command_names():
    subparsers = next(action for action in build_parser()._actions
                      if isinstance(action, argparse._SubParsersAction))
    return sorted(subparsers.choices)


def test_every_subcommand_has_help():
    names = _command_names()
    assert {'modes', 'response', 'psd', 'bench', 'optimize-damping'} <= set(names)
    for name in names:
        with pytest.raises(SystemExit) as exit_info:
            main([name, '--help'])
        assert exit_info.value.code == 0


@pytest.mark.slow  # 35 s in a loaded 2-core run
def test_python_dash_m_entry_point():
    result = subprocess.run([sys.executable, '-m', 'ride_vibration', 'modes', '--json'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)['modes']
