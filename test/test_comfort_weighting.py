"""Weighting filters against the standards' tables, and digital against analog."""

import math

import numpy as np
import pytest
from scipy import signal

from ride_vibration.comfort import weighting_design, weighting_filter, weighting_response
from ride_vibration.comfort.digital import CausalFilter
from ride_vibration.errors import RideVibrationError

# ISO 2631-1:1997 Table 3, principal weightings, factors at the *nominal* one-third-octave
# centres (typed from the standard's table; the same values appear in ISO 8041 and in many
# public transcriptions). Wd(10 Hz): the widely copied 0.212 is a misprint; the formula and
# ISO 8041-1 give 0.2017, so 0.202 is used (see docs/comfort-notes.md).
NOMINAL_HZ = [0.5, 0.63, 0.8, 1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0, 10.0, 12.5,
              16.0, 20.0, 25.0, 31.5, 40.0, 50.0, 63.0, 80.0]
ISO2631_WK = [0.418, 0.459, 0.477, 0.482, 0.484, 0.494, 0.531, 0.631, 0.804, 0.967, 1.039,
              1.054, 1.036, 0.988, 0.902, 0.768, 0.636, 0.513, 0.405, 0.314, 0.246, 0.186,
              0.132]
ISO2631_WD = [0.853, 0.944, 0.992, 1.011, 1.008, 0.968, 0.890, 0.776, 0.642, 0.512, 0.409,
              0.323, 0.253, 0.202, 0.161, 0.125, 0.100, 0.0800, 0.0632, 0.0494, 0.0388,
              0.0295, 0.0211]

# ISO 8041-1 Table 1: |W| at the reference angular frequency 100 rad/s.
ISO8041_AT_100_RAD_S = {'wk': 0.7718, 'wb-iso': 0.8126, 'wc': 0.5145, 'wd': 0.1261}

NAMES = ('wb-en12299', 'wb-iso', 'wd', 'wk', 'wc')


@pytest.mark.parametrize('name, expected', sorted(ISO8041_AT_100_RAD_S.items()))
def test_analog_at_reference_frequency_matches_iso8041_table1(name, expected):
    value = abs(weighting_response(name, 100.0 / (2.0 * math.pi)))
    assert value == pytest.approx(expected, rel=1e-3)


@pytest.mark.parametrize('name, table', [('wk', ISO2631_WK), ('wd', ISO2631_WD)])
def test_analog_matches_iso2631_table3_at_nominal_centres(name, table):
    magnitude = np.abs(weighting_response(name, NOMINAL_HZ))
    np.testing.assert_allclose(magnitude, table, rtol=6e-3)


def test_wd_10hz_misprint_is_not_what_the_formula_gives():
    assert abs(weighting_response('wd', 10.0)) == pytest.approx(0.2017, abs=1e-4)
    assert abs(abs(weighting_response('wd', 10.0)) / 0.212 - 1.0) > 0.04


def test_wb_en12299_equals_its_bs6841_form_with_k_0_4():
    # EN 12299 / BS 6841 write Hs without (w5/w6)^2 and K = 0.4: written out here again.
    f = np.geomspace(0.1, 200.0, 50)
    s = 2j * np.pi * f
    w1, w2, w3, w4, w5, w6 = (2 * np.pi * x for x in (0.4, 100.0, 16.0, 16.0, 2.5, 4.0))
    q = 1 / math.sqrt(2)
    h = (0.4 * s ** 2 / (s ** 2 + w1 * s / q + w1 ** 2) * w2 ** 2 / (s ** 2 + w2 * s / q + w2 ** 2)
         * (1 + s / w3) / (1 + s / (0.63 * w4) + (s / w4) ** 2)
         * (1 + s / (0.8 * w5) + (s / w5) ** 2) / (1 + s / (0.8 * w6) + (s / w6) ** 2))
    # One rational function evaluated two ways: ~40 flops, no cancellation in |H|.
    np.testing.assert_allclose(weighting_response('wb-en12299', f), h, rtol=1e-12)


def test_unknown_weighting_is_a_user_error():
    with pytest.raises(RideVibrationError, match='unknown weighting'):
        weighting_response('wz', 1.0)


def _relative_magnitude_error(name, fs, f):
    design = weighting_design(name, fs)
    return np.abs(np.abs(design.response(f)) / np.abs(weighting_response(name, f)) - 1.0)


