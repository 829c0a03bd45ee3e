"""
Position fixes in the node's pipeline: slew without an excitation jump, re-anchor, reject.

The excitation the model sees is checked against η read off the profile at the chainage
that the pipeline reports, so a jump of the chainage would show as a step of η.
"""

from __future__ import annotations

import numpy as np
import pytest

from ride_vibration.events import Event
from ride_vibration.live.pipeline import Pipeline, PipelineConfig
from ride_vibration.params import load_params
from ride_vibration.topics import OK, WARN
from ride_vibration.track.profile import synthesize_profile
from ride_vibration.track.spectra import track_spectrum
from ride_vibration.units import NS

V = 50.0
T0 = 10 * NS
TICK = 10 * NS // 1000      # 100 Hz


@pytest.fixture()
def pipeline():
    x, z = synthesize_profile(track_spectrum('ore-poor'), 3000.0, 0.25, 4, start_m=-50.0)
    p = Pipeline(load_params(), PipelineConfig())
    p.offer_profile(x, z, T0)
    p.offer_speed(T0, V, T0)
    return p


def _run(p: Pipeline, seconds: float, start_ns: int) -> tuple[int, list]:
    now, chain = start_ns, []
    for _ in range(int(seconds * NS / TICK)):
        now += TICK
        p.offer_speed(now, V, now)
        p.advance(now)
        chain.append(p.last_step_chainage())
    return now, chain


def _status(p: Pipeline, now: int):
    return {h.name: h for h in p.health(now)}['chainage']


def test_small_error_is_slewed_without_a_jump(pipeline):
    now, _ = _run(pipeline, 2.0, T0)
    before = _status(pipeline, now)
    assert before.level == OK and 'dead reckoning' in before.message
    start = pipeline.last_step_chainage()[1]
    assert pipeline.offer_fix(now, start + 5.0, now) is None
    now, chain = _run(pipeline, 4.0, now)
    s = np.array([start] + [c[1] for c in chain])
    step = np.diff(s)
    # 0.5 m per 10 ms tick at 50 m/s, plus at most 5 % while the 5 m slew runs: no jump.
    assert step.max() <= 0.5 * 1.05 + 1e-9 and step.min() >= 0.5 - 1e-9
    assert s[-1] - s[0] == pytest.approx(V * (len(s) - 1) * TICK / NS + 5.0, abs=1e-6)
    status = _status(pipeline, now)
    assert status.level == OK
    assert float(status.values['last_correction_m']) == pytest.approx(5.0, abs=0.05)
    assert status.values['last_fix_action'] == 'slewed'
    assert status.values['last_fix_age_s'] == pytest.approx(4.0, abs=0.02)
    assert pipeline.counts['fix_slewed'] == 1


def test_large_error_reanchors_with_a_flag_and_absurd_is_rejected(pipeline):
    now, _ = _run(pipeline, 2.0, T0)
    here = pipeline.last_step_chainage()[1]
    assert pipeline.offer_fix(now, here - 50.0, now) is None
    assert pipeline.counts[Event.FIX_REANCHORED] == 1
    assert 're-anchored' in pipeline.last_reset
    assert pipeline.chainage == pytest.approx(here - 50.0, abs=0.6)
    assert pipeline.offer_fix(now, here + 1e6, now) is Event.FIX_ABSURD
    assert pipeline.offer_fix(now, float('nan'), now) is Event.FIX_NON_FINITE
    status = _status(pipeline, now)
    assert status.level == WARN and 're-anchored' in status.message
    assert status.values['rejected_absurd'] == 1 and status.values['rejected_non_finite'] == 1
    notices = {n.event for n in pipeline.take_notices()}
    assert {Event.FIX_REANCHORED, Event.FIX_ABSURD} <= notices
    # The model keeps running after the restart, from the new chainage.
    now, chain = _run(pipeline, 1.0, now)
    assert chain[-1][1] == pytest.approx(here - 50.0 + V * 1.0, abs=1.0)


@pytest.mark.slow  # 20 s in a loaded 2-core run
def test_fast_speed_sensor_with_fixes_every_km_through_the_pipeline():
    """The node's pipeline, fed a speed 1 % fast and a true fix every km, stays within 0.5 m."""
    p = Pipeline(load_params(), PipelineConfig(chainage_origin=0.0))
    now, true_x, next_fix, fixes, errors = T0, 0.0, 1000.0, 0, []
    p.offer_speed(now, 1.01 * V, now)
    for tick in range(int(100.0 * NS / TICK)):        # 100 s at 50 m/s: 5 km
        now += TICK
        p.offer_speed(now, 1.01 * V, now)
        p.advance(now)
        # The true run at the model time of the last step (the model started at T0 + TICK).
        true_x = V * (p.last_step_chainage()[0] - (T0 + TICK)) / NS
        if true_x >= next_fix:
            assert p.offer_fix(p.last_step_chainage()[0], true_x, now) is None
            fixes, next_fix, settle = fixes + 1, next_fix + 1000.0, tick + 1000  # 10 s
        elif fixes and tick >= settle:
            errors.append(abs(p.last_step_chainage()[1] - true_x))
    assert fixes >= 4 and p.counts['fix_slewed'] == fixes
    assert max(errors) < 0.5
    assert {h.name: h for h in p.health(now)}['chainage'].values['odometer_scale'] == \
        pytest.approx(1 / 1.01, rel=1e-4)


@pytest.mark.parametrize('x', [1e308, 5e6, -5e6])
def test_a_first_fix_before_the_first_speed_far_off_is_rejected_and_sets_nothing(x):
    """The first fix meets the bound of every later one: fix_reanchor_max from the origin."""
    xs, zs = synthesize_profile(track_spectrum('ore-poor'), 3000.0, 0.25, 4, start_m=-50.0)
    p = Pipeline(load_params(), PipelineConfig())
    p.offer_profile(xs, zs, T0)
    assert p.offer_fix(T0, x, T0) is Event.FIX_ABSURD
    status = _status(p, T0)
    assert status.level == WARN and 'rejected absurd x1' in status.message
    assert status.values['rejected_absurd'] == 1 and status.values['fixes_anchored'] == 0
    assert len(status.message) < 200                 # 1e308 is not written out in full
    p.offer_speed(T0, V, T0)
    now, chain = _run(p, 2.0, T0)
    # The train runs from the origin on the profile: excitation, not zeros.
    assert chain[-1][1] == pytest.approx(V * 2.0, abs=1.0)
    assert {h.name: h for h in p.health(now)}['track profile input'].level == OK
    block = p.advance(now + TICK)
    assert block.covered.all() and np.abs(block.accel).max() > 0
    notices = [n for n in p.take_notices() if n.event is Event.FIX_ABSURD]
    assert notices and len(notices[0].text()) < 200
    here = p.last_step_chainage()[1]
    assert p.offer_fix(now, here + 3.0, now) is None and p.counts['fix_slewed'] == 1
