"""
Time-domain simulation against the frequency domain (issue 2; eqs 2, 41-45).

The discrete state space (exact ZOH, ``statespace.py``) and the frequency response
(``response.py``) share the system matrices but not the excitation: the simulation feeds the
four axles the profile at s + d_j (eq 2, ``axle_offsets``), the frequency domain uses the
closed-form system inputs of eqs 36-37. Both must give one carbody response.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from ride_vibration.model.response import acceleration_psd, acceleration_response, band_rms
from ride_vibration.model.statespace import POINTS, BlockSimulator
from ride_vibration.params import reference_params
from ride_vibration.track.profile import axle_offsets, synthesize_profile
from ride_vibration.track.spectra import track_spectrum

SPEED = 200 / 3.6           # m/s
DT = 1.0e-3                 # s, 1 kHz
# The slowest pole (carbody bounce) decays at 0.662 1/s: after 30 s a start-up transient is
# down by e^-19.9 = 2e-9.
SETTLE_S = 30.0


def _axle_inputs(chainage: np.ndarray, eta: np.ndarray, n: int, offsets: np.ndarray,
                 start: float = 0.0) -> np.ndarray:
    """Return the (n, 4) axle inputs: the profile at s_k + d_j, s_k = start + V·k·dt."""
    s = start + SPEED * DT * np.arange(n)
    return np.column_stack([np.interp(s + d, chainage, eta) for d in offsets])


def _band_powers(f: np.ndarray, psd: np.ndarray, edges: np.ndarray,
                 theory) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (estimate, theory) band powers, (bands, 3), over the Welch bins of each band.

    A band is the Welch bins whose centres lie in [lo, hi); the estimate sums them (× Δf),
    the theory integrates over exactly their cells [f_first − Δf/2, f_last + Δf/2] on a grid
    of 64 points a bin, so the two cover the same frequencies.
    """
    df = f[1] - f[0]
    estimate, exact = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        bins = (f >= lo) & (f < hi)
        assert bins.sum() >= 3, 'band narrower than the Welch resolution'
        grid = np.linspace(f[bins][0] - df / 2, f[bins][-1] + df / 2, 64 * bins.sum() + 1)
        estimate.append(psd[bins].sum(axis=0) * df)
        exact.append(np.trapezoid(theory(grid), grid, axis=1))
    return np.array(estimate), np.array(exact)


@pytest.mark.slow  # 7 s in a loaded 2-core run
def test_simulated_psd_on_ore_track_matches_eq45_in_sixth_octave_bands():
    """
    A seeded 1000 s run over an ORE 'ore-good' track at 200 km/h reproduces eq 45.

    Simulation: BlockSimulator at 1 kHz, axle j fed η(s_k + d_j) by np.interp of a 0.05 m
    profile (wavelengths 0.5-200 m, i.e. 0.28-111 Hz: the whole 0.5-20 Hz band is excited;
    linear interpolation attenuates 20 Hz (Λ = 2.8 m) by 0.005 dB, the ZOH by 0.006 dB).
    The first 30 s are discarded.

    Why bands, not bins: at the centre the geometric filter of the bogie distance
    (cos(ωa_c/V) = 0 at 1.462 Hz) makes a notch whose theoretical PSD drops by 2×10⁵ within
    ±0.1 Hz (±7 Welch bins); a Hann-windowed estimate leaks the neighbours' power into it
    (first side lobe −31 dB), so bin ratios there measure the window, not the model. Power
    is conserved by the window, so band powers (1/6-octave, 32 bands over 0.5-20 Hz, each
    compared over exactly the same Welch bins) compare the model and nothing else.

    Scatter: Welch with nperseg 2¹⁶ (Δf = 0.0153 Hz, 29 half-overlapping segments). For a
    Gaussian process a band of width B over T = 1000 s has a relative standard error
    ≈ 1/√(B·T): 0.13 (0.56 dB) for the narrowest band (0.061 Hz at 0.5 Hz), under 0.2 dB
    above 3 Hz. The harmonic-superposition profile has deterministic line amplitudes (random
    phases only), and over seeds 0-19 the per-band standard deviation was ≤ 0.23 dB (lowest
    band), the worst band of any seed 0.56 dB, the 0.5-20 Hz r.m.s. within 1.4 % (σ 0.65 %):
    ±1.5 dB and 5 % are > 6σ away. This seed: worst band 0.53 dB, r.m.s. within 0.2 %.
    """
    params = reference_params()
    spectrum = track_spectrum('ore-good')
    offsets = axle_offsets(params.a_c, params.a_b)
    record_s = 1000.0
    n = int(round((SETTLE_S + record_s) / DT))
    start = offsets.min() - 1.0
    chainage, eta = synthesize_profile(
        spectrum, SPEED * n * DT + offsets.max() - offsets.min() + 2.0, 0.05, seed=2024,
        start_m=start)
    u = _axle_inputs(chainage, eta, n, offsets)
    y = BlockSimulator(params, DT).run(u)[int(round(SETTLE_S / DT)):]
    assert np.all(np.isfinite(y))

    f, psd = scipy.signal.welch(y, fs=1 / DT, nperseg=2 ** 16, axis=0)   # one-sided, density

    def theory(grid):
        return acceleration_psd(params, SPEED, grid, spectrum)

    edges = np.geomspace(0.5, 20.0, 33)
    estimate, exact = _band_powers(f, psd, edges, theory)
    error_db = 10 * np.log10(estimate / exact)
    worst = np.abs(error_db).max(axis=0)
    for point, err in zip(POINTS, worst):
        assert err < 1.5, f'{point}: worst 1/6-octave band error {err:.2f} dB'

    # The criterion can fail: with damping the front and rear PSDs differ by more than the
    # tolerance in some bands, so an axle-order or running-direction error would not pass.
    assert np.abs(10 * np.log10(exact[:, 1] / exact[:, 2])).max() > 3.0

    grid = np.linspace(0.5, 20.0, 200_001)
    rms_theory = band_rms(grid, theory(grid), 0.5, 20.0)
    band = (f >= 0.5) & (f <= 20.0)
    rms_sim = np.sqrt(np.trapezoid(psd[band], f[band], axis=0))
    np.testing.assert_allclose(rms_sim, rms_theory, rtol=0.05)


