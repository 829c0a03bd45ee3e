"""Synthetic profiles against ∫S dΩ, Welch and a direct sum; eq 2 offsets; the profile buffer."""

import math
import time

import numpy as np
import pytest
import scipy.fft
from scipy.integrate import quad
from scipy.signal import welch

from ride_vibration.errors import RideVibrationError
from ride_vibration.track import (
    DEFAULT_WAVELENGTH_BAND_M, ProfileBuffer, axle_offsets, harmonic_lines, synthesize_profile,
    track_spectrum)

ORE = track_spectrum('ore-good')


def band_integral(spectrum, lo, hi):
    """∫S dΩ by quadrature on a log split (independent of the closed form)."""
    edges = np.geomspace(lo, hi, 17)
    return sum(quad(spectrum.S, a, b, epsabs=0.0, epsrel=1e-12, limit=200)[0]
               for a, b in zip(edges[:-1], edges[1:]))


# ---------------------------------------------------------------- synthesis


def test_fft_equals_direct_sum_of_the_lines():
    args = (ORE, 60.0, 0.25, 7, (1.0, 40.0))
    x, eta = synthesize_profile(*args, start_m=123.0)
    lines = harmonic_lines(*args)
    direct = (lines.amplitude[:, None]
              * np.cos(np.outer(lines.wavenumber, x - 123.0) + lines.phase[:, None])).sum(0)
    np.testing.assert_allclose(eta, direct, rtol=0, atol=1e-12 * np.abs(direct).max())
    np.testing.assert_allclose(x, 123.0 + 0.25 * np.arange(241), rtol=0, atol=1e-12)


def test_lines_stay_in_band_and_carry_the_band_variance():
    lo, hi = 2 * math.pi / 80.0, 2 * math.pi / 2.0
    for spectrum in (ORE, track_spectrum('fra-2')):
        lines = harmonic_lines(spectrum, 1000.0, 0.5, 3, wavenumber_band=(lo, hi))
        d_omega = 2 * math.pi / (lines.n_grid * 0.5)
        assert lines.wavenumber.min() >= lo - d_omega / 2
        assert lines.wavenumber.max() <= hi + d_omega / 2
        assert lines.variance == pytest.approx(band_integral(spectrum, lo, hi), rel=1e-10)


def test_interior_amplitudes_are_sqrt_2_S_dOmega():
    lines = harmonic_lines(ORE, 5000.0, 0.1, 1)
    d_omega = 2 * math.pi / (lines.n_grid * 0.1)
    inner = slice(1, -1)
    expected = np.sqrt(2 * ORE.S(lines.wavenumber[inner]) * d_omega)
    np.testing.assert_allclose(lines.amplitude[inner], expected, rtol=1e-3)


@pytest.mark.parametrize('name', ['ore-good', 'ore-poor', 'fra-1', 'fra-5'])
def test_variance_over_a_whole_period_is_exactly_the_band_integral(name):
    """When the profile is one period of the FFT grid, Parseval makes var(η) exact."""
    spacing = 0.05
    n = 200475  # an odd 3·5²·7·... length: the grid is the profile itself
    assert scipy.fft.next_fast_len(n) == n and n % 2 == 1
    spectrum = track_spectrum(name)
    _, eta = synthesize_profile(spectrum, (n - 1) * spacing, spacing, seed=11)
    lam_min, lam_max = DEFAULT_WAVELENGTH_BAND_M
    expected = band_integral(spectrum, 2 * math.pi / lam_max, 2 * math.pi / lam_min)
    assert abs(eta.mean()) < 1e-12 * eta.std()
    assert np.mean(eta ** 2) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_variance_of_a_general_length_profile(seed):
    """Not a whole period: cross terms average out to within 2 % over 50 longest waves."""
    spectrum = track_spectrum('fra-4')
    _, eta = synthesize_profile(spectrum, 10_000.0, 0.05, seed, wavelength_band_m=(1.0, 200.0))
    expected = band_integral(spectrum, 2 * math.pi / 200.0, 2 * math.pi / 1.0)
    assert np.var(eta) == pytest.approx(expected, rel=0.02)


