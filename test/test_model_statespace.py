"""
The discrete state space: exact ZOH, streaming equals block, long-run stability, damping.

Checks of ``ride_vibration.model.statespace`` at the node's rate (1 kHz) that need no
frequency-domain theory: discretise() against independent formulas, the StreamingStepper
against the BlockSimulator sample by sample, 10⁷-step runs, and set_damping mid-run.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from ride_vibration.model.statespace import (POINTS, BlockSimulator, StreamingStepper,
                                             continuous_model, discretise)
from ride_vibration.params import reference_params
from ride_vibration.track.profile import axle_offsets, synthesize_profile
from ride_vibration.track.spectra import track_spectrum

DT = 1.0e-3                 # s, 1 kHz
SPEED = 200 / 3.6           # m/s
ONE_MILLION = 1_000_000


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    """Return max |a − b| / max |b|."""
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.mark.parametrize('dt', [1.0e-4, 1.0e-3, 1.0e-2, 0.1])
def test_discretise_is_the_exact_zero_order_hold(dt):
    """
    Ad, Bd equal scipy's cont2discrete (zoh), V·e^{Λdt}·V⁻¹ and A⁻¹(Ad − I)B to rounding.

    cont2discrete exponentiates the same augmented matrix, so it checks the bookkeeping; the
    eigen-decomposition (eigenvector condition ≈ 5×10³) and the identity
    Bd = ∫₀^dt e^{Aτ} dτ·B = A⁻¹(Ad − I)B (A is invertible: no rigid mode) check the result
    by other routes. C and D are not changed by a ZOH.
    """
    model = continuous_model(reference_params())
    discrete = discretise(model, dt)
    Ad, Bd, Cd, Dd, dt_out = scipy.signal.cont2discrete(
        (model.A, model.B, model.C, model.D), dt, method='zoh')
    assert dt_out == dt and discrete.dt == dt
    assert _relative(discrete.Ad, Ad) < 1e-12
    assert _relative(discrete.Bd, Bd) < 1e-12
    np.testing.assert_array_equal(discrete.C, Cd)
    np.testing.assert_array_equal(discrete.D, Dd)

    eigenvalues, vectors = np.linalg.eig(model.A)
    Ad_modal = (vectors * np.exp(eigenvalues * dt)) @ np.linalg.inv(vectors)
    assert np.abs(Ad_modal.imag).max() < 1e-10
    assert _relative(discrete.Ad, Ad_modal.real) < 1e-10
    Bd_integral = np.linalg.solve(model.A, (discrete.Ad - np.eye(len(model.A))) @ model.B)
    assert _relative(discrete.Bd, Bd_integral) < 1e-10


def test_streaming_stepper_equals_block_simulator_fed_in_irregular_pieces():
    """
    24 000 random samples: stepper and block runs agree to 1e-9, and so do their states.

    Both start from the same random nonzero state. The block simulator (block 64) gets
    pieces of 0, 1, 63, 64, 65, 127, 1000, … samples, so whole blocks, remainders and empty
    calls all carry the state; the stepper alternates step() and step_block().
    """
    params = reference_params()
    rng = np.random.default_rng(11)
    n = 24_000
    eta = rng.normal(scale=2e-3, size=(n, 4))
    x0 = rng.normal(scale=1e-3, size=40)

    stepper = StreamingStepper(params, DT)
    stepper.state = x0
    y_step = np.vstack([stepper.step(eta[k]) for k in range(500)]
                       + [stepper.step_block(eta[500:])])

    block = BlockSimulator(params, DT, block=64)
    block.state = x0
    sizes = [0, 1, 63, 64, 65, 0, 127, 1, 1, 1000, 129, 3, 0, 5000, 191, 2, 7777]
    sizes.append(n - sum(sizes))
    assert sizes[-1] > 64 and sizes[-1] % 64
    pieces, at = [], 0
    for size in sizes:
        out = block.run(eta[at:at + size])
        assert out.shape == (size, 3)
        pieces.append(out)
        at += size
    y_block = np.vstack(pieces)

    assert at == n and y_step.shape == y_block.shape == (n, 3)
    for k, point in enumerate(POINTS):
        error = _relative(y_step[:, k], y_block[:, k])
        assert error < 1e-9, f'{point}: stepper vs block {error:.2e}'
    assert _relative(stepper.state, block.state) < 1e-9


def _impulse_responses(params, n: int) -> np.ndarray:
    """Return h[j, k, i]: output i at step k after a unit input on axle j at step 0."""
    sim = BlockSimulator(params, DT)
    u = np.zeros((4 * n, 4))
    u[np.arange(4) * n, np.arange(4)] = 1.0
    return sim.run(u).reshape(4, n, 3)


@pytest.mark.slow  # 8 s in a loaded 2-core run
def test_ten_million_forced_steps_stay_bounded_and_stationary():
    """
    10⁷ steps (2.8 h) of bounded random input: finite, BIBO-bounded, stationary r.m.s.

    The spectral radius of Ad is < 1 and equals e^{max Re λ(A)·dt} (the carbody bounce pole,
    −0.662 1/s): 0.999338. The input is uniform on ±1 mm, independent per axle and sample, in
    pieces of 10⁶. Bounds: |y_i| ≤ max|u|·Σ_j Σ_k |h_ij[k]| (ℓ1 norm of the impulse response)
    at every sample; the r.m.s. of each 10⁶-sample window equals the white-input value
    σ_u·‖h_i‖₂ (σ_u² = a²/3) within 5 % (measured scatter ≈ 1 % at the centre), for the second
    and the last window alike, and those two agree within 5 %.
    """
    params = reference_params()
    model = continuous_model(params)
    radius = np.abs(np.linalg.eigvals(discretise(model, DT).Ad)).max()
    slowest = np.linalg.eigvals(model.A).real.max()
    assert radius < 1.0
    # Eigenvalues of a non-normal matrix: error ≈ cond(eigenvectors)·eps, not eps.
    assert radius == pytest.approx(np.exp(slowest * DT), rel=1e-9)
    assert radius == pytest.approx(0.999338, abs=1e-6)

    h = _impulse_responses(params, 60_000)        # tail below 1e-19 of the peak at 60 s
    assert np.abs(h[:, -1000:]).max() < 1e-15 * np.abs(h).max()
    amplitude = 1.0e-3
    bound = amplitude * np.abs(h).sum(axis=(0, 1))
    rms_expected = amplitude / np.sqrt(3) * np.sqrt((h ** 2).sum(axis=(0, 1)))

    sim = BlockSimulator(params, DT)
    rng = np.random.default_rng(5)
    peak = np.zeros(3)
    window_rms = []
    for _ in range(10):
        y = sim.run(rng.uniform(-amplitude, amplitude, size=(ONE_MILLION, 4)))
        assert np.all(np.isfinite(y))
        peak = np.maximum(peak, np.abs(y).max(axis=0))
        window_rms.append(np.sqrt(np.mean(y ** 2, axis=0)))
    assert np.all(np.isfinite(sim.state))
    np.testing.assert_array_less(peak, bound)
    early, late = window_rms[1], window_rms[-1]       # samples 1-2 M (after start-up), 9-10 M
    np.testing.assert_allclose(early, rms_expected, rtol=0.05)
    np.testing.assert_allclose(late, rms_expected, rtol=0.05)
    np.testing.assert_allclose(late, early, rtol=0.05)


def _free_decay(pieces: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return x0, the first 10⁶ outputs, the last 10⁶ and the state after pieces × 10⁶ steps."""
    sim = BlockSimulator(reference_params(), DT)
    x0 = np.random.default_rng(3).normal(scale=1e-2, size=40)
    sim.state = x0
    zeros = np.zeros((ONE_MILLION, 4))
    first = y = sim.run(zeros)
    for _ in range(pieces - 1):
        y = sim.run(zeros)
        assert np.all(np.isfinite(y))
    return x0, first, y, sim.state


