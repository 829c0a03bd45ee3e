"""
The node's measured inputs, without rclpy: checks, streaming resampling, measured comfort.

The resampler is held against scipy (the same low-pass in one call; ``resample_poly``'s
anti-aliased FIR for the amplitudes), the measured comfort against the offline ``comfort``
command on the same samples (a process, through its CSV input). Hostile samples (stamps far
from the clock, a rate that changes, a wrong frame_id) are rejected and counted, and the
sensor goes on; far stamps run in a child whose address space is capped.
"""

from __future__ import annotations

import contextlib
import json
import math
import multiprocessing
import multiprocessing.resource_tracker
import pathlib
import resource
import signal
import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.signal

from ride_vibration import topics as tp
from ride_vibration.events import Event
from ride_vibration.live.imu_resampler import (ANTI_ALIAS_FRACTION, ANTI_ALIAS_ORDER,
                                               StreamingResampler)
from ride_vibration.live.imu_stage import STAMP_AGE_S, STAMP_LEAD_S, MeasuredConfig, MeasuredInputs
from ride_vibration.live.pipeline import Block, PipelineConfig
from ride_vibration.params import reference_params
from ride_vibration.units import NS

T0 = 7 * NS


def _amplitude(x: np.ndarray, fs: float, f: float) -> float:
    """Return the amplitude of the sine at ``f`` in ``x`` (least squares)."""
    t = np.arange(x.size) / fs
    basis = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)])
    coef = np.linalg.lstsq(basis, x, rcond=None)[0]
    return float(np.hypot(*coef))


def _push_in_chunks(resampler, t, z, rng):
    js, vs = [], []
    start = 0
    while start < t.size:
        n = int(rng.integers(1, 40))
        j, v, _ = resampler.push(t[start:start + n], z[start:start + n])
        js.append(j)
        vs.append(v)
        start += n
    return np.concatenate(js), np.concatenate(vs)


