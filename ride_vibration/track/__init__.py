"""Track vertical irregularity: spectra (eqs 38-40), synthetic profiles, the axle buffer (eq 2)."""

from ride_vibration.track.profile import (
    DEFAULT_WAVELENGTH_BAND_M,
    AddResult,
    HarmonicLines,
    ProfileBuffer,
    axle_offsets,
    harmonic_lines,
    synthesize_profile,
)
from ride_vibration.track.spectra import TRACK_NAMES, TrackSpectrum, track_spectrum

__all__ = [
    'DEFAULT_WAVELENGTH_BAND_M', 'TRACK_NAMES', 'AddResult', 'HarmonicLines', 'ProfileBuffer',
    'TrackSpectrum', 'axle_offsets', 'harmonic_lines', 'synthesize_profile', 'track_spectrum',
]