def test_free_decay_follows_the_slowest_pole_for_a_million_steps():
    """
    From a nonzero state, 10⁶ zero-input steps decay at the slowest pole's rate.

    Between 50 s and 450 s only the carbody bounce pair (−0.662 ± 7.34i 1/s) is left: the
    peak output of 10 s windows falls at that rate within 0.5 %. After 10⁶ steps (1000 s,
    e^−662) the state is below 1e-280 of its start, and it is exactly zero rather than
    subnormal: the simulator flushes negligible states (statespace.NEGLIGIBLE), since
    subnormal arithmetic would slow every later step several times.
    """
    slowest = np.linalg.eigvals(continuous_model(reference_params()).A).real.max()
    x0, first, _, state = _free_decay(1)

    def window_peak(t0: float) -> float:
        return np.abs(first[int(t0 / DT):int((t0 + 10.0) / DT)]).max()

    rate = np.log(window_peak(450.0) / window_peak(50.0)) / 400.0
    assert rate == pytest.approx(slowest, rel=5e-3)
    assert np.all(np.isfinite(first))
    assert np.abs(state).max() < 1e-280 * np.abs(x0).max()
    assert not np.any((state != 0) & (np.abs(state) < np.finfo(float).tiny)), 'subnormal'


@pytest.mark.slow  # 13 s in a loaded 2-core run
def test_ten_million_steps_of_free_decay_end_at_rest():
    """
    From a nonzero state, 10⁷ zero-input steps (2.8 h) end exactly at rest, finite.

    Without the flush of negligible states the recursion would sink into subnormal numbers
    after ~1.1×10⁶ steps (several times slower, stuck near 1e-322).
    """
    x0, first, last, state = _free_decay(10)
    assert np.all(np.isfinite(state))
    assert np.abs(state).max() < 1e-300 * np.abs(x0).max()
    assert np.abs(last).max() < 1e-300 * np.abs(first).max()


