"""The analysis Welch estimate against scipy.signal.welch, the reference implementation."""

import numpy as np
import pytest
import scipy.signal

from ride_vibration.analysis.psd import WINDOW, welch_psd


@pytest.mark.parametrize('n, fs', [(200_000, 200.0), (123_457, 1000.0), (4096, 50.0)])
def test_welch_equals_scipy(n, fs):
    rng = np.random.default_rng(n)
    a = rng.standard_normal((n, 3)) * [1.0, 0.2, 3.0] + [0.5, -1.0, 0.0]
    ours = welch_psd(a, fs)
    f, reference = scipy.signal.welch(a - a.mean(axis=0), fs=fs, window=WINDOW,
                                      nperseg=ours.nperseg, noverlap=ours.noverlap,
                                      detrend=False, scaling='density', axis=0)
    np.testing.assert_allclose(ours.f_hz, f, rtol=1e-12)  # k·fs/n both ways: a few eps
    np.testing.assert_allclose(ours.psd, reference.T, rtol=1e-9, atol=1e-15)
    # One-sided density: the integral is the variance of the mean-free record.
    variance = np.sum(ours.psd, axis=1) * ours.resolution_hz
    np.testing.assert_allclose(variance, a.var(axis=0), rtol=0.05)
