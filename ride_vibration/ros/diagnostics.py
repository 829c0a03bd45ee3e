"""``ride_comfort`` statuses: one DiagnosticStatus per carbody point from the comfort monitor.

Level by the EN 12299 comfort class of the snapshot (N_MV,z, partial while warming up):
OK for 'very comfortable' and 'comfortable' (N < 2), WARN for 'medium' (2 <= N < 4), ERROR
for 'uncomfortable' and 'very uncomfortable' (N >= 4), STALE before the model has produced
any output.
"""

from __future__ import annotations

import math
from typing import Callable

from diagnostic_msgs.msg import DiagnosticStatus

from ride_vibration.ros.conversions import diagnostic_status
from ride_vibration.ros.pipeline import ERROR, OK, STALE, WARN, PipelineConfig

#: EN 12299 class -> diagnostic level.
CLASS_LEVELS = {'very comfortable': OK, 'comfortable': OK, 'medium': WARN,
                'uncomfortable': ERROR, 'very uncomfortable': ERROR}
#: Snapshot field -> KeyValue key of ride_comfort (units in the README).
FIELDS = (('cc_z', 'Cc_z'), ('n_mv_z', 'N_MV_z'), ('n_mv_z_partial', 'N_MV_z_partial'),
          ('sperling_wz', 'Sperling_Wz'), ('weighted_rms', 'rms_weighted'),
          ('duration_s', 'duration_s'), ('warming_up', 'warming_up'),
          ('en12299_class', 'en12299_class'), ('sperling_class', 'sperling_class'))


def comfort_factory(config: PipelineConfig) -> Callable[[], object]:
    """Return a function that makes one comfort monitor at the output rate."""
    from ride_vibration.comfort import ComfortMonitor

    def make() -> object:
        return ComfortMonitor(fs=float(config.output_rate), weighting=config.weighting,
                              window_s=config.comfort_window, step_s=config.comfort_period)
    make()  # fail at start-up, not at the first sample, on a bad weighting or window
    return make


def _value(value: object) -> object:
    if value is None:
        return 'none'
    if isinstance(value, float) and math.isnan(value):
        return 'nan'
    return value


def comfort_status(frame: str, monitor: object | None, started: bool) -> DiagnosticStatus:
    """Build the ride_comfort status of one point (``frame`` is its frame_id)."""
    name = f'ride comfort: {frame}'
    if monitor is None or not started:
        return diagnostic_status(name, STALE, 'no carbody acceleration yet', {}, frame)
    snap = monitor.snapshot()
    values = {key: _value(getattr(snap, field, None)) for field, key in FIELDS}
    cls = getattr(snap, 'en12299_class', None)
    level = CLASS_LEVELS.get(cls, OK)
    parts = [f'{cls}' if cls else 'no comfort class yet']
    cc = getattr(snap, 'cc_z', None)
    if cc is not None and not math.isnan(cc):
        parts.append(f'Cc_z {cc:.3f} m/s^2')
    wz = getattr(snap, 'sperling_wz', None)
    if wz is not None and not math.isnan(wz):
        parts.append(f'Wz {wz:.2f}')
    if getattr(snap, 'warming_up', False):
        parts.append('warming up')
    return diagnostic_status(name, level, ', '.join(parts), values, frame)
