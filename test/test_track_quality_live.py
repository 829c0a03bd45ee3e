"""
The node's live track estimate, without rclpy: the measured inputs fed a simulated session.

The line of test_track_estimate.py (an ORE-good level whose gain changes per km) is run at
160 km/h as ``simulate --measured`` runs it; the IMUs sample at the output rate (200 Hz), so
that their resampled values are the bag's samples themselves and the live stage and the
offline reader see the same numbers. Output blocks and IMU messages reach
:class:`MeasuredInputs` as the node hands them over, 50 ms at a time; the feed waits for the
worker after each submission (a real run is 4.5 s per section, the feed here 20 times
faster). The worker is the real spawned process.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from ride_vibration.analysis.measured import measure
from ride_vibration.analysis.session import (SessionOptions, SpeedProfile, generate_session,
                                             survey_start)
from ride_vibration.analysis.session_bag import write_session
from ride_vibration.analysis.track_estimate import estimate_track, read_inputs
from ride_vibration.bag import open_bag
from ride_vibration.live.imu_sensor import ImuOptions
from ride_vibration.live.imu_stage import MeasuredConfig, MeasuredInputs
from ride_vibration.live.pipeline import Block, PipelineConfig
from ride_vibration.live.track_quality import (LIVE_BANDS, MAX_IN_FLIGHT, TrackJob,
                                               invert_sections, section_status)
from ride_vibration.params import POINTS, load_params
from ride_vibration.track.survey import read_survey
from track_lines import write_line

SPEED = 160 / 3.6
LENGTH_M = 3800.0
#: Output samples per feed (50 ms at 200 Hz).
CHUNK = 10
#: Sections with D1 and D2 the run must report (of 19) for its comparisons to mean anything.
MIN_REPORTED = 12


@pytest.fixture(scope='module')
def line(tmp_path_factory):
    """Return the line: chainage, true η, the survey file, the true band-passed level per band."""
    return write_line(tmp_path_factory.mktemp('line'))


@pytest.fixture(scope='module')
def session(line):
    """Return (vehicle, session, IMU samples at 200 Hz with 0.02 m/s² noise)."""
    params, survey = load_params(), read_survey(line[2])
    run = generate_session(params, SessionOptions(
        duration_s=LENGTH_M / SPEED, speed=SpeedProfile.constant(SPEED), survey=survey,
        chainage_origin_m=survey_start(params, survey), seed=4))
    return params, run, measure(run, params, ImuOptions(rate_hz=200, noise_rms=0.02, seed=4))


def _wait(inputs, got, chainage, limit_s: float = 120.0) -> None:
    """Collect finished sections until no job is left in the worker (bounded)."""
    deadline = time.monotonic() + limit_s
    while inputs.track.in_flight:
        assert time.monotonic() < deadline, 'the worker finished nothing'
        got += [(sec, chainage) for sec in inputs.take_track_sections()]
        time.sleep(0.01)


def feed(params, run, imu, imu_kept=None):
    """Feed the session; return (sections with the centre's chainage when each came, held)."""
    inputs = MeasuredInputs(params, PipelineConfig(), MeasuredConfig(), lambda *a: None)
    inputs.follow(int(run.accel_ns[0]))
    got, held = [], []
    try:
        for a in range(0, run.accel_ns.size, CHUNK):
            b = a + CHUNK
            now = int(run.accel_ns[b - 1]) if b <= run.accel_ns.size else int(run.accel_ns[-1])
            keep = slice(a, b) if imu_kept is None else np.flatnonzero(imu_kept[a:b]) + a
            for i, point in enumerate(POINTS):
                inputs.offer(point, imu.stamps_ns[keep], imu.accel_z[keep, i], now)
            inputs.take_block(Block(run.accel_ns[a:b], run.accel[a:b], run.covered[a:b],
                                    run.accel_chainage_m[a:b]), SPEED, now)
            chainage = float(run.accel_chainage_m[min(b, run.accel_ns.size) - 1])
            got += [(sec, chainage) for sec in inputs.take_track_sections()]
            held.append((inputs.track.held, inputs.track.in_flight))
            _wait(inputs, got, chainage)
        inputs.track.end_stretch()     # the run ends: what it ran over completely
        _wait(inputs, got, chainage)
        return got, np.array(held), inputs.track
    finally:
        inputs.close()


@pytest.fixture(scope='module')
def live(session):
    """Return the live run: sections and when they came, held samples per feed, the stage."""
    return feed(*session)


@pytest.fixture(scope='module')
def offline(session, tmp_path_factory):
    """Return the offline track-estimate of the session's bag and the bag's inputs."""
    params, run, imu = session
    bag = tmp_path_factory.mktemp('bag') / 'run'
    write_session(run, bag, measured=imu)
    with open_bag(bag) as reader:
        return estimate_track(reader, params, 'reference'), read_inputs(reader)


def _reported(live):
    sections = [sec for sec, _ in live[0]]
    out = [sec for sec in sections if all(sec[f'{b}_std_mm'] is not None for b in LIVE_BANDS)]
    assert len(out) >= MIN_REPORTED, sections
    return out


def test_live_sections_are_the_offline_functions_on_the_same_window(session, live, offline):
    # The offline reader's samples of the window the live stage inverted, through the same
    # functions: equal to round-off (the same sums in the same order; 1e-9 leaves the FFTs of
    # another machine room).
    params, _, _ = session
    inputs = offline[1]
    for sec in _reported(live):
        s = inputs.chainage_m
        sel = (s >= sec['window_start_m'] - 1e-6) & (s <= sec['window_end_m'] + 1e-6)
        job = TrackJob(params, inputs.points, inputs.rate_hz, inputs.accel[sel],
                       inputs.speed_mps[sel], s[sel], (round(sec['start_m'] / 200.0),),
                       live[2].options)
        (same,) = invert_sections(job)
        for band in LIVE_BANDS:
            for key in ('std_mm', 'uncertainty_mm'):
                assert same[f'{band}_{key}'] == pytest.approx(sec[f'{band}_{key}'], rel=1e-9)


def test_live_sections_match_the_offline_estimate_and_the_truth(live, offline, line):
    # The same samples in other windows (the offline tool's run over the whole bag): the
    # difference is a part of the noise's scatter, within one standard deviation of each
    # estimate together; against the truth the offline method's own accuracy, 10 %.
    x, _, _, truth = line
    by_start = {sec['start_m']: sec for sec in offline[0].sections}
    for sec in _reported(live):
        other = by_start[sec['start_m']]
        inside = (x >= sec['start_m']) & (x < sec['end_m'])
        for band in LIVE_BANDS:
            value, spread = sec[f'{band}_std_mm'], sec[f'{band}_uncertainty_mm']
            assert other[f'{band}_std_mm'] is not None, other
            bound = np.hypot(spread, other[f'{band}_uncertainty_mm'])
            assert abs(value - other[f'{band}_std_mm']) <= bound, (band, sec, other)
            true = 1e3 * float(np.std(truth[band][inside]))
            assert abs(value / true - 1) <= 0.10, (band, sec['start_m'], value, true)


def test_each_section_comes_once_after_the_centre_left_it(live):
    got, _, stage = live
    starts = [sec['start_m'] for sec, _ in got]
    assert starts == sorted(set(starts)) and len(starts) >= 18
    final = max(chainage for _, chainage in got)   # the run's end flushes the last ones
    for sec, chainage in got:
        assert chainage >= sec['end_m']
        if chainage < final:   # before the end: once D2 clears the stretch's end
            assert chainage >= sec['end_m'] + stage.margin(SPEED) - 1.0
        status = section_status(sec)
        assert status.name == f'track_quality {sec["start_m"]:g}-{sec["end_m"]:g} m'
        assert (status.level == 0) == all(sec[f'{b}_std_mm'] is not None for b in LIVE_BANDS)
        for band in LIVE_BANDS:
            assert (sec[f'{band}_std_mm'] is None) == bool(sec[f'{band}_reason'])


def test_memory_stays_bounded_over_the_run(live):
    _, held, stage = live
    # One section's window at the run's speed (a margin each side), plus one feed.
    window = (2 * stage.margin(SPEED) + 200.0) / SPEED * 200.0 + CHUNK
    assert held[:, 0].max() <= window and held[:, 0].max() <= stage.capacity
    assert held[:, 1].max() <= MAX_IN_FLIGHT
    # The run is four windows long: the stretch never held more than one.
    assert held.shape[0] * CHUNK > 3.5 * window


def test_an_imu_gap_ends_the_stretch_and_the_sections_after_it_recover(session):
    params, run, imu = session
    half = run.accel_ns.size // 2
    kept = np.ones(run.accel_ns.size, bool)
    kept[half:half + 400] = False          # 2 s without IMU samples (90 m at 160 km/h)
    got, _, _ = feed(params, run, imu, kept)
    gap_m = run.accel_chainage_m[half]
    starts = [sec['start_m'] for sec, _ in got]
    assert len(starts) == len(set(starts))
    around = [sec for sec, _ in got if sec['start_m'] - 300 < gap_m < sec['end_m'] + 300]
    assert around and all(sec['d2_std_mm'] is None for sec in around)
    # Each for the ends of a stretch: too little clear of them, or too short a stretch.
    assert all('stretch' in sec['d2_reason'] for sec in around), around
    after = [sec for sec, _ in got if sec['start_m'] > gap_m + 600 and sec['end_m'] < 3400]
    assert after and all(sec['d2_std_mm'] is not None for sec in after)


def test_without_imus_nothing_is_estimated(session):
    params, run, _ = session
    inputs = MeasuredInputs(params, PipelineConfig(), MeasuredConfig(), lambda *a: None)
    inputs.follow(int(run.accel_ns[0]))
    for a in range(0, 4000, CHUNK):
        inputs.take_block(Block(run.accel_ns[a:a + CHUNK], run.accel[a:a + CHUNK],
                                run.covered[a:a + CHUNK], run.accel_chainage_m[a:a + CHUNK]),
                          SPEED, int(run.accel_ns[a + CHUNK - 1]))
        assert inputs.take_track_sections() == []
    assert inputs.track.held == 0 and not inputs.worker.started
    inputs.close()


class _Jobs:
    """A worker stand-in that keeps the jobs (the stretch logic alone, no inversion)."""

    def __init__(self):
        self.jobs = []

    def __call__(self, fn, job):
        from concurrent.futures import Future
        self.jobs.append(job)
        done = Future()
        done.set_result([])
        return done


def _drive(stage, speeds_and_seconds, start_m=0.0, j0=0):
    """Feed zero accelerations at 200 Hz over legs of (speed m/s, seconds); return the end."""
    s, j = start_m, j0
    for speed, seconds in speeds_and_seconds:
        for _ in range(int(seconds * 20)):            # 50 ms feeds
            n = np.arange(1, CHUNK + 1)
            stage.add(j + n, np.zeros((CHUNK, 3)), np.full(CHUNK, speed), s + n * speed / 200,
                      POINTS)
            s, j = s + CHUNK * speed / 200, j + CHUNK
    return s, j


def test_low_speed_and_a_re_anchor_end_the_stretch_each_section_once_per_pass():
    from ride_vibration.live.track_quality import LiveTrackQuality
    jobs = _Jobs()
    stage = LiveTrackQuality(load_params(), 200.0, 200.0, jobs)
    s, j = _drive(stage, [(40.0, 30.0), (5.0, 4.0)])    # 1200 m, then below 8 m/s
    submitted = [k for job in jobs.jobs for k in job.sections]
    assert submitted == list(range(6))     # all it ran over completely, at the slowdown
    assert jobs.jobs[-1].chainage[-1] == pytest.approx(1200.0, abs=0.5)
    assert stage.held == 0
    s, j = _drive(stage, [(40.0, 20.0)], s, j)       # from 1220 m: section 6 from here
    stage.end_stretch()                    # a re-anchor restarts the model ...
    _drive(stage, [(40.0, 20.0)], s - 600.0, j + 1)  # ... 600 m back: run over again
    # At 40 m/s a section is due 352 m past its end (10 m reach, 5 s memory, 140 m for D2,
    # 2 m slack): from 1220 m to 2020 m sections 6 and 7, then 8 and 9 at the restart (both
    # run over completely); from 1420 m to 2220 m sections 7 and 8 again.
    assert [k for job in jobs.jobs for k in job.sections][6:] == [6, 7, 8, 9, 7, 8]
    for job in jobs.jobs:                  # each window lies within one stretch, increasing
        assert np.all(np.diff(job.chainage) > 0) and np.all(job.speed >= 8.0)
