"""
The suspension health monitor replayed over a recorded session, offline.

``ride-vibration health`` feeds :class:`~ride_vibration.live.suspension_health.SuspensionHealth`
the node's recorded predictions and the measured IMUs of a bag, as the node fed it live.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ride_vibration import topics as tp
from ride_vibration.analysis.identify import resample
from ride_vibration.analysis.measured import MeasuredSignals, read_measured
from ride_vibration.analysis.session_bag import (RecordedOutputs, read_coverage, read_outputs,
                                                 read_speed)
from ride_vibration.analysis.session_chainage import held_speed
from ride_vibration.bag import BagReader
from ride_vibration.live.imu_sensor import fault_message
from ride_vibration.live.suspension_health import HealthConfig, SuspensionHealth
from ride_vibration.params import POINTS, VehicleParams


@dataclasses.dataclass
class HealthTimeline:
    """The monitor replayed over a bag: one status a second, and the last one in full."""

    t_s: np.ndarray
    levels: np.ndarray
    messages: list[str]
    final: dict
    points: tuple[str, ...]
    notes: list[str]

    def first_alarm_s(self) -> float | None:
        """Return the time of the first WARN or worse, s from the start (None if none)."""
        raised = np.flatnonzero(self.levels >= tp.WARN)
        return float(self.t_s[raised[0]]) if raised.size else None


def health_timeline(reader: BagReader, params: VehicleParams,
                    config: HealthConfig | None = None) -> HealthTimeline:
    """
    Replay the monitor over a recorded session, in 1-s blocks (:func:`replay_health`).

    The node's predicted ``carbody/accel/*`` against the measured ``carbody/imu/*``, with the
    speed and the profile coverage, as the bag recorded them.
    """
    measured = read_measured(reader)
    outputs = read_outputs(reader)
    speed_ns, speed = read_speed(reader)
    return replay_health(measured, outputs, speed_ns, speed,
                         read_coverage(reader, outputs).covered, params, config)


def replay_health(measured: MeasuredSignals, outputs: RecordedOutputs, speed_ns: np.ndarray,
                  speed_mps: np.ndarray, covered: np.ndarray, params: VehicleParams,
                  config: HealthConfig | None = None) -> HealthTimeline:
    """
    Replay the monitor over predicted and measured accelerations, in 1-s blocks.

    The measured points are resampled onto the output grid over the span all signals share;
    ``covered`` flags each output sample. A sensor that measured nothing over the whole
    record is a fault of every status; with no other sensor there is nothing to replay and
    the final status is that fault.
    """
    config = config or HealthConfig(rate_hz=outputs.rate_hz)
    points = tuple(p for p in POINTS if p in measured.accel)
    notes = list(measured.notes) + list(outputs.notes)
    if not points:
        faults = {p: measured.faults[p] for p in POINTS if p in measured.faults}
        return HealthTimeline(np.zeros(0), np.zeros(0, int), [], {
            'level': tp.ERROR, 'message': fault_message(faults),
            'values': {f'{p}_sensor_fault': why for p, why in faults.items()}},
            tuple(faults), notes)
    stamps = outputs.stamps_ns
    t0 = max(int(stamps[0]), *(int(measured.stamps_ns[p][0]) for p in points))
    t1 = min(int(stamps[-1]), *(int(measured.stamps_ns[p][-1]) for p in points))
    keep = (stamps >= t0) & (stamps <= t1)
    predicted = outputs.accel[keep]
    columns = []
    for p in points:
        inside = (measured.stamps_ns[p] >= t0) & (measured.stamps_ns[p] <= t1)
        columns.append(resample(measured.accel[p][inside], measured.rate_hz[p],
                                int(round(outputs.rate_hz))))
    n = min(len(predicted), *(len(c) for c in columns))
    meas = np.column_stack([c[:n] for c in columns])
    predicted = predicted[:n]
    speed_at = held_speed(speed_ns, speed_mps, stamps[keep][:n], first_held_back=True)
    covered = np.asarray(covered, dtype=bool)[keep][:n]
    monitor = SuspensionHealth(params, points, config)
    for point, why in measured.faults.items():
        monitor.fault(point, why)
    step = int(round(config.rate_hz))
    t, levels, messages = [], [], []
    for start in range(0, n - step + 1, step):
        sl = slice(start, start + step)
        monitor.update(predicted[sl], meas[sl], speed_at[sl], covered[sl])
        level, message, _ = monitor.status()
        t.append((start + step) / config.rate_hz)
        levels.append(level)
        messages.append(message)
    level, message, values = monitor.status()
    return HealthTimeline(np.array(t), np.array(levels), messages,
                          {'level': level, 'message': message, 'values': values}, points, notes)
