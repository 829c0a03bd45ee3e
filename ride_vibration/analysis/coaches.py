"""
Coaches that drift: each coach's comfort against the rest of the fleet on the same track.

A coach's runs cross the same sections as the others', so the track's own roughness cancels
in a ratio. For each section value of a coach's run (weighted r.m.s., per point) the ratio to
the median of the **other** coaches' runs on that section is formed; the coach's drift
statistic is the median of those ratios (1.0: rides like the rest; 1.3: 30 % more weighted
acceleration on the same track). A coach stands out when the statistic is above
``drift_ratio`` or below its inverse, at any point, over at least ``MIN_SHARED`` shared
sections. With one coach there is nothing to compare and nobody is named.

Where the bags carry measured accelerations (``carbody/imu/*``), the measured/predicted band
ratios per coach belong here; no analysis of them is in this build yet, so the report says
which bags have them and gives none.
"""

from __future__ import annotations

import math

import numpy as np

from ride_vibration.analysis.fleet_bag import BagResult
from ride_vibration.model.points import POINTS

#: Default threshold of the drift statistic (×1.2 ≈ +1.6 dB of weighted acceleration).
DRIFT_RATIO = 1.2
#: A coach is judged only over at least this many sections shared with other coaches.
MIN_SHARED = 3
STATISTIC = ('median over its runs\' sections of (section weighted r.m.s. / median of the '
             'other coaches\' runs on the same section)')


def compare_coaches(results: list[BagResult], drift_ratio: float = DRIFT_RATIO) -> dict:
    """Return per coach its bags, comfort and drift statistic, and the coaches that stand out."""
    good = [r for r in results if r.ok]
    coaches = sorted({r.coach for r in good})
    per_coach: dict[str, dict] = {}
    for coach in coaches:
        mine = [r for r in good if r.coach == coach]
        others = [r for r in good if r.coach != coach]
        entry = {'bags': len(mine), 'source': sorted({r.coach_source for r in mine}),
                 'points': {}, 'measured_bags': sum(1 for r in mine if r.measured_topics)}
        for point in POINTS:
            rows = [r.row['points'][point] for r in mine]
            ratio, shared = _drift(mine, others, point)
            entry['points'][point] = {
                'weighted_rms_median_mps2': _median([x['weighted_rms_mps2'] for x in rows]),
                'cc_z_max_median_mps2': _median([x['cc_z_max_mps2'] for x in rows]),
                'n_mv_z_median': _median([x['n_mv_z'] for x in rows]),
                'drift_ratio': ratio, 'shared_sections': shared}
        per_coach[coach] = entry
    outliers = []
    for coach, entry in per_coach.items():
        for point, p in entry['points'].items():
            ratio = p['drift_ratio']
            if ratio is not None and p['shared_sections'] >= MIN_SHARED and (
                    ratio > drift_ratio or ratio < 1.0 / drift_ratio):
                outliers.append({'coach': coach, 'point': point, 'drift_ratio': ratio,
                                 'shared_sections': p['shared_sections'],
                                 'direction': 'rougher' if ratio > 1 else 'smoother'})
    outliers.sort(key=lambda o: -abs(math.log(o['drift_ratio'])))
    measured = [r.path for r in good if r.measured_topics]
    return {'statistic': STATISTIC, 'threshold': drift_ratio, 'min_shared_sections': MIN_SHARED,
            'coaches': per_coach, 'stand_out': outliers,
            'band_ratios': ('none: no bag has measured accelerations (carbody/imu/*)'
                            if not measured else
                            f'none: {len(measured)} bags have measured accelerations, but the '
                            'measured/predicted band-ratio analysis is not in this build')}


def _drift(mine: list[BagResult], others: list[BagResult], point: str
           ) -> tuple[float | None, int]:
    """Return the coach's median section ratio to the other coaches, and the sections used."""
    reference: dict[int, list[float]] = {}
    for r in others:
        cols = r.sections.get(point)
        if cols is None:
            continue
        for k, value in zip(cols['section'].tolist(), cols['weighted_rms'].tolist()):
            reference.setdefault(k, []).append(value)
    medians = {k: float(np.median(v)) for k, v in reference.items()}
    ratios, shared = [], set()
    for r in mine:
        cols = r.sections.get(point)
        if cols is None:
            continue
        for k, value in zip(cols['section'].tolist(), cols['weighted_rms'].tolist()):
            if medians.get(k, 0.0) > 0:
                ratios.append(value / medians[k])
                shared.add(k)
    return (float(np.median(ratios)) if ratios else None), len(shared)


def _median(values: list) -> float | None:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.median(values)) if values else None