@pytest.mark.parametrize('name', NAMES)
def test_digital_1khz_within_half_percent_of_analog_0_5_to_80hz(name):
    f = np.geomspace(0.5, 80.0, 400)
    assert _relative_magnitude_error(name, 1000.0, f).max() < 5e-3


@pytest.mark.slow  # 6 s in a loaded 2-core run
@pytest.mark.parametrize('name', NAMES)
def test_digital_200hz_good_band(name):
    # Measured band at fs = 200 Hz (Nyquist 100 Hz): within 0.5 % over 0.5-80 Hz.
    f = np.geomspace(0.5, 80.0, 400)
    assert _relative_magnitude_error(name, 200.0, f).max() < 5e-3


def test_bilinear_without_prewarp_is_worse_at_200hz():
    # The pitfall the fixed-pole design avoids: plain bilinear reads low at 16 Hz, 200 Hz.
    name, fs = 'wb-en12299', 200.0
    design = weighting_design(name, fs)
    z_poles = signal.sos2zpk(design.sos)[1]
    s_poles = np.log(z_poles[np.abs(z_poles) > 1e-9]) * fs  # exactly mapped: the analog poles
    zb, pb, kb = signal.bilinear_zpk([0, 0], s_poles, 1.0, fs)
    f = np.array([1.0, 16.0, 40.0])
    analog = np.abs(weighting_response(name, f))
    bilinear = np.abs(signal.freqz_zpk(zb, pb, kb, worN=f, fs=fs)[1])
    bilinear *= analog[0] / bilinear[0]  # normalised at 1 Hz
    assert np.all(np.abs(bilinear[1:] / analog[1:] - 1.0) > 0.01)
    assert np.all(np.abs(np.abs(design.response(f)) / analog - 1.0) < 5e-3)


@pytest.mark.parametrize('name', NAMES)
def test_digital_rejects_dc_exactly(name):
    design = weighting_design(name, 1000.0)
    assert abs(design.response(np.array([0.0]))[0]) < 1e-12


@pytest.mark.slow  # 21 s in a loaded 2-core run
@pytest.mark.parametrize('fs', [200.0, 1000.0, 5000.0])
def test_digital_is_stable(fs):
    for name in NAMES:
        assert np.all(np.abs(signal.sos2zpk(weighting_design(name, fs).sos)[1]) < 1.0)


def test_streaming_filter_equals_one_call_bit_for_bit():
    rng = np.random.default_rng(3)
    x = rng.standard_normal(20000)
    whole = weighting_filter('wb-en12299', 200.0).process(x)
    stream = weighting_filter('wb-en12299', 200.0)
    cuts = np.sort(rng.integers(0, len(x), 300))
    pieces = [stream.process(part) for part in np.split(x, cuts)]
    assert np.array_equal(np.concatenate(pieces), whole)


@pytest.mark.slow  # 6 s in a loaded 2-core run
@pytest.mark.parametrize('fs, f_tone', [(1000.0, 1.0), (1000.0, 8.0), (200.0, 4.0),
                                        (200.0, 50.0)])
def test_weighted_rms_of_sinusoid_is_magnitude_times_a_over_root2(fs, f_tone):
    design = weighting_design('wb-en12299', fs)
    amplitude = 0.7
    t = np.arange(int(round(30.0 * fs))) / fs
    y = CausalFilter(design).process(amplitude * np.sin(2 * np.pi * f_tone * t))
    settled = y[t >= design.warmup_s(1e-3)]
    settled = settled[:len(settled) // int(fs / f_tone) * int(fs / f_tone)]  # whole periods
    expected = abs(weighting_response('wb-en12299', f_tone)) * amplitude / math.sqrt(2.0)
    assert math.sqrt(np.mean(settled ** 2)) == pytest.approx(expected, rel=5e-3)


@pytest.mark.parametrize('tolerance', [1e-2, 1e-3])
def test_warmup_is_when_the_start_up_transient_has_decayed(tolerance):
    # A step input: after warm-up the weighted output is below tolerance times its peak.
    fs = 1000.0
    design = weighting_design('wb-en12299', fs)
    y = CausalFilter(design).process(np.ones(int(10 * fs)))
    t = np.arange(len(y)) / fs
    assert np.abs(y[t >= design.warmup_s(tolerance)]).max() < tolerance * np.abs(y).max()


def test_sample_rate_too_low_is_a_user_error():
    with pytest.raises(RideVibrationError, match='sample rate'):
        weighting_design('wk', 10.0)
