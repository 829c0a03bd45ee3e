"""track_server's core: segments around the chainage, as views, either direction of travel."""

from __future__ import annotations

import numpy as np
import pytest

from ride_vibration.errors import RideVibrationError
from ride_vibration.params import load_params
from ride_vibration.track.profile import ProfileBuffer, axle_offsets
from ride_vibration.track.serving import LineMap, SegmentServer
from ride_vibration.track.survey import Survey

X = np.arange(0.0, 5000.0, 0.25)
Z = 1e-3 * np.sin(2 * np.pi * X / 41.0) + 5e-4 * np.cos(2 * np.pi * X / 7.3)
OFFSETS = axle_offsets(load_params().a_c, load_params().a_b)


def _server(line: LineMap, lookahead: float = 100.0) -> SegmentServer:
    return SegmentServer(Survey('line', X, Z), OFFSETS, lookahead, 10.0, line)


def test_segment_covers_the_train_and_the_lookahead_as_a_view():
    server = _server(LineMap(1000.0, 1000.0, 1))
    x, z = server.segment(2000.0)
    assert x[0] <= 2000.0 + OFFSETS[-1] - 10.0 and x[-1] >= 2000.0 + OFFSETS[0] + 100.0
    assert x[-1] - x[0] < 140.0                      # the segment, not the line
    assert np.shares_memory(x, X) and np.shares_memory(z, Z)


def test_running_towards_decreasing_chainage_mirrors_the_line():
    # The node starts at its chainage 0 on line chainage 4000 m and runs towards 0 m.
    server = _server(LineMap(0.0, 4000.0, -1))
    x, z = server.segment(300.0)                     # node chainage 300: line 3700
    assert np.all(np.diff(x) > 0)
    buffer = ProfileBuffer(max_gap_m=1.0)
    buffer.add(x, z)
    s = 300.0 + np.linspace(OFFSETS[-1], OFFSETS[0] + 100.0, 50)
    eta, covered = buffer.sample(s)
    assert covered.all()
    np.testing.assert_allclose(eta, np.interp(4000.0 - s, X, Z), atol=1e-12)


def test_start_off_the_survey_is_refused_and_the_end_is_flagged():
    with pytest.raises(RideVibrationError, match='off the survey'):
        _server(LineMap(0.0, 6000.0, 1))
    server = _server(LineMap(0.0, 0.0, 1))
    assert server.on_line(100.0) and not server.on_line(4950.0)
    with pytest.raises(RideVibrationError):
        LineMap(0.0, 0.0, 2)
