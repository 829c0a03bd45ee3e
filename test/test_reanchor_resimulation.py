"""
A re-anchored chainage in a recording: where it jumped, and the model restarted, offline.

The node jumps its chainage to a far fix from the step after the last one it computed and
restarts its model from rest there; it publishes the chainage of that last step at once, so
the recording brackets the jump. The resimulation must put the jump on that step (not
interpolate 50 m across it) and restart there, while the node's own slews and odometer
scale, which never jump, stay plain interpolation. Dead reckoning holds the last speed
stamped, as the node does.
"""

from __future__ import annotations

import numpy as np
import pytest

from ride_vibration.analysis.session import run_model, step_times
from ride_vibration.analysis.session_chainage import REANCHOR_MIN_M, chainage_at, held_speed
from ride_vibration.live.pipeline import PipelineConfig
from ride_vibration.model.statespace import BlockSimulator
from ride_vibration.params import load_params
from ride_vibration.track.profile import ProfileBuffer, axle_offsets, synthesize_profile
from ride_vibration.track.spectra import track_spectrum

RATE = 1000
V = 50.0
T0 = 1_797_409_632_397_659_021  # a wall-clock stamp: float64 of it is 256 ns coarse
N = 4000
LAST_BEFORE = 1234  # the last step before the re-anchor
JUMP_M = 50.0


def _moving() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the steps (ns), their indices and the dead-reckoned chainage at V."""
    steps = step_times(T0, N, RATE)
    k = np.arange(N)
    return steps, k, 1500.0 + V * k / RATE


def _recorded(true_s: np.ndarray, steps_ns: np.ndarray, extra: list[int]):
    """Sample a chainage as the node records it: every 50 steps, plus the given steps."""
    index = np.unique(np.r_[np.arange(20, N, 50), np.array(extra, dtype=int)])
    return steps_ns[index], true_s[index]


def test_a_bracketed_jump_lies_on_its_step_and_restarts_there():
    steps, k, dead = _moving()
    true_s = dead + np.where(k > LAST_BEFORE, JUMP_M, 0.0)
    recorded = _recorded(true_s, steps, [LAST_BEFORE, LAST_BEFORE + 10])
    stepped = chainage_at(steps, dead, recorded)
    assert stepped.restarts.tolist() == [LAST_BEFORE + 1]
    np.testing.assert_allclose(stepped.chainage_m, true_s, rtol=0, atol=1e-9)


def test_an_unbracketed_jump_is_put_after_the_sample_before_it():
    # An older recording (20 Hz only): the jump is somewhere in the 50 ms; it is put at the
    # start and the chainage there dead-reckoned back from the sample after it.
    steps, k, dead = _moving()
    true_s = dead + np.where(k > LAST_BEFORE, JUMP_M, 0.0)
    recorded = _recorded(true_s, steps, [])
    stepped = chainage_at(steps, dead, recorded)
    sample_before = 1220
    assert stepped.restarts.tolist() == [sample_before + 1]
    np.testing.assert_allclose(stepped.chainage_m[sample_before + 1:], true_s[sample_before + 1:]
                               + np.where(k[sample_before + 1:] <= LAST_BEFORE, JUMP_M, 0.0),
                               atol=1e-9)


@pytest.mark.parametrize('scale', [0.9, 1.1])
def test_slews_and_the_odometer_scale_are_not_jumps(scale):
    steps, k, dead = _moving()
    # A 5 % slew of a 20 m error, from the fix step on, and the odometer 10 % off.
    slew = np.clip((k - 500) * 0.05 * V / RATE, 0.0, 20.0)
    true_s = 1500.0 + scale * V * k / RATE + slew
    stepped = chainage_at(steps, dead, _recorded(true_s, steps, []))
    assert stepped.restarts.size == 0
    # Linear between samples 50 ms apart: off by at most Δv·Δt/4 = 2.5 m/s · 0.05 s / 4
    # where the slew starts or ends, to rounding elsewhere.
    inside = slice(20, N - 30)
    np.testing.assert_allclose(stepped.chainage_m[inside], true_s[inside], atol=0.032)


def test_a_jump_at_standstill_is_a_jump():
    steps = step_times(T0, N, RATE)
    dead = np.full(N, 1500.0)
    true_s = dead + np.where(np.arange(N) > LAST_BEFORE, 2 * REANCHOR_MIN_M, 0.0)
    stepped = chainage_at(steps, dead, _recorded(true_s, steps, [LAST_BEFORE]))
    assert stepped.restarts.tolist() == [LAST_BEFORE + 1]
    np.testing.assert_allclose(stepped.chainage_m, true_s, atol=1e-12)


def test_run_model_restarts_from_rest_where_told():
    params = load_params()
    config = PipelineConfig(model_rate=RATE, output_rate=200)
    x, z = synthesize_profile(track_spectrum('ore-poor'), 600.0, 0.25, 5, start_m=1400.0)
    buffer = ProfileBuffer()
    buffer.add(x, z)
    steps = step_times(T0, N, RATE)
    s = 1500.0 + V * np.arange(N) / RATE
    s[LAST_BEFORE + 1:] += JUMP_M
    run = run_model(params, config, steps, s, buffer, [LAST_BEFORE + 1])
    # The same by hand: one simulator up to the jump, a fresh one (from rest) after it.
    eta, _ = buffer.axle_inputs(s, axle_offsets(params.a_c, params.a_b))
    cut = LAST_BEFORE + 1
    by_hand = np.vstack([BlockSimulator(params, 1 / RATE).run(eta[:cut]),
                         BlockSimulator(params, 1 / RATE).run(eta[cut:])])[::config.decimation]
    np.testing.assert_allclose(run.accel, by_hand, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(run.stamps_ns, steps[::config.decimation])
    # Without the restart the state carried over the jump differs: the test can fail.
    carried = run_model(params, config, steps, s, buffer)
    assert np.max(np.abs(carried.accel - by_hand)) > 1e-3


def test_no_steps_no_chainage():
    stepped = chainage_at(np.zeros(0, np.int64), np.zeros(0), (np.array([T0]), np.array([5.0])))
    assert stepped.chainage_m.size == 0 and stepped.restarts.size == 0


def test_held_speed_is_the_last_one_stamped_at_or_before():
    speed_ns, speed = np.array([T0 + 10, T0 + 20]), np.array([3.0, 5.0])
    at = np.array([T0, T0 + 10, T0 + 19, T0 + 20, T0 + 99])
    assert held_speed(speed_ns, speed, at).tolist() == [0.0, 3.0, 3.0, 5.0, 5.0]
    # A recording that began after the node: the first speed holds back to its start.
    assert held_speed(speed_ns, speed, at, first_held_back=True).tolist() == [3, 3, 3, 5, 5]
    assert held_speed(np.zeros(0, np.int64), np.zeros(0), at).tolist() == [0.0] * 5
