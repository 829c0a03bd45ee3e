"""The vehicle parameter file: loading, eq 46 damping, and clear errors for bad values."""

import copy
import math

import pytest
import yaml

from ride_vibration.errors import ParameterError
from ride_vibration.params import config_dir, load_params, params_from_mapping

REFERENCE = yaml.safe_load((config_dir() / 'reference_vehicle.yaml').read_text())


def _with(section, name, entry):
    data = copy.deepcopy(REFERENCE)
    if entry is None:
        del data[section][name]
    else:
        data[section][name] = entry
    return data


def test_reference_values_and_eq46_damping():
    params = load_params()
    assert params.L == 26.4 and params.a_c == 9.5 and params.a_b == 1.28
    assert params.J_c == pytest.approx(34000 * 26.4 ** 2 / 12)
    assert params.J_b == pytest.approx(3200 * 0.81 ** 2)
    # Eq 46: ζ = 4c/(2√(4 k m)), i.e. c = ζ√(k m), per side / per axle box.
    assert params.c_zc == pytest.approx(0.12 * math.sqrt(0.60e6 * 34000))
    assert params.c_zb == pytest.approx(0.22 * math.sqrt(1.10e6 * 3200))
    assert 4 * params.c_zc / (2 * math.sqrt(4 * params.k_zc * params.m_c)) == \
        pytest.approx(0.12)
    doubled = params.with_damping(zeta_b=0.44, zeta_c=0.24)
    assert (doubled.zeta_b, doubled.zeta_c) == pytest.approx((0.44, 0.24))
    assert doubled.k_zc == params.k_zc


def test_every_entry_has_unit_and_provenance():
    for section, block in REFERENCE.items():
        if section == 'name':
            continue
        for name, entry in block.items():
            assert entry['unit'] and entry['provenance'].strip(), f'{section}.{name}'


def test_explicit_damping_values():
    data = copy.deepcopy(REFERENCE)
    data['damping'] = {'c_zc': {'value': 20000.0, 'unit': 'N*s/m', 'provenance': 'test'},
                       'c_zb': {'value': 9000.0, 'unit': 'N*s/m', 'provenance': 'test'}}
    params = params_from_mapping(data)
    assert params.c_zc == 20000.0
    assert params.zeta_c == pytest.approx(20000.0 / math.sqrt(0.60e6 * 34000))


@pytest.mark.parametrize('section, name, entry, message', [
    ('bogie', 'm_b', None, r'bogie\.m_b \(kg\) is missing'),
    ('bogie', 'm_bb', {'value': 1.0, 'unit': 'kg', 'provenance': 'x'}, 'unknown parameter'),
    ('track', 'k_H', {'value': float('nan'), 'unit': 'N/m', 'provenance': 'x'}, 'finite'),
    ('track', 'k_H', {'value': float('inf'), 'unit': 'N/m', 'provenance': 'x'}, 'finite'),
    ('carbody', 'm_c', {'value': -1.0, 'unit': 'kg', 'provenance': 'x'}, 'positive'),
    ('carbody', 'EI', {'value': 0.0, 'unit': 'N*m^2', 'provenance': 'x'}, 'positive'),
    ('carbody', 'm_c', {'value': 'heavy', 'unit': 'kg', 'provenance': 'x'}, 'number'),
    ('carbody', 'm_c', {'value': 34000.0, 'unit': 't', 'provenance': 'x'}, "unit must be 'kg'"),
    ('carbody', 'm_c', {'value': 34000.0, 'unit': 'kg'}, 'provenance'),
    ('carbody', 'm_c', 34000.0, 'expected a mapping'),
])
def test_bad_values_are_named(section, name, entry, message):
    with pytest.raises(ParameterError, match=message):
        params_from_mapping(_with(section, name, entry))


def test_damping_given_twice_or_not_at_all():
    data = copy.deepcopy(REFERENCE)
    data['damping']['c_zc'] = {'value': 1.0, 'unit': 'N*s/m', 'provenance': 'x'}
    with pytest.raises(ParameterError, match='exactly one of zeta_c or c_zc'):
        params_from_mapping(data)
    data = copy.deepcopy(REFERENCE)
    del data['damping']['zeta_b']
    with pytest.raises(ParameterError, match='exactly one of zeta_b or c_zb'):
        params_from_mapping(data)


def test_unknown_section_and_impossible_geometry():
    with pytest.raises(ParameterError, match='unknown section'):
        params_from_mapping({**REFERENCE, 'brakes': {}})
    data = _with('geometry', 'two_a_c', {'value': 30.0, 'unit': 'm', 'provenance': 'x'})
    with pytest.raises(ParameterError, match='under the carbody'):
        params_from_mapping(data)


def test_unreadable_and_invalid_files(tmp_path):
    with pytest.raises(ParameterError, match='cannot read parameter file'):
        load_params(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('geometry: [unclosed')
    with pytest.raises(ParameterError, match='not valid YAML'):
        load_params(bad)
    bad.write_text('- a list\n')
    with pytest.raises(ParameterError, match=str(bad)):
        load_params(bad)


def test_damping_ratio_validation():
    params = load_params()
    with pytest.raises(ParameterError, match='zeta_c'):
        params.with_damping(zeta_c=-0.1)
    with pytest.raises(ParameterError, match='plausible'):
        params.with_damping(zeta_b=50.0)
