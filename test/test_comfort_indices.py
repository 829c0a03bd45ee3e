"""Cc_z, N_MV,z, Sperling Wz and classes against closed forms and a second computation."""

import math

import numpy as np
import pytest

from ride_vibration.comfort import (ComfortMonitor, comfort_report, en12299_class,
                                    sperling_class, weighting_filter, weighting_response)
from ride_vibration.errors import RideVibrationError

FS = 200.0


def _tones(duration_s, components, fs=FS):
    t = np.arange(int(round(duration_s * fs))) / fs
    return sum(amp * np.sin(2 * np.pi * f * t + 0.3) for amp, f in components)


@pytest.mark.parametrize('f_tone', [0.6, 1.0, 4.0, 10.0, 40.0])
def test_cc_z_of_sinusoid_after_warmup_is_magnitude_times_a_over_root2(f_tone):
    amplitude = 0.4
    report = comfort_report(_tones(40.0, [(amplitude, f_tone)]), FS)
    settled = report.cc_z[~report.cc_z_warmup]
    assert len(settled) >= 25
    expected = abs(weighting_response('wb-en12299', f_tone)) * amplitude / math.sqrt(2.0)
    np.testing.assert_allclose(settled, expected, rtol=5e-3)


def test_running_weighted_rms_of_a_long_tone():
    amplitude, f_tone = 0.4, 2.0
    report = comfort_report(_tones(200.0, [(amplitude, f_tone)]), FS)
    expected = abs(weighting_response('wb-en12299', f_tone)) * amplitude / math.sqrt(2.0)
    assert report.weighted_rms == pytest.approx(expected, rel=5e-3)


