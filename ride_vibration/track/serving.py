"""
Serving a surveyed line to the node: look-ahead segments around the followed chainage, ROS-free.

The node's chainage s runs along the direction of travel from its ``chainage_origin``. The
line's chainage c may run either way: c = line_origin + direction·(s − chainage_origin), with
direction +1 (chainage increasing along the run, the usual case, and then c = s when the two
origins agree) or −1 (running towards decreasing chainage). A segment is every survey sample
from ``behind_m`` behind the rear axle to ``lookahead_m`` ahead of the leading one, given in
the node's chainage (increasing), so that each segment re-covers the train (a lost segment or
a re-anchored chainage is healed by the next) and the node's buffer replaces what it has.
With direction +1 and equal origins the segment is a view of the survey: serving a 1000-km
line copies only the segment (for the message), never the line.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ride_vibration.errors import RideVibrationError
from ride_vibration.track.survey import Survey


@dataclasses.dataclass(frozen=True)
class LineMap:
    """The node's chainage s against the line's c: c = line_origin + direction·(s − origin)."""

    chainage_origin: float = 0.0
    line_origin: float = 0.0
    direction: int = 1

    def __post_init__(self) -> None:
        """Refuse a direction other than ±1."""
        if self.direction not in (1, -1):
            raise RideVibrationError(f'direction must be 1 or -1, got {self.direction!r}')

    def to_line(self, s: float) -> float:
        """Return the line chainage at node chainage s, m."""
        return self.line_origin + self.direction * (s - self.chainage_origin)

    def identity(self) -> bool:
        """Return whether node and line chainage are the same."""
        return self.direction == 1 and self.line_origin == self.chainage_origin


class SegmentServer:
    """Cut look-ahead segments of a survey around the carbody-centre chainage."""

    def __init__(self, survey: Survey, offsets: np.ndarray, lookahead_m: float,
                 behind_m: float, line: LineMap) -> None:
        """Serve ``survey`` for a train with axle offsets (eq 2) in node chainage."""
        self.survey, self.line = survey, line
        self._ahead = float(offsets[0]) + float(lookahead_m)
        self._behind = float(offsets[-1]) - float(behind_m)
        start = line.to_line(line.chainage_origin)
        if not survey.start_m <= start <= survey.end_m:
            raise RideVibrationError(
                f'the start (line chainage {start:g} m) is off the survey {survey.source} '
                f'({survey.start_m:g}-{survey.end_m:g} m): check chainage_origin, '
                'line_chainage_origin and direction')

    def segment(self, s_center: float) -> tuple[np.ndarray, np.ndarray]:
        """Return (node chainage, η) of the survey around a carbody-centre chainage, m."""
        lo, hi = s_center + self._behind, s_center + self._ahead
        if self.line.identity():
            return self.survey.window(lo, hi)
        c_lo, c_hi = sorted((self.line.to_line(lo), self.line.to_line(hi)))
        x, z = self.survey.window(c_lo, c_hi)
        s = self.line.chainage_origin + self.line.direction * (x - self.line.line_origin)
        if self.line.direction < 0:
            return s[::-1].copy(), z[::-1].copy()
        return s, z

    def on_line(self, s_center: float) -> bool:
        """Return whether every axle's look-ahead lies on the survey."""
        ends = [self.line.to_line(s_center + self._behind), self.line.to_line(
            s_center + self._ahead)]
        return self.survey.start_m <= min(ends) and max(ends) <= self.survey.end_m