def test_streaming_stepper_flushes_negligible_state_to_zero():
    """The node's stepper also never goes subnormal while it idles at zero excitation."""
    stepper = StreamingStepper(reference_params(), DT)
    stepper.state = np.full(40, 1e-205)
    for _ in range(3 * 4096):
        stepper.step(np.zeros(4))
    assert np.all(stepper.state == 0.0)


def _ore_axle_inputs(params, n: int, seed: int) -> np.ndarray:
    """Return (n, 4) axle inputs of an 'ore-good' profile at 200 km/h, 1 kHz (eq 2)."""
    offsets = axle_offsets(params.a_c, params.a_b)
    chainage, eta = synthesize_profile(track_spectrum('ore-good'),
                                       SPEED * n * DT + offsets.max() - offsets.min() + 2.0,
                                       0.05, seed, start_m=offsets.min() - 1.0)
    s = SPEED * DT * np.arange(n)
    return np.column_stack([np.interp(s + d, chainage, eta) for d in offsets])


def _envelope(y_old: np.ndarray, y_new: np.ndarray) -> np.ndarray:
    """Return the larger of the two steady responses' peaks per point over the window."""
    return np.maximum(np.abs(y_old).max(axis=0), np.abs(y_new).max(axis=0))


SWITCH_WINDOW = 2000        # 2 s after the change


@pytest.mark.parametrize('new_damping', [(0.44, 0.24), (0.11, 0.06)],
                         ids=['doubled', 'halved'])
def test_set_damping_keeps_the_state_and_continues_without_a_spike(new_damping):
    """
    Mid-run set_damping keeps x, continues as a fresh model from x, and does not spike.

    After 40 s over an ORE track with the reference damping (ζ_b 0.22, ζ_c 0.12) the damping
    changes. The state is unchanged (bit for bit), and the next 20 s equal, bit for bit, a
    new StreamingStepper with the new damping whose state was set to that x. No spike: in
    the 2 s after the change the output stays within 5 % of the larger of the steady
    responses of the old and the new damping over the same 2 s (measured ≤ 0.94 of it; the
    acceleration does jump by (C_new − C_old)·x as the damper force law changes, but within
    the envelope). It then converges to the new steady response: the difference in the last
    2 s is below 1 % of that in the first 2 s.
    """
    params = reference_params()
    zeta_b, zeta_c = new_damping
    changed = params.with_damping(zeta_b=zeta_b, zeta_c=zeta_c)
    n, switch = 60_000, 40_000
    u = _ore_axle_inputs(params, n, seed=7)
    y_old = BlockSimulator(params, DT).run(u)
    y_new = BlockSimulator(changed, DT).run(u)

    stepper = StreamingStepper(params, DT)
    before_switch = stepper.step_block(u[:switch])
    x_switch = stepper.state
    stepper.set_damping(zeta_b, zeta_c)
    np.testing.assert_array_equal(stepper.state, x_switch)
    assert stepper.params.zeta_b == pytest.approx(zeta_b)
    assert stepper.params.zeta_c == pytest.approx(zeta_c)
    after_switch = stepper.step_block(u[switch:])

    fresh = StreamingStepper(changed, DT)
    fresh.state = x_switch
    np.testing.assert_array_equal(after_switch, fresh.step_block(u[switch:]))
    np.testing.assert_array_equal(stepper.state, fresh.state)
    assert _relative(before_switch, y_old[:switch]) < 1e-9

    window = slice(switch, switch + SWITCH_WINDOW)
    envelope = _envelope(y_old[window], y_new[window])
    ratio = np.abs(after_switch[:SWITCH_WINDOW]).max(axis=0) / envelope
    np.testing.assert_array_less(ratio, 1.05)

    first = np.abs(after_switch[:SWITCH_WINDOW] - y_new[window]).max()
    last = np.abs(after_switch[-SWITCH_WINDOW:] - y_new[-SWITCH_WINDOW:]).max()
    assert last < 0.01 * first


def test_the_spike_envelope_detects_a_lost_state():
    """
    The no-spike criterion has teeth: a switch that loses the state overshoots it.

    Restarting the doubled-damping model from rest at the change (what a set_damping that
    rebuilt the stepper would do) exceeds the envelope of the steady responses by > 30 % at
    every point (measured 1.6-1.9×): the track is 0.1 m/s² of k_H·η away from equilibrium.
    """
    params = reference_params()
    changed = params.with_damping(zeta_b=0.44, zeta_c=0.24)
    n, switch = 60_000, 40_000
    u = _ore_axle_inputs(params, n, seed=7)
    window = slice(switch, switch + SWITCH_WINDOW)
    envelope = _envelope(BlockSimulator(params, DT).run(u)[window],
                         BlockSimulator(changed, DT).run(u)[window])
    from_rest = BlockSimulator(changed, DT).run(u[window])
    assert np.all(np.abs(from_rest).max(axis=0) > 1.3 * envelope)