@pytest.mark.parametrize('name', ['ore-good', 'fra-5'])
def test_welch_psd_matches_S(name):
    spectrum = track_spectrum(name)
    spacing = 0.1
    x, eta = synthesize_profile(spectrum, 20_000.0, spacing, seed=5,
                                wavelength_band_m=(0.5, 200.0))
    n_cyc, p_cyc = welch(eta, fs=1 / spacing, nperseg=4096)  # m²/(cycle/m), one-sided
    omega, s_est = 2 * math.pi * n_cyc, p_cyc / (2 * math.pi)  # → m²/(rad/m)
    # In band: within 5 % on each of eight log-spaced groups of bins (each group averages
    # many bins of ~100 Welch segments, so the scatter is a few %).
    edges = np.geomspace(0.2, 10.0, 9)
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (omega >= a) & (omega < b)
        ratio = s_est[sel].mean() / spectrum.S(omega[sel]).mean()
        assert ratio == pytest.approx(1.0, abs=0.05), (a, b, ratio)
    # Out of band (wavelengths below 0.5 m) there is next to nothing.
    above = (omega > 16.0) & (omega < 30.0)
    assert s_est[above].max() < 1e-3 * spectrum.S(omega[above]).min()


def test_seeded_and_reproducible():
    a = synthesize_profile(ORE, 500.0, 0.1, 42)
    b = synthesize_profile(ORE, 500.0, 0.1, 42)
    c = synthesize_profile(ORE, 500.0, 0.1, 43)
    np.testing.assert_array_equal(a[1], b[1])
    assert np.abs(a[1] - c[1]).max() > 0.1 * a[1].std()
    shifted = synthesize_profile(ORE, 500.0, 0.1, 42, start_m=-250.0)
    np.testing.assert_array_equal(shifted[1], a[1])
    np.testing.assert_allclose(shifted[0], a[0] - 250.0, atol=1e-9)


def test_ten_km_at_5_cm_is_fast():
    start = time.perf_counter()
    x, eta = synthesize_profile(ORE, 10_000.0, 0.05, 0)
    assert time.perf_counter() - start < 1.0
    assert x.size == eta.size == 200_001 and x[-1] == pytest.approx(10_000.0)


def test_both_band_forms_agree():
    a = synthesize_profile(ORE, 300.0, 0.1, 9, wavelength_band_m=(1.0, 100.0))
    b = synthesize_profile(ORE, 300.0, 0.1, 9,
                           wavenumber_band=(2 * math.pi / 100.0, 2 * math.pi / 1.0))
    np.testing.assert_allclose(a[1], b[1], rtol=0, atol=1e-15)


@pytest.mark.parametrize('kwargs, match', [
    (dict(length_m=0.0), 'length_m'),
    (dict(length_m=math.nan), 'length_m'),
    (dict(spacing_m=-0.1), 'spacing_m'),
    (dict(spacing_m=math.inf), 'spacing_m'),
    (dict(spacing_m=0.3), 'Nyquist'),  # default shortest wavelength 0.5 m needs <= 0.25 m
    (dict(wavelength_band_m=(0.5, 2000.0)), 'longer than'),
    (dict(wavelength_band_m=(10.0, 5.0)), '0 < min < max'),
    (dict(wavelength_band_m=(0.0, 5.0)), '0 < min < max'),
    (dict(wavenumber_band=(0.0, 1.0)), '0 < min < max'),
    (dict(wavenumber_band=(0.1, 1.0), wavelength_band_m=(1.0, 10.0)), 'not both'),
    (dict(wavelength_band_m=5.0), 'pair'),
    (dict(seed=-1), 'seed'),
    (dict(seed=1.5), 'seed'),
    (dict(seed=None), 'seed'),
    (dict(spectrum='ore-good'), 'TrackSpectrum'),
    (dict(length_m=1e7, spacing_m=0.01), 'samples'),
    (dict(start_m=math.inf), 'start_m'),
])
def test_bad_synthesis_arguments(kwargs, match):
    args = dict(spectrum=ORE, length_m=1000.0, spacing_m=0.1, seed=0)
    args.update(kwargs)
    with pytest.raises(RideVibrationError, match=match):
        synthesize_profile(**args)


def test_band_at_nyquist_and_whole_length_is_allowed():
    x, eta = synthesize_profile(ORE, 100.0, 0.25, 0, wavelength_band_m=(0.5, 100.0))
    assert x.size == 401 and np.all(np.isfinite(eta))


