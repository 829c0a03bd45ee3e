"""Parts of the track estimate in closed or vectorized form equal their scipy definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from ride_vibration.model.track_inverse import BANDS, band_filter, band_gains
from ride_vibration.model.track_sections import NOISE_BAND, noise_density


@pytest.mark.parametrize('spacing_m', [0.25, 0.5, 1.0])
def test_band_gains_are_the_zero_phase_filters_power_gain(spacing_m):
    kappa = np.fft.rfftfreq(1 << 16, spacing_m)
    gains = band_gains(kappa, spacing_m)
    for band in BANDS:
        _, response = scipy.signal.sosfreqz(band_filter(band, spacing_m),
                                            worN=2.0 * math.pi * kappa * spacing_m)
        # sosfreqz itself rounds to about 1e-11 next to the narrow bands' poles.
        assert np.max(np.abs(gains[band] - np.abs(response) ** 4)) < 1e-9, band
        assert gains[band].max() == pytest.approx(1.0, abs=1e-6), band


@pytest.mark.parametrize('samples', [600_000, 5001, 777])
def test_noise_density_is_the_median_of_scipys_welch_estimate(samples):
    rng = np.random.default_rng(samples)
    accel = rng.normal(size=(samples, 3)) * [0.01, 0.02, 0.05] \
        + np.sin(np.arange(samples) / 50.0)[:, None]
    nper = min(1024, samples)
    f, psd = scipy.signal.welch(accel, fs=500.0, nperseg=nper, axis=0, detrend=False)
    band = (f >= NOISE_BAND[0] * 250.0) & (f <= NOISE_BAND[1] * 250.0)
    # The mean of up to a thousand segments, scaled before or after: rounding, << 1e-12.
    np.testing.assert_allclose(noise_density(accel, 500.0), np.median(psd[band], axis=0),
                               rtol=1e-12)