def test_streaming_resampler_is_the_one_shot_filter_and_interpolation():
    rng = np.random.default_rng(3)
    rate = 1000
    t = T0 + np.arange(5000) * (NS // rate) + rng.integers(-50_000, 50_000, 5000)  # jitter
    z = rng.normal(size=t.size)
    j, v = _push_in_chunks(StreamingResampler(rate, 200, T0), t, z, rng)
    sos = scipy.signal.butter(ANTI_ALIAS_ORDER, ANTI_ALIAS_FRACTION * 200, fs=rate,
                              output='sos')
    y = scipy.signal.sosfilt(sos, z, zi=scipy.signal.sosfilt_zi(sos) * z[0])[0]
    grid = T0 + (j * NS) // 200
    assert np.all(np.diff(j) == 1) and grid[0] >= t[0] and grid[-1] <= t[-1]
    np.testing.assert_allclose(v, np.interp(grid - T0, t - T0, y), rtol=0, atol=1e-9)


@pytest.mark.parametrize('rate', [500, 1000, 2000])
def test_resampled_amplitudes_match_scipy_resample_poly_and_aliases_are_removed(rate):
    rng = np.random.default_rng(4)
    n = rate * 20
    t = np.arange(n) / rate
    # 3 Hz and 40 Hz pass; 170 Hz would fold onto 30 Hz at 200 Hz without the low-pass.
    z = (np.sin(2 * np.pi * 3 * t) + 0.5 * np.sin(2 * np.pi * 40 * t)
         + 0.8 * np.sin(2 * np.pi * 170 * t))
    stamps = T0 + np.arange(n, dtype=np.int64) * (NS // rate)
    _, v = _push_in_chunks(StreamingResampler(rate, 200, T0), stamps, z, rng)
    g = math.gcd(rate, 200)
    reference = scipy.signal.resample_poly(z, 200 // g, rate // g)
    ours, ref = v[400:-10], reference[400:v.size - 10]
    # Linear interpolation between the IMU's samples loses cos(pi f / rate) half-way between
    # two: < 0.2 % in the suspension bands, up to 2 % at 40 Hz from 500 Hz.
    for f, rel in ((3.0, 0.002), (40.0, 0.025)):
        assert _amplitude(ours, 200, f) == pytest.approx(_amplitude(ref, 200, f), rel=rel)
    assert _amplitude(ours, 200, 30.0) < 0.01 * 0.8      # the alias: over 40 dB down
    assert _amplitude(ref, 200, 30.0) < 0.01 * 0.8


@pytest.fixture
def make_inputs():
    """Return a maker of MeasuredInputs (and the events it noted, with detail); close after."""
    made = []

    def make(**measured) -> tuple[MeasuredInputs, list]:
        events = []
        inputs = MeasuredInputs(reference_params(), PipelineConfig(),
                                MeasuredConfig(**measured),
                                lambda event, count=1, detail='': events.append(
                                    (event, count, detail)))
        inputs.follow(T0)
        made.append(inputs)
        return inputs, events
    yield make
    for inputs in made:
        inputs.close()


def test_bad_samples_are_rejected_and_counted_as_events(make_inputs):
    inputs, events = make_inputs()
    t = T0 + np.arange(10, dtype=np.int64) * 5_000_000
    z = np.full(10, tp.GRAVITY)
    z[2], z[3] = np.nan, 200.0                      # non-finite, beyond 16 g
    t[6] = t[5]                                     # repeated stamp
    t[8] = t[4]                                     # stamped back
    assert inputs.offer('rear', t, z, T0) == 6
    counts = inputs.sensors['rear'].counts
    assert (counts['non_finite'], counts['saturated'], counts['duplicate_stamp'],
            counts['out_of_order'], counts['accepted']) == (1, 1, 1, 1, 6)
    assert {e for e, *_ in events} == {Event.IMU_NON_FINITE, Event.IMU_SATURATED,
                                       Event.IMU_DUPLICATE_STAMP, Event.IMU_OUT_OF_ORDER}
    inputs.shed('rear', 5)                          # overwritten in the middleware's queue
    assert Event.IMU_SHED in {e for e, *_ in events}
    status = {s.name: s for s in inputs.statuses(T0)}['measured inputs']
    assert status.level == tp.WARN and status.values['rear_rejected_saturated'] == 1
    assert status.values['rear_rejected_shed'] == 5 and status.values['rear_received'] == 15
    assert 'center_received' not in status.values     # a missing sensor is absent


def test_a_rate_outside_100_to_2000_hz_is_refused(make_inputs):
    inputs, events = make_inputs()
    t = T0 + np.arange(100, dtype=np.int64) * (NS // 50)      # 50 Hz
    inputs.offer('front', t, np.full(100, tp.GRAVITY), int(t[-1]))
    assert inputs.sensors['front'].counts['rate'] > 0 and inputs.comfort_points() == []
    assert Event.IMU_RATE in {e for e, *_ in events}


def test_without_imus_there_is_no_status(make_inputs):
    inputs, _ = make_inputs()
    assert inputs.statuses(T0) == [] and inputs.comfort_points() == []


@pytest.mark.slow  # 20 s in a loaded 2-core run
def test_measured_comfort_equals_the_offline_comfort_of_the_same_samples(tmp_path, make_inputs):
    rng = np.random.default_rng(5)
    n = 200 * 40
    t = np.arange(n) / 200
    a = (0.4 * np.sin(2 * np.pi * 1.1 * t) + 0.2 * np.sin(2 * np.pi * 7.0 * t)
         + 0.05 * rng.normal(size=n))
    stamps = T0 + np.arange(n, dtype=np.int64) * (NS // 200)
    inputs, _ = make_inputs()
    for start in range(0, n, 7):                      # messages of a few samples, as they come
        inputs.offer('center', stamps[start:start + 7], a[start:start + 7] + tp.GRAVITY,
                     int(stamps[start:start + 7][-1]))
    (point, monitor), = inputs.comfort_points()
    live = monitor.snapshot()
    csv = tmp_path / 'center.csv'
    np.savetxt(csv, np.column_stack([t, a]), delimiter=',', header='t,a', comments='')
    out = subprocess.run([sys.executable, '-m', 'ride_vibration', 'comfort', '--input',
                          str(csv), '--json'], capture_output=True, text=True, check=True)
    offline = json.loads(out.stdout)
    assert point == 'center' and live.duration_s == pytest.approx(offline['duration_s'],
                                                                  abs=0.01)
    assert live.cc_z == pytest.approx(offline['cc_z']['value'][-1], rel=1e-6)
    assert live.sperling_wz == pytest.approx(offline['sperling_wz'], rel=1e-6)
    assert live.n_mv_z_partial == pytest.approx(offline['n_mv_z_partial'], rel=1e-6)


def test_predicted_and_measured_pair_on_their_stamps_into_the_health_monitor(make_inputs):
    inputs, _ = make_inputs()
    n = 200 * 12
    stamps = T0 + np.arange(n, dtype=np.int64) * (NS // 200)
    rng = np.random.default_rng(6)
    accel = rng.normal(size=(n, 3))
    for start in range(0, n, 20):       # IMUs at the grid rate: the samples come back exactly
        sl = slice(start, start + 20)
        now = int(stamps[sl][-1])
        for i, point in enumerate(('center', 'front', 'rear')):
            inputs.offer(point, stamps[sl], accel[sl, i] + tp.GRAVITY, now)
        inputs.take_block(Block(stamps[sl], accel[sl], np.ones(20, bool)), 50.0, now)
    health = inputs.health
    assert health is not None and health.points == ('center', 'front', 'rear')
    ratio, _ = health.ratios()['bounce']
    np.testing.assert_allclose(ratio, 1.0, rtol=1e-6)   # measured = predicted, sample by sample
    status = {s.name: s for s in inputs.statuses(int(stamps[-1]))}['suspension_health']
    assert status.level == tp.OK and status.values['warming_up'] is True


def _feed(inputs, seconds: float, speed: float, covered: bool, start_j: int,
          gain: float = 2.0) -> int:
    """Feed predicted (low-passed noise) and measured = gain × predicted, 1-s blocks."""
    rng = np.random.default_rng(start_j)
    sos = scipy.signal.butter(4, 15.0, fs=200, output='sos')
    n = int(seconds * 200)
    accel = scipy.signal.sosfilt(sos, rng.normal(size=(n, 3)), axis=0)
    stamps = T0 + (np.arange(start_j, start_j + n, dtype=np.int64) * NS) // 200
    for start in range(0, n, 200):
        sl = slice(start, start + 200)
        now = int(stamps[sl][-1])
        for i, point in enumerate(('center', 'front', 'rear')):
            inputs.offer(point, stamps[sl], gain * accel[sl, i] + tp.GRAVITY, now)
        inputs.take_block(Block(stamps[sl], accel[sl], np.full(stamps[sl].size, covered)),
                          speed, now)
    return start_j + n


def test_health_raises_nothing_at_low_speed_or_over_a_gap_and_alarms_on_evidence(make_inputs):
    from ride_vibration.live.suspension_health import HealthConfig
    health = HealthConfig(min_observation_s=10.0, window_s=10.0, hold_s=2.0)
    inputs, _ = make_inputs(health=health)
    j = _feed(inputs, 30.0, speed=5.0, covered=True, start_j=0)         # below 10 m/s
    j = _feed(inputs, 30.0, speed=50.0, covered=False, start_j=j)       # profile gap
    status = {s.name: s for s in inputs.statuses(T0)}['suspension_health']
    assert status.level == tp.OK and status.values['warming_up'] is True
    assert status.values['rejected_low_speed'] > 0 and status.values['rejected_profile_gap'] > 0
    _feed(inputs, 20.0, speed=50.0, covered=True, start_j=j)            # 4x the energy
    status = {s.name: s for s in inputs.statuses(T0)}['suspension_health']
    assert status.level == tp.ERROR, status.message
    assert status.values['bounce_rear_ratio'] == pytest.approx(4.0, rel=0.05)


#: A capped child may map this much beyond what it inherits from the test process: under the
#: 0.8 GB that one grid-index array of a stamp 1e6 s ahead asks for on a 100-Hz grid (1e8
#: int64), let alone the several such arrays a resampling of it makes.
HEADROOM_BYTES = 2 ** 30
#: A wall-clock stamp (2023), so that a stamp of 0 or below lies far behind the clock.
EPOCH = 1_700_000_000 * NS
#: Injected bad stamps, (point, offset from the clock ns, or an absolute stamp, rejection).
FAR_STAMPS = (('center', 10 ** 6 * NS, 'future'), ('front', 10 ** 5 * NS, 'future'),
              ('rear', int((STAMP_LEAD_S + 0.01) * NS), 'future'),
              ('center', -10 ** 6 * NS, 'stale'), ('front', -int((STAMP_AGE_S + 0.01) * NS),
                                                   'stale'),
              ('rear', 2 ** 62, 'future'), ('center', 0, 'stale'), ('rear', -2 ** 62, 'stale'))


def _capped_child(scenario, send) -> None:
    """Run ``scenario()`` with the address space capped; send ('ok', result) or the error."""
    with open('/proc/self/statm') as statm:
        mapped = int(statm.read().split()[0]) * resource.getpagesize()
    resource.setrlimit(resource.RLIMIT_AS, (mapped + HEADROOM_BYTES, mapped + HEADROOM_BYTES))
    try:
        send.send(('ok', scenario()))
    except BaseException as exc:  # MemoryError included: reported to the test, not lost
        send.send(('error', f'{type(exc).__name__}: {exc}'))


def _run_capped(scenario, timeout_s: float = 120.0):
    """Return ``scenario()`` run in a forked child with HEADROOM_BYTES of address space."""
    ctx = multiprocessing.get_context('fork')
    receive, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_capped_child, args=(scenario, send))
    child.start()
    send.close()
    try:
        assert receive.poll(timeout_s), f'the capped child gave no answer in {timeout_s} s'
        kind, value = receive.recv()
    finally:
        child.join(10.0)
        if child.is_alive():
            child.kill()
            child.join(5.0)
    assert kind == 'ok', value
    return value


def _far_stamps_scenario() -> dict:
    """Three IMUs at 200 Hz for 2 s, 20-ms messages, with the FAR_STAMPS among them."""
    notes = []
    # A 100-Hz grid: the IMUs low-passed onto it, and no health monitor (at or below twice
    # its noise band), so no estimation worker in the child.
    inputs = MeasuredInputs(reference_params(), PipelineConfig(output_rate=100),
                            MeasuredConfig(),
                            lambda event, count=1, detail='': notes.append((event, detail)))
    assert inputs.health_config is None
    inputs.follow(EPOCH)
    injected = {10 * i + 10: bad for i, bad in enumerate(FAR_STAMPS)}    # every 0.2 s
    try:
        for k in range(100):
            stamps = EPOCH + k * 20_000_000 + np.arange(4, dtype=np.int64) * 5_000_000
            now = int(stamps[-1])
            for point in ('center', 'front', 'rear'):
                bad = injected.get(k)
                if bad is not None and bad[0] == point:
                    far = bad[1] if abs(bad[1]) >= 2 ** 62 or bad[1] == 0 else now + bad[1]
                    offered = np.insert(stamps, 2, far)
                else:
                    offered = stamps
                inputs.offer(point, offered, np.full(offered.size, tp.GRAVITY), now)
        values = {s.name: s for s in inputs.statuses(now)}['measured inputs'].values
        return {'values': values,
                'samples_out': {p: inputs.sensors[p].samples_out for p in inputs.sensors},
                'notes': [(str(e), d) for e, d in notes]}
    finally:
        inputs.close()


def test_a_stamp_far_from_the_clock_is_rejected_counted_and_allocates_nothing():
    result = _run_capped(_far_stamps_scenario)
    values = result['values']
    for point in ('center', 'front', 'rear'):
        expected = {'future': 0, 'stale': 0}
        for where, _, reason in FAR_STAMPS:
            expected[reason] += where == point
        assert values[f'{point}_rejected_future'] == expected['future'], point
        assert values[f'{point}_rejected_stale'] == expected['stale'], point
        # Nothing else refused: the far stamp did not become the sensor's latest.
        assert values[f'{point}_rejected_out_of_order'] == 0, point
        assert values[f'{point}_accepted'] == 400, point
        assert values[f'{point}_rate_hz'] == pytest.approx(200.0)
    # Every good sample reached the grid: the 100-Hz stamps from the first to the last sample,
    # 2 s (those that found the rate too, resampled once it was found).
    assert result['samples_out'] == {'center': 200, 'front': 200, 'rear': 200}
    details = [d for e, d in result['notes'] if e == 'imu_rejected_future']
    assert any("+1e+06 s from the node's clock" in d for d in details), details


def _stream(rate: float, seconds: float, start_ns: int, jitter_ns: int = 0,
            seed: int = 0) -> np.ndarray:
    """Return the stamps of an IMU at ``rate`` from ``start_ns``, jittered uniformly."""
    n = int(round(rate * seconds))
    jitter = np.random.default_rng(seed).integers(-jitter_ns, jitter_ns + 1, n) if jitter_ns \
        else 0
    return start_ns + np.round(np.arange(n) * (NS / rate)).astype(np.int64) + jitter


def _offer_as_messages(inputs, point: str, stamps: np.ndarray, per_tick_ns: int = NS // 100,
                       frames: list[str] | None = None) -> None:
    """Offer the stamps as a node's tick would: what came in each 10 ms, now = the last."""
    tick = (stamps - stamps[0]) // per_tick_ns
    for k in np.unique(tick):
        sl = np.flatnonzero(tick == k)
        inputs.offer(point, stamps[sl], np.full(sl.size, tp.GRAVITY), int(stamps[sl][-1]),
                     None if frames is None else [frames[i] for i in sl])


def test_a_rate_that_changes_after_it_was_found_is_flagged_and_found_again(make_inputs):
    inputs, events = make_inputs()
    # The centre stays at 200 Hz with ±10 % jitter: a window's median hardly moves.
    _offer_as_messages(inputs, 'center', _stream(200, 2.0, T0, jitter_ns=500_000, seed=2))
    for point, fast in (('front', 3500), ('rear', 1000)):
        first = _stream(200, 1.0, T0)
        _offer_as_messages(inputs, point, first)
        _offer_as_messages(inputs, point, _stream(fast, 1.0, int(first[-1]) + NS // 200))
    values = {s.name: s for s in inputs.statuses(T0 + 2 * NS)}['measured inputs'].values
    assert values['center_rate_changes'] == 0 and values['center_rate_hz'] == \
        pytest.approx(200, rel=0.01)
    # 3.5 kHz is out of range: flagged once, then refused as the rate, never taken as 200 Hz.
    assert values['front_rate_changes'] == 1 and math.isnan(values['front_rate_hz'])
    assert values['front_rejected_rate'] >= 3500 - 2 * 35 - 33
    # 1 kHz is in range: flagged once and found again; resampled at it from then on.
    assert values['rear_rate_changes'] == 1 and values['rear_rate_hz'] == pytest.approx(1000)
    assert values['rear_rejected_rate'] == 0
    # The grid keeps its 200 Hz from the 1-kHz samples (all but the window that found it).
    assert inputs.sensors['rear'].samples_out >= 400 - 2 * 33 // 5 - 2
    changed = [d for e, _, d in events if e is Event.IMU_RATE_CHANGED]
    assert len(changed) == 2 and '3500' in changed[0] and 'after 200.0 Hz' in changed[0]
    status = {s.name: s for s in inputs.statuses(T0 + 2 * NS)}['measured inputs']
    assert status.level == tp.WARN and 'rear 1000 Hz (rate changed x1)' in status.message


def test_a_wrong_frame_id_is_rejected_and_a_clock_gone_back_starts_a_new_sequence(make_inputs):
    inputs, events = make_inputs()
    for point in ('center', 'front', 'rear'):
        stamps = _stream(200, 1.0, T0 + 30 * NS)
        frames = [tp.IMU_FRAMES[point]] * stamps.size
        wrong = [tp.IMU_FRAMES[p] for p in tp.IMU_FRAMES if p != point] + ['', 'x' * 10000]
        for i, frame in enumerate(wrong):
            frames[50 + 20 * i] = frame
        _offer_as_messages(inputs, point, stamps, frames=frames)
        # A bag loop: the clock and the stamps go back 20 s; the sensor follows them.
        _offer_as_messages(inputs, point, stamps - 20 * NS, frames=[tp.IMU_FRAMES[point]] * 200)
    values = {s.name: s for s in inputs.statuses(T0 + 11 * NS)}['measured inputs'].values
    for point in ('center', 'front', 'rear'):
        assert values[f'{point}_rejected_frame'] == 4, point
        assert values[f'{point}_accepted'] == 2 * 200 - 4, point
        assert values[f'{point}_rejected_out_of_order'] == 0, point
    details = [d for e, _, d in events if e is Event.IMU_FRAME]
    assert any("not 'carbody_rear_imu'" in d and "'carbody_center_imu'" in d for d in details)
    assert all(len(d) < 200 for d in details)     # a long frame_id is quoted short


def _children() -> set[int]:
    """Return the pids of this process's live children (every thread's; either may end now)."""
    pids, live = set(), set()
    for task in pathlib.Path('/proc/self/task').iterdir():
        with contextlib.suppress(FileNotFoundError, ProcessLookupError):
            pids.update(int(p) for p in (task / 'children').read_text().split())
    for pid in pids:
        with contextlib.suppress(FileNotFoundError, ProcessLookupError):
            if pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0] != 'Z':
                live.add(pid)
    return live


def _stop_signals_held_off(pid: int) -> bool:
    """Return whether SIGINT and SIGTERM are blocked or ignored in process ``pid``."""
    fields = dict(line.split(':', 1) for line in
                  pathlib.Path(f'/proc/{pid}/status').read_text().splitlines())
    held = int(fields['SigBlk'], 16) | int(fields['SigIgn'], 16)
    return all(held & (1 << (sig - 1)) for sig in (signal.SIGINT, signal.SIGTERM))


def test_the_worker_never_takes_a_ctrl_c_and_close_leaves_no_process_behind(make_inputs):
    """
    A Ctrl-C to the group cannot reach the estimation worker, even in its seconds of imports.

    After close() the worker is gone; what is left is the process's resource tracker (shared
    with every pool of the process), which stop_resource_tracker() ends, as the node does
    when it exits; here in a child, since this test process's pools use it too.
    """
    before = _children()
    inputs, _ = make_inputs()
    assert inputs.health_config is not None
    inputs._start_worker()
    (worker,) = inputs.worker.processes
    assert worker.pid in _children() - before
    assert _stop_signals_held_off(worker.pid)
    inputs.close()
    assert worker.pid not in _children()
    tracker = multiprocessing.resource_tracker._resource_tracker._pid
    assert tracker not in _children() or _stop_signals_held_off(tracker)


def test_stop_resource_tracker_leaves_no_process_behind():
    """The tracker a pool's spawn starts is ended and waited for (no orphan of an executable)."""
    code = (
        'import multiprocessing, multiprocessing.resource_tracker as rt, os\n'
        'from ride_vibration.live.estimation_worker import stop_resource_tracker\n'
        'rt.ensure_running(); pid = rt._resource_tracker._pid\n'
        'stop_resource_tracker()\n'
        'print(pid, os.path.exists(f"/proc/{pid}"))\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60)
    pid, exists = done.stdout.split()
    assert done.returncode == 0 and int(pid) > 0 and exists == 'False', done.stderr


@pytest.mark.slow  # 7 s in a loaded 2-core run
def test_the_tracker_stopped_at_exit_leaves_the_pools_semaphores_to_their_owners():
    """
    The tracker stops after the process's last semaphores are finalized, not before.

    Stopped first, it unlinks them as leaked and their finalizers fail with a traceback
    (seen in a node's stderr at a stop).
    """
    code = (
        'import multiprocessing, multiprocessing.resource_tracker as rt\n'
        'from ride_vibration.live.estimation_worker import {stop}\n'
        'lock = multiprocessing.get_context("spawn").Lock()\n'
        'rt.ensure_running(); print(rt._resource_tracker._pid)\n'
        '{stop}()\n')

    def run(stop: str) -> tuple[int, str]:
        done = subprocess.run([sys.executable, '-c', code.format(stop=stop)],
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        return int(done.stdout), done.stderr
    _, err = run('stop_resource_tracker')  # the check can fail: the race, made certain
    assert 'Traceback' in err and 'leaked semaphore' in err
    pid, err = run('stop_resource_tracker_at_exit')
    assert 'Traceback' not in err and 'leaked' not in err, err
    assert not os.path.exists(f'/proc/{pid}')  # ended and waited for as the process exited