# ---------------------------------------------------------------- eq 2


def test_axle_offsets_eq2():
    np.testing.assert_allclose(axle_offsets(9.5, 1.28), [10.78, 8.22, -8.22, -10.78],
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize('a_c, a_b', [(0.0, 1.0), (9.5, -1.0), (1.0, 1.0), (math.nan, 1.0)])
def test_axle_offsets_rejects_bad_geometry(a_c, a_b):
    with pytest.raises(RideVibrationError):
        axle_offsets(a_c, a_b)


# ---------------------------------------------------------------- buffer


def linear_buffer(x0=0.0, x1=100.0, spacing=0.25, **kwargs):
    buf = ProfileBuffer(**kwargs)
    x = np.arange(x0, x1 + spacing / 2, spacing)
    buf.add(x, 0.002 * x - 0.05)
    return buf


def test_interpolation_is_exact_on_a_linear_profile():
    buf = linear_buffer()
    q = np.random.default_rng(0).uniform(0.0, 100.0, size=(7, 3))
    eta, covered = buf.sample(q)
    assert eta.shape == covered.shape == (7, 3) and covered.all()
    np.testing.assert_allclose(eta, 0.002 * q - 0.05, rtol=0, atol=1e-15)


def test_axle_inputs_follow_eq2():
    buf = linear_buffer()
    offsets = axle_offsets(9.5, 1.28)
    s = np.array([20.0, 50.3, 77.7])
    eta, covered = buf.axle_inputs(s, offsets)
    assert eta.shape == (3, 4) and covered.all()
    np.testing.assert_allclose(eta, 0.002 * (s[:, None] + offsets) - 0.05, atol=1e-15)
    one, ok = buf.axle_inputs(50.3, offsets)
    assert one.shape == (4,) and ok.all()
    np.testing.assert_allclose(one, eta[1], atol=0)
    # The leading axle runs off the end first: only axle 1 uncovered at s = 90 m.
    _, ok = buf.axle_inputs(90.0, offsets)
    assert ok.tolist() == [False, True, True, True]
    with pytest.raises(RideVibrationError, match='offsets'):
        buf.axle_inputs(50.0, offsets[:3])


def test_outside_coverage_is_zero_and_flagged():
    buf = linear_buffer(10.0, 20.0)
    assert buf.coverage() == (10.0, 20.0)
    eta, covered = buf.sample([9.99, 10.0, 20.0, 20.01, math.nan, math.inf])
    assert covered.tolist() == [False, True, True, False, False, False]
    assert eta[0] == eta[3] == eta[4] == eta[5] == 0.0
    assert eta[1] == pytest.approx(0.002 * 10 - 0.05) and eta[2] == pytest.approx(-0.01)


def test_gap_wider_than_max_gap_is_flagged():
    buf = ProfileBuffer(max_gap_m=1.0)
    buf.add([0.0, 0.5, 1.5, 4.0, 4.5], [1.0, 2.0, 3.0, 4.0, 5.0])
    eta, covered = buf.sample([0.25, 1.0, 1.5, 2.0, 3.9, 4.0, 4.25])
    # 0.5 -> 1.5 is exactly max_gap (interpolated); 1.5 -> 4.0 is wider (flagged).
    assert covered.tolist() == [True, True, True, False, False, True, True]
    np.testing.assert_allclose(eta, [1.5, 2.5, 3.0, 0.0, 0.0, 4.0, 4.5])
    assert buf.coverage() == (0.0, 4.5)  # the outer span; the gap shows in ahead_of
    assert buf.ahead_of(0.25) == pytest.approx(1.25)
    assert buf.ahead_of(1.5) == 0.0
    assert buf.ahead_of(2.0) == 0.0
    assert buf.ahead_of(4.1) == pytest.approx(0.4)
    assert buf.ahead_of(-1.0) == 0.0


def test_empty_buffer():
    buf = ProfileBuffer()
    assert len(buf) == 0 and buf.coverage() is None and buf.ahead_of(0.0) == 0.0
    eta, covered = buf.axle_inputs([0.0, 1.0], axle_offsets(9.5, 1.28))
    assert eta.shape == (2, 4) and not covered.any() and not eta.any()


def test_non_finite_and_duplicates_counted_not_raised():
    buf = ProfileBuffer()
    result = buf.add([0.0, 1.0, math.nan, 2.0, 1.0, 3.0, math.inf, 4.0],
                     [0.0, 1.0, 5.0, math.nan, 7.0, 3.0, 1.0, 4.0])
    assert (result.received, result.accepted, result.non_finite, result.duplicate,
            result.replaced, result.behind, result.dropped) == (8, 4, 3, 1, 0, 0, 0)
    assert result.rejected == 4 and result.received == result.accepted + result.rejected
    # Within a block the later of two samples at one chainage wins.
    assert buf.sample(1.0)[0] == 7.0 and len(buf) == 4


def test_resent_overlap_replaces_and_blocks_may_come_out_of_order():
    buf = ProfileBuffer(max_gap_m=1.0)
    x = np.arange(0.0, 50.0, 0.5)
    later, earlier = x >= 25.0, x < 25.0
    assert buf.add(x[later], np.ones(later.sum())).accepted == later.sum()
    assert buf.add(x[earlier], np.zeros(earlier.sum())).accepted == earlier.sum()
    assert buf.coverage() == (0.0, 49.5) and buf.ahead_of(0.0) == pytest.approx(49.5)
    # A corrected re-send of 20-30 m (its chainages off by less than 1 µm) replaces values.
    result = buf.add(x[40:60] + 3e-7, np.full(20, 2.0))
    assert (result.accepted, result.replaced, result.duplicate) == (20, 20, 0)
    assert len(buf) == x.size
    eta, _ = buf.sample([19.0, 20.0, 25.0, 29.5, 30.0])
    np.testing.assert_allclose(eta, [0.0, 2.0, 2.0, 2.0, 1.0], atol=1e-5)


def test_discard_before_bounds_memory_and_keeps_what_is_ahead():
    buf = linear_buffer(0.0, 100.0, 0.25)
    before = buf.sample(np.linspace(40.1, 100.0, 50))
    removed = buf.discard_before(40.1)
    assert removed == 160 and buf.coverage() == (40.0, 100.0)
    after = buf.sample(np.linspace(40.1, 100.0, 50))
    np.testing.assert_array_equal(after[0], before[0])
    assert after[1].all()
    result = buf.add([10.0, 40.0, 120.0], [1.0, 1.0, 1.0])
    assert (result.behind, result.accepted) == (2, 1)
    with pytest.raises(RideVibrationError):
        buf.discard_before(math.nan)
    buf.clear()
    assert buf.coverage() is None and buf.add([10.0], [0.0]).accepted == 1


def test_max_length_drops_the_rear():
    buf = ProfileBuffer(max_length_m=10.0)
    buf.add(np.arange(0.0, 10.01, 0.5), np.zeros(21))
    result = buf.add(np.arange(10.5, 15.01, 0.5), np.zeros(10))
    assert result.dropped == 10 and buf.coverage() == (5.0, 15.0)


def test_bad_buffer_configuration_and_caller_errors():
    for kwargs in (dict(max_gap_m=0.0), dict(max_gap_m=math.nan), dict(max_length_m=-1.0)):
        with pytest.raises(RideVibrationError):
            ProfileBuffer(**kwargs)
    with pytest.raises(RideVibrationError, match='one length'):
        ProfileBuffer().add([0.0, 1.0], [0.0])


def test_buffer_is_fast_enough_for_a_1khz_node():
    """The node's pattern: 2000-sample look-ahead blocks, axle inputs for 50 steps at a time."""
    buf = ProfileBuffer(max_gap_m=1.0)
    x0, eta = synthesize_profile(ORE, 5_000.0, 0.25, 0)
    offsets = axle_offsets(9.5, 1.28)
    start = time.perf_counter()
    for i in range(0, x0.size - 2000, 2000):
        buf.add(x0[i:i + 2000], eta[i:i + 2000])
    add_time = (time.perf_counter() - start) / (x0.size // 2000)
    s = np.linspace(1000.0, 1000.0 + 50 * 0.08, 50)
    start = time.perf_counter()
    for _ in range(200):
        buf.axle_inputs(s, offsets)
    sample_time = (time.perf_counter() - start) / 200
    assert add_time < 5e-3 and sample_time < 1e-3
