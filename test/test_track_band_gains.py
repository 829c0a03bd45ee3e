"""The bands' power gains, in closed form, are those of the bands' Butterworth filters."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from ride_vibration.model.track_inverse import BANDS, band_filter, band_gains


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
