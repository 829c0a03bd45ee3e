"""
``calibrate --modes FILE``: the stiffnesses measured modal frequencies determine.

Round trip: from a start vehicle whose fitted parameters are 15-40 % off, the reference
vehicle's own ten frequencies must give back the reference file's values (the file's numbers,
not the code's). Against the paper: its ten printed frequencies must give model-notes' rounded
values within 1.5 % and residuals within the 0.15 % model-notes states. Under-determined
problems are refused in one line.
"""

from __future__ import annotations

import json

import pytest
import yaml

from ride_vibration.analysis.calibrate import MODE_KEYS, model_frequencies
from ride_vibration.analysis.vehicle_file import nominal_mapping, with_entries, write_vehicle
from ride_vibration.cli import main
from ride_vibration.params import config_dir, load_params, reference_params

#: docs/model-notes.md, "Parameter set": the fitted values (as written in the reference file).
FITTED = {'EI': 3.20e9, 'k_zc': 0.60e6, 'k_xc': 1.90e6, 'k_zb': 1.10e6, 'i_b': 0.81}
SECTIONS = {'EI': 'carbody', 'k_zc': 'secondary_suspension', 'k_xc': 'secondary_suspension',
            'k_zb': 'primary_suspension', 'i_b': 'bogie'}
OFF = {'EI': 1.3, 'k_zc': 0.7, 'k_xc': 1.4, 'k_zb': 0.85, 'i_b': 1.15}


def _run(capsys, *argv: str) -> dict:
    capsys.readouterr()
    assert main(['calibrate', *argv, '--json']) == 0
    return json.loads(capsys.readouterr().out)


def _modes_file(path, modes: dict[str, float]) -> str:
    path.write_text(yaml.safe_dump({'modes': [{'name': k.replace('_', ' '), 'frequency_hz': f}
                                              for k, f in modes.items()]}))
    return str(path)


def test_recovers_the_reference_stiffnesses_from_its_own_ten_frequencies(tmp_path, capsys):
    keys = list(MODE_KEYS)
    own = dict(zip(keys, model_frequencies(reference_params(), keys).tolist()))
    modes = _modes_file(tmp_path / 'own.yaml', own)
    start = tmp_path / 'start.yaml'
    write_vehicle(with_entries(nominal_mapping(None), {
        (SECTIONS[n], n): (FITTED[n] * OFF[n], 'test: deliberately wrong start') for n in FITTED},
        name='wrong start'), start)
    out = tmp_path / 'calibrated.yaml'
    result = _run(capsys, '--modes', modes, '--config', str(start), '--write-config', str(out))
    for name, value in FITTED.items():
        assert result['fitted'][name]['value'] == pytest.approx(value, rel=1e-6), name
    assert max(abs(m['residual_percent']) for m in result['modes']) < 1e-6
    undetermined = result['undetermined']
    for name in ('k_thc', 'k_xb', 'k_zs', 'k_H', 'h_c', 'h_b1', 'h_b2', 'damping'):
        assert name in undetermined, name
    assert 'confounded' in undetermined['h_b2'] and 'no given mode' in undetermined['k_H']
    params = load_params(out)
    for name, value in FITTED.items():
        assert getattr(params, name) == pytest.approx(value, rel=1e-6)
    text = out.read_text()
    assert 'calibrated from the modes file' in text and 'own.yaml' in text
    assert 'deliberately wrong start' not in text


def test_the_papers_ten_frequencies_give_model_notes_values(capsys):
    result = _run(capsys, '--modes', str(config_dir() / 'reference_modes.yaml'))
    for name, value in FITTED.items():
        assert result['fitted'][name]['value'] == pytest.approx(value, rel=0.015), name
        assert result['fitted'][name]['std'] > 0
    assert max(abs(m['residual_percent']) for m in result['modes']) < 0.15


@pytest.mark.parametrize('modes, fit, message', [
    ({'bounce': 1.2, 'pitch': 1.5, 'first_bending': 8.0}, None, '3 frequencies for 5'),
    ({'bounce': 1.2, 'pitch': 1.5, 'first_bending': 8.0}, 'k_zc,i_b,EI', 'fix only i_b'),
    ({'bounce': 1.2, 'pitch': 1.5}, 'k_xb', 'no given mode depends on k_xb'),
    ({'sway': 1.0}, None, "unknown mode 'sway'"),
])
def test_under_determined_and_bad_files_are_refused_in_one_line(tmp_path, capsys, modes,
                                                                fit, message):
    path = _modes_file(tmp_path / 'm.yaml', modes)
    capsys.readouterr()
    assert main(['calibrate', '--modes', path] + (['--fit', fit] if fit else [])) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


def test_a_vehicle_with_different_bogies_is_refused(tmp_path, capsys):
    worn = tmp_path / 'worn.yaml'
    data = nominal_mapping(None)
    data['rear_bogie'] = {'k_zc': {'value': 0.5e6, 'unit': 'N/m', 'provenance': 'test'}}
    write_vehicle(data, worn)
    capsys.readouterr()
    assert main(['calibrate', '--modes', str(config_dir() / 'reference_modes.yaml'),
                 '--config', str(worn)]) == 2
    assert 'identical front and rear bogies' in capsys.readouterr().err
