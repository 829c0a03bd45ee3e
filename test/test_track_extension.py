"""The synthetic track that does not end (issue 14): seamless, same spectrum, reproducible."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from ride_vibration.errors import RideVibrationError
from ride_vibration.track.extension import ExtendedProfile, FixedProfile, ProfileStream
from ride_vibration.track.profile import synthesize_profile
from ride_vibration.track.spectra import track_spectrum

SPACING = 0.25
LENGTH = 5000.0
FADE = 1000.0


def _extended(seed: int = 3) -> ExtendedProfile:
    return ExtendedProfile(track_spectrum('ore-good'), LENGTH, SPACING, seed,
                           start_m=-20.0, crossfade_m=FADE)


def test_the_first_realisation_is_the_bounded_profile_sample_for_sample():
    x, z = synthesize_profile(track_spectrum('ore-good'), LENGTH, SPACING, 3, start_m=-20.0)
    keep = round((LENGTH - FADE) / SPACING)
    assert np.array_equal(_extended().eta(0, keep), z[:keep])
    stream = ProfileStream(_extended())
    end = stream.index_after(x[keep - 1])
    assert end == keep
    assert np.array_equal(stream.samples(0, end)[0], x[:keep])


def test_far_beyond_one_realisation_the_spectrum_and_variance_hold():
    """80 km (16 realisations, 15 seams) against S(Ω) of eq 38-40 in decade bands."""
    spectrum = track_spectrum('ore-good')
    n = round(80_000 / SPACING)
    eta = _extended(5).eta(0, n)
    lo, hi = 2 * math.pi / 200.0, 2 * math.pi / 0.5  # the default synthesis band, rad/m
    assert np.var(eta) == pytest.approx(float(spectrum.variance(lo, hi)), rel=0.05)
    # Welch in space: per cycle/m; S(Ω) per rad/m is G(n)/(2π).
    freq, g = scipy.signal.welch(eta, fs=1.0 / SPACING, nperseg=8192)
    omega, s_meas = 2 * math.pi * freq, g / (2 * math.pi)
    for a, b in ((2 * math.pi / 100, 2 * math.pi / 10), (2 * math.pi / 10, 2 * math.pi / 1)):
        band = (omega >= a) & (omega < b)
        measured = np.trapezoid(s_meas[band], omega[band])
        expected = float(spectrum.variance(omega[band][0], omega[band][-1]))
        assert 10 * math.log10(measured / expected) == pytest.approx(0.0, abs=0.5)


def test_no_step_at_the_seams():
    """The sample-to-sample increments in the cross-fades are like those elsewhere."""
    ext = _extended(7)
    stride = round((LENGTH - FADE) / SPACING)
    eta = ext.eta(0, 6 * stride)
    d = np.abs(np.diff(eta))
    fades = np.zeros(d.size, bool)
    for j in range(1, 6):
        fades[j * stride - 2:j * stride + round(FADE / SPACING)] = True
    assert d[fades].max() < 1.5 * np.percentile(d[~fades], 99.99)
    assert np.std(d[fades]) == pytest.approx(np.std(d[~fades]), rel=0.1)


def test_reproducible_and_served_in_any_pieces_with_bounded_memory():
    a, b = _extended(11), ProfileStream(_extended(11))
    whole = a.eta(0, 200_000)
    got, i = [], 0
    for x in np.arange(1000.0, 50_000.0, 2345.6):
        end = b.index_after(x - 20.0)
        got.append(b.samples(i, end)[1])
        i = end
        b.discard_before(x - 200.0)
    got = np.concatenate(got)
    assert np.array_equal(got, whole[:got.size])
    assert b.samples(i - 10, i)[0].size == 10
    assert b._x.size < 3 * ProfileStream.BLOCK + round(2345.6 / SPACING)


def test_a_fixed_profile_ends_and_bad_crossfades_are_refused():
    stream = ProfileStream(FixedProfile(np.arange(10.0), np.zeros(10)))
    assert stream.bounded and stream.end_m == 9.0
    assert stream.index_after(100.0) == 10
    assert not ProfileStream(_extended()).bounded
    with pytest.raises(RideVibrationError, match='crossfade_m'):
        ExtendedProfile(track_spectrum('ore-good'), 1000.0, SPACING, 1, crossfade_m=600.0)
