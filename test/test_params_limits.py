"""
Vehicle values the model cannot compute with are refused when the parameters are built.

The ranges of ``params.VALUE_RANGES`` claim that inside them the model is numerically sound:
checked here at their corners (the modes, the frequency response, the PSD and the exact ZOH
discretisation the node steps with all finite), and that the values just outside, and the
hopeless 1e-300 / 1e300, are refused with the parameter named, from a file as from code.
"""

import dataclasses
import itertools
import warnings

import numpy as np
import pytest

from ride_vibration.errors import ParameterError
from ride_vibration.model.modes import natural_modes
from ride_vibration.model.response import acceleration_psd, acceleration_response
from ride_vibration.model.statespace import continuous_model, discretise
from ride_vibration.params import UNITS, VALUE_RANGES, config_dir, load_params, reference_params
from ride_vibration.track.spectra import track_spectrum

MASS_UNITS = ('kg', 'kg*m^2')
STIFFNESS_UNITS = ('N*m^2', 'N/m', 'N*m/rad')
DAMPER_UNITS = ('N*s/m', 'N*m*s/rad')


def _corner(mass_end: int, stiffness_end: int, damped: bool):
    """Return the reference vehicle with every mass and stiffness at one end of its range."""
    changes = {}
    for name, unit in UNITS.items():
        if unit in MASS_UNITS:
            changes[name] = VALUE_RANGES[unit][mass_end]
        elif unit in STIFFNESS_UNITS:
            changes[name] = VALUE_RANGES[unit][stiffness_end]
        elif unit in DAMPER_UNITS and name not in ('c_zc', 'c_zb'):
            changes[name] = VALUE_RANGES[unit][1] if damped else 0.0
    return dataclasses.replace(reference_params(), **changes)


@pytest.mark.parametrize('mass_end,stiffness_end,damped',
                         list(itertools.product((0, 1), (0, 1), (False, True))))
def test_model_is_finite_at_the_corners_of_the_ranges(mass_end, stiffness_end, damped):
    params = _corner(mass_end, stiffness_end, damped)
    f = np.geomspace(0.1, 100.0, 40)
    with warnings.catch_warnings():
        warnings.simplefilter('error')  # no overflow or invalid value on the way either
        modes = [mode.frequency_hz for mode in natural_modes(params)]
        response = acceleration_response(params, 50.0, f)
        psd = acceleration_psd(params, 50.0, f, track_spectrum('ore-good'))
        discrete = discretise(continuous_model(params), 1e-3)
    for values in (modes, response, psd, discrete.Ad, discrete.Bd):
        assert np.all(np.isfinite(values))
    assert min(modes) > 0


@pytest.mark.parametrize('value', [1e-300, 1e300])
@pytest.mark.parametrize('name', ['m_c', 'm_b', 'm_o', 'm_s', 'k_zb', 'EI', 'L'])
def test_hopeless_values_are_refused_naming_the_parameter(name, value):
    with pytest.raises(ParameterError, match=f"'{name}'.*outside"):
        dataclasses.replace(reference_params(), **{name: value})


@pytest.mark.parametrize('unit', sorted(VALUE_RANGES))
def test_just_outside_a_range_is_refused(unit):
    name = next(n for n, u in UNITS.items() if u == unit)
    low, high = VALUE_RANGES[unit]
    for value in (low / 2, high * 2):
        with pytest.raises(ParameterError, match=name):
            dataclasses.replace(reference_params(), **{name: value})


def test_a_file_with_a_tiny_mass_is_refused_at_load(tmp_path):
    # What the node loads too: it refuses at start, not at the first speed.
    text = (config_dir() / 'reference_vehicle.yaml').read_text()
    assert 'm_c:     {value: 34000.0' in text
    bad = tmp_path / 'tiny.yaml'
    bad.write_text(text.replace('m_c:     {value: 34000.0', 'm_c:     {value: 1.0e-300'))
    with pytest.raises(ParameterError, match=r"carbody\.m_c.*1e-300 kg is outside"):
        load_params(bad)
