"""
Frequency response of the carbody and its acceleration PSD (eqs 1, 2, 36-37, 41-45).

The excitation is a harmonic irregularity η = η₀cos(2πx/Λ) under the carbody centre (eq 1),
seen by the axles with the delays of eq 2; at speed V it is a harmonic of ω = 2πV/Λ. The
response factor H̄_c(x, ω) is the carbody displacement at x per unit η₀ (eq 41); the
acceleration response factor is ω²|H̄_c|, in (m/s²)/m.
"""

from __future__ import annotations

import numpy as np

from ride_vibration.errors import RideVibrationError
from ride_vibration.model import coupled
from ride_vibration.model.assembly import Subsystem, antisymmetric_system, symmetric_system
from ride_vibration.model.beam import carbody_modes
from ride_vibration.model.points import (harmonic_system_inputs, point_positions,
                                         point_weights)
from ride_vibration.params import VehicleParams
from ride_vibration.track.profile import axle_offsets


def system_transfer(system: Subsystem, omega: np.ndarray) -> np.ndarray:
    """
    Return p₁, p₂ per unit system input [η₁, η₂] at each ω, shaped (n, 2, 2).

    The solution of (K − ω²M + iωC) p = E u, through the eigenvectors of the first-order form
    (A = V Λ V⁻¹: p(ω) = V₁₂ (iω − Λ)⁻¹ V⁻¹ B), once per call, so each frequency costs a
    diagonal scaling instead of a 10×10 solve. An undamped pole hit exactly gives inf.
    """
    A, B = system.first_order()
    eigenvalues, vectors = np.linalg.eig(A)
    modal_input = np.linalg.solve(vectors, B)
    with np.errstate(divide='ignore', invalid='ignore'):
        poles = 1.0 / (1j * omega[:, None] - eigenvalues[None, :])
    return (poles[:, None, :] * vectors[None, :2]) @ modal_input


def _carbody_response(system: Subsystem, omega: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """Return p₁, p₂ for the system inputs ``inputs`` (n, 2) at each ω, shaped (n, 2)."""
    return np.einsum('fij,fj->fi', system_transfer(system, omega), inputs)


def _check(speed: float, f_hz: np.ndarray) -> np.ndarray:
    f_hz = np.atleast_1d(np.asarray(f_hz, dtype=float))
    if not np.isfinite(speed) or speed <= 0:
        raise RideVibrationError(f'speed must be a finite positive number of m/s, got {speed}')
    if f_hz.ndim != 1 or not np.all(np.isfinite(f_hz)) or np.any(f_hz <= 0):
        raise RideVibrationError('frequencies must be finite and positive (Hz)')
    return f_hz


def displacement_response(params: VehicleParams, speed: float, f_hz: np.ndarray,
                          x: np.ndarray | None = None) -> np.ndarray:
    """
    Return H̄_c(x, ω) of eq 41, complex, shaped (len(x), len(f)); m per m of η₀.

    ``x`` defaults to the centre, the front and the rear bogie (eqs 43, 44). Eq 45's ω⁴
    and the PSD follow from this; the antisymmetric part vanishes at the centre. Bogies that
    differ couple the two systems: the coupled assembly (``coupled.py``) with the delays of
    eq 2 on each axle's input.
    """
    f_hz = _check(speed, f_hz)
    x = point_positions(params) if x is None else np.atleast_1d(np.asarray(x, dtype=float))
    omega = 2 * np.pi * f_hz
    if not params.is_symmetric:
        delays = np.exp(1j * omega[:, None] * axle_offsets(params.a_c, params.a_b)[None] / speed)
        return np.einsum('fxj,fj->xf', coupled.axle_transfer(params, omega, x), delays)
    modes = carbody_modes(params)
    sym_in, anti_in = harmonic_system_inputs(params, omega, speed)
    sym = _carbody_response(symmetric_system(params), omega, sym_in)
    anti = _carbody_response(antisymmetric_system(params), omega, anti_in)
    w_sym, w_anti = point_weights(params, modes, x)
    return w_sym @ sym.T + w_anti @ anti.T


def acceleration_response(params: VehicleParams, speed: float, f_hz: np.ndarray,
                          x: np.ndarray | None = None) -> np.ndarray:
    """Return the complex acceleration response −ω²H̄_c(x, ω), (m/s²) per m of η₀."""
    omega = 2 * np.pi * _check(speed, f_hz)
    return -omega ** 2 * displacement_response(params, speed, f_hz, x)


def acceleration_psd(params: VehicleParams, speed: float, f_hz: np.ndarray, spectrum,
                     x: np.ndarray | None = None) -> np.ndarray:
    """
    Return the one-sided carbody acceleration PSD of eq 45 per Hz, (m/s²)²/Hz.

    G_ca = ω⁴ G |H̄_c|² (eq 45), with the track PSD G of eq 39-40 taken per Hz
    (``spectrum.G_f``), so that ∫ G_ca df over f ≥ 0 is the acceleration variance.
    """
    h = acceleration_response(params, speed, f_hz, x)
    return np.abs(h) ** 2 * spectrum.G_f(np.asarray(f_hz, dtype=float), speed)[None, :]


def band_rms(f_hz: np.ndarray, psd: np.ndarray, fmin: float | None = None,
             fmax: float | None = None) -> np.ndarray:
    """Return √∫ psd df over [fmin, fmax] (trapezoid rule on the given grid), per row."""
    f_hz = np.asarray(f_hz, dtype=float)
    keep = np.ones_like(f_hz, dtype=bool)
    if fmin is not None:
        keep &= f_hz >= fmin
    if fmax is not None:
        keep &= f_hz <= fmax
    if keep.sum() < 2:
        raise RideVibrationError('the r.m.s. band needs at least two frequencies')
    return np.sqrt(np.trapezoid(np.atleast_2d(psd)[:, keep], f_hz[keep], axis=-1))
