"""Track spectra against the paper's eqs 38-40, comfort-notes' FRA classes and quadrature."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from ride_vibration.errors import RideVibrationError
from ride_vibration.track import TRACK_NAMES, TrackSpectrum, track_spectrum

# The published constants, typed in from the sources (not read from the code under test).
PAPER_ORE = {'ore-good': 4.032e-7, 'ore-poor': 1.080e-6}  # eq 38, A in rad·m
PAPER_OMEGA_C, PAPER_OMEGA_R = 0.8246, 0.0206
FRA_A_V_CM2 = [1.2107, 1.0181, 0.6816, 0.5376, 0.2095, 0.0339]  # comfort-notes, classes 1-6
FRA_OMEGA_C = 0.8245

OMEGA = np.array([0.0, 1e-3, 0.0206, 0.1, 0.8246, 3.0, 12.0, 100.0])
BANDS = [(0.01, 0.1), (2 * math.pi / 200, 2 * math.pi / 0.5), (1.0, 30.0), (5.0, 60.0)]


def eq38(Omega, A):
    return A * PAPER_OMEGA_C ** 2 / ((Omega ** 2 + PAPER_OMEGA_R ** 2)
                                     * (Omega ** 2 + PAPER_OMEGA_C ** 2))


def fra_m2(Omega, A_v_cm2):
    with np.errstate(divide='ignore'):
        s_cm2 = 0.25 * A_v_cm2 * FRA_OMEGA_C ** 2 / (Omega ** 2 * (Omega ** 2 + FRA_OMEGA_C ** 2))
    return s_cm2 * 1e-4


def integrate(func, lo, hi):
    """Quadrature over a log-spaced split of the band, tight enough to test 1e-9 agreement."""
    edges = np.geomspace(lo, hi, 9)
    return sum(quad(func, a, b, epsabs=0.0, epsrel=1e-12, limit=200)[0]
               for a, b in zip(edges[:-1], edges[1:]))


def test_names_in_order():
    assert TRACK_NAMES == ('ore-good', 'ore-poor', 'fra-1', 'fra-2', 'fra-3', 'fra-4',
                           'fra-5', 'fra-6')
    for name in TRACK_NAMES:
        spectrum = track_spectrum(name)
        assert isinstance(spectrum, TrackSpectrum) and spectrum.name == name
        assert spectrum.description


def test_unknown_name_lists_choices():
    with pytest.raises(RideVibrationError) as info:
        track_spectrum('ore-medium')
    assert 'ore-medium' in str(info.value)
    for name in TRACK_NAMES:
        assert name in str(info.value)


@pytest.mark.parametrize('name', list(PAPER_ORE))
def test_ore_is_eq38(name):
    # Here and below: closed forms against closed forms, a few flops each (1e-12 ≈ 5000 eps).
    spectrum = track_spectrum(name)
    np.testing.assert_allclose(spectrum.S(OMEGA), eq38(OMEGA, PAPER_ORE[name]), rtol=1e-12)
    # S(0) = A/Ω_r² is finite for the ORE form.
    assert spectrum.S(0.0) == pytest.approx(PAPER_ORE[name] / PAPER_OMEGA_R ** 2, rel=1e-12)


@pytest.mark.parametrize('track_class', range(1, 7))
def test_fra_is_comfort_notes_in_m2(track_class):
    spectrum = track_spectrum(f'fra-{track_class}')
    expected = fra_m2(OMEGA, FRA_A_V_CM2[track_class - 1])
    np.testing.assert_allclose(spectrum.S(OMEGA[1:]), expected[1:], rtol=1e-12)
    assert spectrum.S(0.0) == math.inf  # diverges as 1/Ω²: documented, not hidden
    assert spectrum.variance(0.0, 1.0) == math.inf


def test_fra_classes_get_smoother():
    s = [track_spectrum(f'fra-{k}').S(0.3) for k in range(1, 7)]
    assert all(a > b for a, b in zip(s, s[1:]))
    assert track_spectrum('ore-poor').S(0.3) > track_spectrum('ore-good').S(0.3)


def test_scalar_in_scalar_out_and_shape_kept():
    spectrum = track_spectrum('ore-good')
    assert np.ndim(spectrum.S(0.5)) == 0
    assert spectrum.S(np.ones((3, 2))).shape == (3, 2)
    assert spectrum.G_f(np.ones(5), 30.0).shape == (5,)


@pytest.mark.parametrize('name', TRACK_NAMES)
@pytest.mark.parametrize('band', BANDS)
def test_closed_form_variance_equals_quadrature(name, band):
    spectrum = track_spectrum(name)
    expected = integrate(spectrum.S, *band)
    assert spectrum.variance(*band) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize('name', ['ore-good', 'ore-poor'])
def test_ore_total_variance_closed_form(name):
    # ∫₀^∞ A c²/((Ω²+r²)(Ω²+c²)) dΩ = π A c / (2 r (r + c)), an independent closed form.
    A, c, r = PAPER_ORE[name], PAPER_OMEGA_C, PAPER_OMEGA_R
    total = math.pi * A * c / (2 * r * (r + c))
    spectrum = track_spectrum(name)
    assert spectrum.variance(0.0, math.inf) == pytest.approx(total, rel=1e-12)
    # and a band with an infinite top.
    tail = quad(spectrum.S, 0.3, math.inf, epsabs=0.0, epsrel=1e-12)[0]
    assert spectrum.variance(0.3, math.inf) == pytest.approx(tail, rel=1e-9)


def test_variance_broadcasts():
    spectrum = track_spectrum('fra-4')
    lo = np.array([0.1, 0.2, 0.4])
    out = spectrum.variance(lo, 2 * lo)
    assert out.shape == (3,)
    for value, a in zip(out, lo):
        assert value == pytest.approx(spectrum.variance(a, 2 * a), rel=1e-14)


@pytest.mark.parametrize('V', [50 / 3.6, 100 / 3.6, 200 / 3.6, 300 / 3.6])
def test_eq40_and_mapping_at_speed(V):
    A = PAPER_ORE['ore-good']
    spectrum = track_spectrum('ore-good')
    omega = np.array([0.0, 1.0, 2 * math.pi * 1.17, 60.0, 2 * math.pi * 30.0])
    eq40 = A * PAPER_OMEGA_C ** 2 * V ** 3 / (
        (omega ** 2 + (V * PAPER_OMEGA_C) ** 2) * (omega ** 2 + (V * PAPER_OMEGA_R) ** 2))
    np.testing.assert_allclose(spectrum.G_omega(omega, V), eq40, rtol=1e-12)
    f = omega / (2 * math.pi)
    np.testing.assert_allclose(spectrum.G_f(f, V), 2 * math.pi * eq40, rtol=1e-12)


@pytest.mark.parametrize('name', ['ore-good', 'fra-3'])
@pytest.mark.parametrize('V', [50 / 3.6, 160 / 3.6, 300 / 3.6])
def test_temporal_psds_integrate_to_the_spatial_variance(name, V):
    """∫G_f df over 0.5-30 Hz = ∫G dω over the same band = ∫S dΩ over [2π·0.5/V, 2π·30/V]."""
    spectrum = track_spectrum(name)
    f_lo, f_hi = 0.5, 30.0
    spatial = spectrum.variance(2 * math.pi * f_lo / V, 2 * math.pi * f_hi / V)
    per_hz = integrate(lambda f: spectrum.G_f(f, V), f_lo, f_hi)
    per_rad_s = integrate(lambda w: spectrum.G_omega(w, V), 2 * math.pi * f_lo,
                          2 * math.pi * f_hi)
    assert per_hz == pytest.approx(spatial, rel=1e-9)
    assert per_rad_s == pytest.approx(spatial, rel=1e-9)
    assert spectrum.variance_f(f_lo, f_hi, V) == pytest.approx(per_hz, rel=1e-9)


@pytest.mark.parametrize('bad', [-1.0, math.nan, [0.1, -0.2]])
def test_negative_or_nan_wavenumber_rejected(bad):
    with pytest.raises(RideVibrationError, match='one-sided'):
        track_spectrum('ore-good').S(bad)


@pytest.mark.parametrize('V', [0.0, -10.0, math.inf, math.nan])
def test_bad_speed_rejected(V):
    spectrum = track_spectrum('ore-good')
    with pytest.raises(RideVibrationError, match='speed'):
        spectrum.G_omega(1.0, V)
    with pytest.raises(RideVibrationError, match='speed'):
        spectrum.G_f(1.0, V)


@pytest.mark.parametrize('band', [(0.2, 0.1), (0.1, 0.1), (-0.1, 1.0), (math.nan, 1.0)])
def test_bad_band_rejected(band):
    with pytest.raises(RideVibrationError, match='band'):
        track_spectrum('ore-good').variance(*band)


@pytest.mark.parametrize('kwargs', [dict(A=0.0), dict(A=-1.0), dict(Omega_c=math.inf),
                                    dict(Omega_r=-0.1), dict(Omega_r=1.0)])
def test_bad_spectrum_parameters_rejected(kwargs):
    fields = dict(name='x', description='', A=1e-7, Omega_c=0.8, Omega_r=0.02, source='')
    fields.update(kwargs)
    with pytest.raises(RideVibrationError):
        TrackSpectrum(**fields)