HARMONIC_CASES = {
    'low bounce 1.17 Hz': 1.17,
    'centre filter notch V/(4a_c)': None,       # cos(ωa_c/V) = 0: η₁⁺ vanishes
    'bending 8.2 Hz': 8.2,
    '15 Hz': 15.0,
}


@pytest.mark.parametrize('case', list(HARMONIC_CASES))
def test_harmonic_irregularity_reaches_the_steady_state_of_the_frequency_response(case):
    """
    η₀cos(2πx/Λ) at 200 km/h gives, after 30 s, |acceleration_response|·η₀ and its phase.

    The last whole periods in ≥ 10 s are fitted by least squares with cos(ωt), sin(ωt),
    t = k·dt; Z = a − ib is then the complex amplitude of y = Re(Z e^{iωt}). The ZOH holds
    each input sample for one step, which delays the input fundamental by dt/2 and scales it
    by sinc(f·dt) (y[k] is the state before input k): Z = H·η₀·sinc(f dt)·e^{−iω dt/2} up to
    the aliased images, which the carbody does not pass. The amplitude must match |H|·η₀
    within 0.5 % (the sinc alone is 0.04 % at 15 Hz), the phase after the half-sample delay
    within 0.01° (the delay is 2.7° at 15 Hz), and the fit residual must be nil: the response
    is a pure harmonic at the forcing frequency.
    """
    params = reference_params()
    f_hz = HARMONIC_CASES[case] or SPEED / (4 * params.a_c)
    wavelength = SPEED / f_hz
    eta0 = 5.0e-3
    omega = 2 * np.pi * f_hz
    offsets = axle_offsets(params.a_c, params.a_b)
    n = int(round((SETTLE_S + 12.0) / DT))
    s = SPEED * DT * np.arange(n)
    u = eta0 * np.cos(2 * np.pi * (s[:, None] + offsets[None, :]) / wavelength)
    y = BlockSimulator(params, DT).run(u)

    periods = int(np.ceil(10.0 * f_hz))
    m = int(round(periods / (f_hz * DT)))
    t = DT * np.arange(n - m, n)
    basis = np.column_stack([np.cos(omega * t), np.sin(omega * t)])
    coef, *_ = np.linalg.lstsq(basis, y[-m:], rcond=None)
    fitted = coef[0] - 1j * coef[1]
    residual = np.abs(y[-m:] - basis @ coef).max(axis=0) / np.abs(fitted)
    assert np.all(residual < 1e-6), f'not a steady harmonic: residual {residual}'

    expected = acceleration_response(params, SPEED, np.array([f_hz]))[:, 0] * eta0
    amplitude_error = np.abs(fitted) / np.abs(expected) - 1
    phase_error_deg = np.degrees(np.angle(fitted / expected * np.exp(1j * omega * DT / 2)))
    for k, point in enumerate(POINTS):
        assert abs(amplitude_error[k]) < 5e-3, \
            f'{point}: amplitude error {amplitude_error[k]:.2e} at {f_hz:.3f} Hz'
        assert abs(phase_error_deg[k]) < 0.01, \
            f'{point}: phase error {phase_error_deg[k]:.4f}° after the dt/2 delay'
    zoh = np.sinc(f_hz * DT) * np.exp(-1j * omega * DT / 2)
    np.testing.assert_array_less(np.abs(fitted - expected * zoh) / np.abs(expected), 2e-4)
