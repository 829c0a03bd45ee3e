"""
A session on a surveyed line, offline: where the train was, and the spectrum it ran over.

The recorded ``chainage`` (the node's estimate of the carbody centre, model-time stamps) says
where each sample was; without it (an older bag, or rosbag2 without that topic) the chainage
is dead-reckoned from origin 0 (the node's default), which the summaries say. The spectrum of
the stretch traversed (from the rear axle's first position to the leading axle's last) is the
Welch estimate of :mod:`ride_vibration.track.spatial_psd`, so that eq 45 compares with the
line's own irregularity instead of an assumed class.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ride_vibration import topics as tp
from ride_vibration.bag import BagReader
from ride_vibration.errors import RideVibrationError
from ride_vibration.track.chainage import FixPolicy
from ride_vibration.track.spatial_psd import (SEGMENT_M, MeasuredSpectrum, TrackFit, band_note,
                                              fit_track, spatial_psd, survey_fit)
from ride_vibration.track.survey import Survey

#: A stretch shorter than this many Welch segments uses shorter segments (resolution falls).
MIN_SEGMENTS = 4


def read_chainage(reader: BagReader) -> tuple[np.ndarray, np.ndarray] | None:
    """Return the recorded chainage (header stamps ns, point.x m) by stamp, or None if absent."""
    names = {name: info.msgtype for name, info in reader.topics.items()}
    name = tp.find_topic(names, tp.CHAINAGE)
    if name is None or names[name] != tp.POINT_TYPE:
        return None
    cols = reader.read_arrays(name, ['header.stamp', 'point.x'])
    stamps, x = cols['header.stamp'], cols['point.x']
    good = np.isfinite(x)
    stamps, x = stamps[good], x[good]
    if stamps.size == 0:
        return None
    order = np.argsort(stamps, kind='stable')
    stamps, x = stamps[order], x[order]
    keep = np.r_[True, np.diff(stamps) > 0]
    return stamps[keep], x[keep]


#: A recorded chainage step that departs from the dead-reckoned one by more than
#: REANCHOR_FRACTION of the distance run plus REANCHOR_MIN_M is a re-anchor: the node jumped
#: to a fix and restarted its model from rest. Its own corrections stay far inside this:
#: slewing moves at most ``slew_fraction`` of the distance run and the odometer scale stays
#: within ``scale_limits`` (track/chainage.py), twice that is the margin; a re-anchor moves
#: more than ``fix_slew_max`` (20 m by default). A node run with ``fix_slew_max`` under
#: REANCHOR_MIN_M, or a recording that lost its chainage for long, hides its smaller jumps.
REANCHOR_FRACTION = 2.0 * (FixPolicy().slew_fraction
                           + max(abs(1.0 - limit) for limit in FixPolicy().scale_limits))
REANCHOR_MIN_M = 1.0


@dataclasses.dataclass(frozen=True)
class StepChainage:
    """The carbody-centre chainage of each step (m) and the steps where the node re-anchored."""

    chainage_m: np.ndarray
    #: Indices of the first step after each re-anchor (the node's model restarted there).
    restarts: np.ndarray


def chainage_at(steps_ns: np.ndarray, dead_reckoned: np.ndarray,
                recorded: tuple[np.ndarray, np.ndarray]) -> StepChainage:
    """
    Return the chainage of each step from the recorded one, and where it was re-anchored.

    Linear between recorded samples, except across a re-anchor (a jump, see
    REANCHOR_FRACTION), which the node applies from the step after the last sample before it
    (the node publishes that sample when it re-anchors): from there to the next sample the
    chainage is dead-reckoned back from that next sample, and the model restarts there.
    Outside the recorded span, the dead-reckoned chainage (same steps) is shifted to join it:
    fixes and slews the node applied are reproduced, the ends continue at the held speed.
    Times are taken relative to the first step, so that float64 keeps them to the ns.
    """
    steps_ns = np.asarray(steps_ns, dtype=np.int64)
    if steps_ns.size == 0:
        return StepChainage(np.zeros(0), np.zeros(0, dtype=np.int64))
    t_ns, x = recorded
    origin = int(steps_ns[0])
    ts = (steps_ns - origin).astype(float)
    t = (np.asarray(t_ns, dtype=np.int64) - origin).astype(float)
    s = np.interp(ts, t, x)
    run_at_t = np.interp(t, ts, dead_reckoned)
    run = np.diff(run_at_t)
    jumps = np.flatnonzero(np.abs(np.diff(x) - run) > REANCHOR_FRACTION * np.abs(run)
                           + REANCHOR_MIN_M)
    restarts = []
    for i in jumps.tolist():
        lo, hi = np.searchsorted(ts, [t[i], t[i + 1]], 'right')
        if lo < hi:
            s[lo:hi] = x[i + 1] - (run_at_t[i + 1] - dead_reckoned[lo:hi])
            restarts.append(int(lo))
    before, after = ts < t[0], ts > t[-1]
    if before.any():
        s[before] = dead_reckoned[before] + (x[0] - run_at_t[0])
    if after.any():
        s[after] = dead_reckoned[after] + (x[-1] - run_at_t[-1])
    return StepChainage(s, np.array(restarts, dtype=np.int64))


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


def session_chainage(reader: BagReader, stamps_ns: np.ndarray, speed_ns: np.ndarray,
                     speed_mps: np.ndarray, described: dict) -> tuple[np.ndarray, str]:
    """Return the carbody-centre chainage at each output stamp (m) and where it came from."""
    stepped, source = session_step_chainage(reader, stamps_ns, speed_ns, speed_mps, described)
    return stepped.chainage_m, source


def session_step_chainage(reader: BagReader, stamps_ns: np.ndarray, speed_ns: np.ndarray,
                          speed_mps: np.ndarray, described: dict) -> tuple[StepChainage, str]:
    """
    Return the chainage at each stamp with the re-anchors in it, and where it came from.

    The recorded ``chainage`` if the bag has it (:func:`chainage_at`); else dead reckoning
    from the origin a simulated bag records, or from 0 m (the node's default), said in the
    source (no re-anchors then).
    """
    origin = float(described.get('chainage_origin_m', 0.0))
    held = np.interp(stamps_ns, speed_ns, speed_mps) if speed_ns.size else np.zeros(
        stamps_ns.size)
    dt = np.diff(stamps_ns, prepend=stamps_ns[:1]) / 1e9
    dead_reckoned = origin + np.cumsum(held * dt)
    recorded = read_chainage(reader)
    if recorded is not None:
        return chainage_at(stamps_ns, dead_reckoned, recorded), 'recorded chainage topic'
    none = np.zeros(0, dtype=np.int64)
    if 'chainage_origin_m' in described:
        return StepChainage(dead_reckoned, none), (
            f'not recorded: dead reckoning from the simulated origin {origin:g} m')
    return StepChainage(dead_reckoned, none), (
        'not recorded: dead reckoning from origin 0 m (the node\'s default)')
