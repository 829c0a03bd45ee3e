"""
A session on a surveyed line, offline: the spectrum of the stretch it ran over.

The stretch traversed (from the rear axle's first position to the leading axle's last, by
the recorded chainage of :mod:`ride_vibration.analysis.session_chainage`) has the Welch
estimate of :mod:`ride_vibration.track.spatial_psd`, so that eq 45 compares with the line's
own irregularity instead of an assumed class.
"""

from __future__ import annotations

import dataclasses

from ride_vibration.errors import RideVibrationError
from ride_vibration.track.spatial_psd import (SEGMENT_M, MeasuredSpectrum, TrackFit, band_note,
                                              fit_track, spatial_psd, survey_fit)
from ride_vibration.track.survey import Survey

#: A stretch shorter than this many Welch segments uses shorter segments (resolution falls).
MIN_SEGMENTS = 4


@dataclasses.dataclass(frozen=True)
class Stretch:
    """The part of a survey traversed, its fitted spectrum, and what it cannot predict."""

    start_m: float
    end_m: float
    fit: TrackFit
    spectrum: MeasuredSpectrum
    chainage_source: str

    def note(self, speed_mps: float | None) -> str | None:
        """Return the band-limit sentence at a speed (None for a full-band survey)."""
        return band_note(self.fit.band, speed_mps)

    def summary(self, speed_mps: float | None) -> dict:
        """Return the stretch, its fit and the band note for summary.json."""
        return {'start_m': self.start_m, 'end_m': self.end_m,
                'chainage_source': self.chainage_source, **self.fit.summary(),
                'band_note': self.note(speed_mps)}


def traversed_stretch(survey: Survey, lo_m: float, hi_m: float, chainage_source: str,
                      max_gap_m: float = 1.0) -> Stretch:
    """
    Return the spectrum of the survey between lo_m and hi_m (the axles' span), m.

    The band is the whole survey's (declared or detected over all of it, which a short
    stretch cannot resolve); the Welch segments shrink to give MIN_SEGMENTS on a short one.
    """
    x, z = survey.window(lo_m, hi_m)
    if x.size < 16 or x[-1] - x[0] < 64.0:
        raise RideVibrationError(f'the stretch traversed ({lo_m:.1f}-{hi_m:.1f} m) has too '
                                 f'little of the survey {survey.source} '
                                 f'({survey.start_m:g}-{survey.end_m:g} m) for a spectrum: is '
                                 'the recorded chainage on this line?')
    whole = survey_fit(survey, max_gap_m)
    band = (whole.band.shortest_m, whole.band.longest_m)
    segment = min(SEGMENT_M, (x[-1] - x[0]) / MIN_SEGMENTS)
    fit = fit_track(spatial_psd(x, z, max_gap_m, segment, source=survey.source), band)
    fit = dataclasses.replace(fit, band=whole.band)
    return Stretch(float(lo_m), float(hi_m), fit,
                   MeasuredSpectrum.from_fit(fit, f'{survey.source} {lo_m:.0f}-{hi_m:.0f} m'),
                   chainage_source)
