"""
``ride_comfort`` statuses: one DiagnosticStatus per carbody point from the comfort monitor.

Level, message and values follow ``topics.comfort_content`` (by EN 12299 class); STALE before
the model has produced any output.
"""

from __future__ import annotations

from typing import Callable

from diagnostic_msgs.msg import DiagnosticStatus

from ride_vibration.live.pipeline import PipelineConfig
from ride_vibration.ros.conversions import diagnostic_status
from ride_vibration.topics import STALE, comfort_content, comfort_status_name


def comfort_factory(config: PipelineConfig) -> Callable[[], object]:
    """Return a function that makes one comfort monitor, checking the settings now."""
    config.comfort_monitor()  # fail at start-up, not at the first sample
    return config.comfort_monitor


def comfort_status(frame: str, monitor: object | None, started: bool) -> DiagnosticStatus:
    """Build the ride_comfort status of one point (``frame`` is its frame_id)."""
    name = comfort_status_name(frame)
    if monitor is None or not started:
        return diagnostic_status(name, STALE, 'no carbody acceleration yet', {}, frame)
    return diagnostic_status(name, *comfort_content(monitor.snapshot()), frame)
