"""
The line of the track-estimation tests: an ORE-good level whose gain changes per km, and its truth.

The truth per band is the level band-passed as the EN 13848-1 bands are (order-4 Butterworth,
forward and backward) by scipy directly, not by the code under test.
"""

from __future__ import annotations

import pathlib

import numpy as np
import scipy.signal

from ride_vibration.track.profile import synthesize_profile
from ride_vibration.track.spectra import track_spectrum

LINE_M = 4000.0
SPACING = 0.25
#: D1, D2 and D3 (EN 13848-1), m.
BANDS = {'d1': (3.0, 25.0), 'd2': (25.0, 70.0), 'd3': (70.0, 150.0)}


def km_gain(x: np.ndarray) -> np.ndarray:
    """Return the level's gain along the line: 1, 2, 0.6, 1.5 at km 0.5, 1.5, 2.5, 3.5."""
    return np.interp(x, 500.0 + 1000.0 * np.arange(4), [1.0, 2.0, 0.6, 1.5])


def write_line(folder: pathlib.Path) -> tuple[np.ndarray, np.ndarray, pathlib.Path, dict]:
    """Write the line's survey to ``folder``; return chainage, η (m), the file, the truth."""
    x, z = synthesize_profile(track_spectrum('ore-good'), LINE_M, SPACING, 3, start_m=0.0)
    z = z * km_gain(x)
    path = folder / 'line.csv'
    np.savetxt(path, np.column_stack([x, 1e3 * z]), delimiter=',', header='chainage_m,eta_mm',
               comments='', fmt='%.10g')
    truth = {b: scipy.signal.sosfiltfilt(scipy.signal.butter(
        4, [1 / hi, 1 / lo], btype='bandpass', fs=1 / SPACING, output='sos'), z)
        for b, (lo, hi) in BANDS.items()}
    return x, z, path, truth
