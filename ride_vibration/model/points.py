"""
Where the model meets the world: axle inputs in, carbody points out (eqs 2, 36-37, 41-44).

The four axle irregularities η₁…η₄ (axle 1 leads; eq 2 positions) combine into the two inputs
of each system (eqs 36-37, with model-notes' label swap: η₁⁺, η₂⁺ drive the symmetric
system), and a carbody point x reads w(x) = z_c + (L/2 − x)θ_c + X₂(x)T₂ + X₃(x)T₃ (eq 41).
"""

from __future__ import annotations

import numpy as np

from ride_vibration.model.beam import CarbodyModes
from ride_vibration.params import VehicleParams

#: Rows [η₁⁺, η₂⁺] (symmetric) and [η₁⁻, η₂⁻] (antisymmetric) from [η₁, η₂, η₃, η₄].
SYMMETRIC_INPUTS = np.array([[1, 1, 1, 1], [1, -1, -1, 1]], dtype=float) / 4    # eqs 36, 37
ANTISYMMETRIC_INPUTS = np.array([[1, 1, -1, -1], [1, -1, 1, -1]], dtype=float) / 4


def point_positions(params: VehicleParams) -> np.ndarray:
    """Return x of the centre, above the front bogie (l1) and the rear bogie (l2), in m."""
    return np.array([params.L / 2, params.L / 2 - params.a_c, params.L / 2 + params.a_c])


def point_weights(params: VehicleParams, modes: CarbodyModes,
                  x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the weights of (p₁⁺, p₂⁺) and (p₁⁻, p₂⁻) in w(x), eq 41, each shaped (n, 2).

    Symmetric: w = z_c + X₂(x)T₂; antisymmetric: w = (L/2 − x)θ_c + X₃(x)T₃. At the centre
    X₃(L/2) = 0 (eq 43); above the bogies the lever arm is ±a_c (eq 44).
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    if np.any(x < 0) or np.any(x > params.L):
        raise ValueError(f'carbody positions must lie in 0..L = {params.L} m, got {x}')
    sym = np.column_stack([np.ones_like(x), modes.symmetric.shape(x)])
    anti = np.column_stack([params.L / 2 - x, modes.antisymmetric.shape(x)])
    return sym, anti


def harmonic_system_inputs(params: VehicleParams, omega: np.ndarray,
                           speed: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the complex system inputs for a unit harmonic η = e^{iωt} under the centre.

    By eq 2 axle j sees e^{iω(t + d_j/V)}, d = (a_c ± a_b, −a_c ± a_b); eqs 36-37 give
    η₁⁺ = cos(ωa_c/V)cos(ωa_b/V), η₂⁺ = −sin(ωa_c/V)sin(ωa_b/V),
    η₁⁻ = i sin(ωa_c/V)cos(ωa_b/V), η₂⁻ = i cos(ωa_c/V)sin(ωa_b/V). Shapes (n, 2).
    """
    wc = np.asarray(omega, dtype=float) * params.a_c / speed
    wb = np.asarray(omega, dtype=float) * params.a_b / speed
    sym = np.column_stack([np.cos(wc) * np.cos(wb), -np.sin(wc) * np.sin(wb)])
    anti = 1j * np.column_stack([np.sin(wc) * np.cos(wb), np.cos(wc) * np.sin(wb)])
    return sym.astype(complex), anti