def test_cc_z_and_n_mv_z_equal_a_second_computation_on_random_vibration():
    rng = np.random.default_rng(7)
    a = rng.standard_normal(int(FS * 700))  # two 5-min blocks and 100 s over
    report = comfort_report(a, FS, step_s=1.0)
    y = weighting_filter('wb-en12299', FS).process(a)
    n5 = int(5 * FS)
    ends = np.arange(n5, len(a) + 1, int(FS))
    cc = np.array([math.sqrt(np.mean(y[e - n5:e] ** 2)) for e in ends])
    np.testing.assert_allclose(report.cc_z_t, ends / FS)
    # Running sums of 140 000 squares, differenced per window, against np.mean per window:
    # the running sum's rounding is ≤ N·eps ≈ 3e-11 of its total.
    np.testing.assert_allclose(report.cc_z, cc, rtol=1e-9)
    five_s = np.sqrt(np.mean(y[:len(y) // n5 * n5].reshape(-1, n5) ** 2, axis=1))
    blocks = [6 * np.percentile(five_s[i:i + 60], 95) for i in (0, 60)]
    np.testing.assert_allclose(report.n_mv_z, blocks, rtol=1e-9)  # the same sums
    assert report.n_mv_z_partial_windows == 20
    assert report.n_mv_z_partial == pytest.approx(6 * np.percentile(five_s[120:], 95), rel=1e-9)
    assert report.n_mv_z_warmup == (True, False)
    assert report.class_source == 'n_mv_z'
    assert report.en12299_class == en12299_class(blocks[-1])


def test_n_mv_z_of_a_stationary_record_is_six_times_cc_z():
    # Tones whose periods divide 5 s: every 5-s r.m.s. value is the same.
    a = _tones(610.0, [(0.3, 1.2), (0.2, 4.0), (0.1, 9.8)])
    report = comfort_report(a, FS)
    settled = report.cc_z[~report.cc_z_warmup]
    assert len(report.n_mv_z) == 2
    np.testing.assert_allclose(report.n_mv_z, 6 * np.median(settled), rtol=1e-2)


def test_partial_block_is_reported_as_partial():
    report = comfort_report(_tones(62.0, [(0.5, 2.0)]), FS)
    assert report.n_mv_z == ()
    assert report.n_mv_z_partial_windows == 12
    assert report.class_source == 'n_mv_z_partial'
    assert report.en12299_class == en12299_class(report.n_mv_z_partial)


def test_cc_z_step_is_configurable():
    report = comfort_report(_tones(20.0, [(0.5, 2.0)]), FS, step_s=0.5)
    np.testing.assert_allclose(np.diff(report.cc_z_t), 0.5)
    assert report.cc_z_t[0] == 5.0


def test_warmup_flags():
    monitor = ComfortMonitor(FS)
    a = _tones(30.0, [(0.5, 2.0)])
    report = comfort_report(a, FS)
    np.testing.assert_array_equal(report.cc_z_warmup,
                                  report.cc_z_t - 5.0 < monitor.warmup_s)
    assert 3.0 < monitor.warmup_s < 5.0
    monitor.update(a[:int(FS * (monitor.warmup_s + 4.9))])
    assert monitor.snapshot().warming_up
    monitor.update(a[int(FS * (monitor.warmup_s + 4.9)):])
    assert not monitor.snapshot().warming_up


def _sperling_tone(b_cm, f):
    # Sperling per component, typed from the definition (peak amplitude, cm/s^2).
    correction = 0.325 * f ** 2 if f < 5.9 else 400 / f ** 2 if f < 20 else 1.0
    return 0.896 * (b_cm ** 3 * correction / f) ** 0.1


@pytest.mark.parametrize('f_tone', [1.0, 2.0, 10.0, 25.0])
def test_sperling_per_component_of_pure_tone_equals_formula(f_tone):
    b = 0.3  # m/s^2 peak = 30 cm/s^2
    report = comfort_report(_tones(20.0, [(b, f_tone)]), FS, sperling_method='per-component')
    assert report.sperling_wz == pytest.approx(_sperling_tone(30.0, f_tone), rel=1e-9)


def test_sperling_per_component_of_two_tones_is_the_tenth_power_sum():
    report = comfort_report(_tones(20.0, [(0.3, 2.0), (0.5, 8.0)]), FS,
                            sperling_method='per-component')
    expected = (_sperling_tone(30.0, 2.0) ** 10 + _sperling_tone(50.0, 8.0) ** 10) ** 0.1
    assert report.sperling_wz == pytest.approx(expected, rel=1e-9)


def _b_filter(f):
    return 0.588 * math.sqrt((1.911 * f ** 2 + (0.25 * f ** 2) ** 2)
                             / ((1 - 0.277 * f ** 2) ** 2 + (1.563 * f - 0.0368 * f ** 3) ** 2))


@pytest.mark.parametrize('f_tone', [0.8, 2.0, 6.0, 15.0])
def test_sperling_spectral_of_pure_tone_equals_closed_form(f_tone):
    # (2 * integral B^2 G df)^0.15 with a tone of peak b: (B(f) * b)^0.3.
    report = comfort_report(_tones(300.0, [(0.3, f_tone)]), FS)
    assert report.sperling_method == 'spectral'
    assert report.sperling_wz == pytest.approx((_b_filter(f_tone) * 30.0) ** 0.3, rel=5e-3)


@pytest.mark.parametrize('f_tone', [0.5, 1.0, 3.0, 5.9, 12.0, 20.0])
def test_sperling_forms_agree_for_one_tone_within_the_b_fit(f_tone):
    assert (_b_filter(f_tone) * 30.0) ** 0.3 == pytest.approx(_sperling_tone(30.0, f_tone),
                                                              rel=0.055)


def test_sperling_per_component_is_nan_before_the_first_segment():
    monitor = ComfortMonitor(FS, sperling_method='per-component')
    monitor.update(np.zeros(int(4 * FS)))
    snap = monitor.snapshot()
    assert math.isnan(snap.sperling_wz) and snap.sperling_class is None


@pytest.mark.parametrize('n, label', [(0.0, 'very comfortable'), (0.999, 'very comfortable'),
                                      (1.0, 'comfortable'), (1.999, 'comfortable'),
                                      (2.0, 'medium'), (3.99, 'medium'), (4.0, 'uncomfortable'),
                                      (5.0, 'very uncomfortable'), (9.0, 'very uncomfortable')])
def test_en12299_scale_is_half_open(n, label):
    assert en12299_class(n) == label


def test_en12299_class_of_nothing_is_none():
    assert en12299_class(None) is None and en12299_class(float('nan')) is None


@pytest.mark.parametrize('wz, ceil, floor', [
    (0.8, 'very good', 'very good'), (1.0, 'very good', 'very good'),
    (2.4, 'satisfactory', 'good'), (3.0, 'satisfactory', 'satisfactory'),
    (4.2, 'not acceptable for running', 'acceptable for running'),
    (4.7, 'dangerous', 'not acceptable for running'), (6.0, 'dangerous', 'dangerous')])
def test_sperling_scale_rules(wz, ceil, floor):
    assert sperling_class(wz) == ceil
    assert sperling_class(wz, rule='floor') == floor


@pytest.mark.parametrize('kwargs, match', [
    ({'weighting': 'wd'}, 'Wb weighting'), ({'sperling_method': 'psd'}, 'Sperling method'),
    ({'sperling_rule': 'round'}, 'Sperling rule'), ({'step_s': 0.0}, 'step_s'),
    ({'warmup_tolerance': 2.0}, 'tolerance')])
def test_bad_options_are_user_errors(kwargs, match):
    with pytest.raises(RideVibrationError, match=match):
        ComfortMonitor(FS, **kwargs)


def test_short_or_non_finite_records_are_user_errors():
    with pytest.raises(RideVibrationError, match='shorter than one'):
        comfort_report(np.zeros(int(4.9 * FS)), FS)
    a = np.zeros(int(10 * FS))
    a[123] = np.nan
    with pytest.raises(RideVibrationError, match='sample 123'):
        comfort_report(a, FS)
    monitor = ComfortMonitor(FS)
    with pytest.raises(RideVibrationError, match='finite'):
        monitor.update(np.array([0.0, np.inf]))
    assert monitor.snapshot().duration_s == 0.0
