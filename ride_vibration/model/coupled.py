"""
The coupled model of a vehicle whose front and rear bogies differ (per-bogie suspension).

With identical bogies the 22 equations split into the symmetric and antisymmetric systems of
eqs 14-33 and eq 34. When a bogie's springs or dampers differ (a worn damper sits on one
bogie) the split no longer decouples: the symmetric and antisymmetric coordinates exchange
forces through the difference. The paper does not treat this case; the code uses the
independent assembly from spring elongations (``physical.py``, the cross-check of eqs 14-33),
with each bogie's own values, rewritten in the paper's p-coordinates (``to_p_coordinates``).
Its first-order state is ordered [p⁺, ṗ⁺, p⁻, ṗ⁻, p³⁴, ṗ³⁴]: the first 40 entries mean what
the decoupled model's state means (``statespace.py``), and the last four (eq 34's relative
longitudinal wheelset motion, never excited by vertical irregularity) follow. For identical
bogies this system block-diagonalises into the decoupled one, equal to rounding (tested).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ride_vibration.model.beam import carbody_modes
from ride_vibration.model.physical import (ANTISYMMETRIC, DECOUPLED, SYMMETRIC,
                                           physical_system, to_p_coordinates)
from ride_vibration.model.points import point_weights
from ride_vibration.params import VehicleParams

N_DOF = 22
#: p-indices read by a carbody point (eq 41): z_c, T₂ (symmetric), θ_c, T₃ (antisymmetric).
CARBODY_P = (SYMMETRIC.start, SYMMETRIC.start + 1, ANTISYMMETRIC.start, ANTISYMMETRIC.start + 1)


def _state_order() -> np.ndarray:
    """Return the permutation of [p, ṗ] (22 + 22) into [p⁺, ṗ⁺, p⁻, ṗ⁻, p³⁴, ṗ³⁴]."""
    parts = []
    for block in (SYMMETRIC, ANTISYMMETRIC, DECOUPLED):
        index = np.arange(block.start, block.stop)
        parts += [index, index + N_DOF]
    return np.concatenate(parts)


def first_order(params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Return A (44×44), B (44×4) of ẋ = A x + B η, x ordered as the module says, η = η₁..η₄."""
    M, C, K, F = to_p_coordinates(physical_system(params))
    minv = np.linalg.inv(M)
    A = np.block([[np.zeros((N_DOF, N_DOF)), np.eye(N_DOF)], [-minv @ K, -minv @ C]])
    B = np.vstack([np.zeros((N_DOF, 4)), minv @ F])
    order = _state_order()
    return A[np.ix_(order, order)], B[order]


def carbody_weights(params: VehicleParams, x: np.ndarray) -> np.ndarray:
    """Return W (len(x), 22) with w(x) = W·p, eq 41, on the p-coordinates."""
    w_sym, w_anti = point_weights(params, carbody_modes(params), x)
    W = np.zeros((len(w_sym), N_DOF))
    W[:, list(CARBODY_P)] = np.hstack([w_sym, w_anti])
    return W


def output_rows(params: VehicleParams, A: np.ndarray, B: np.ndarray,
                x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return C, D of the carbody accelerations ẅ(x) = C x + D η (state of ``first_order``)."""
    W = carbody_weights(params, x)
    # p̈ of the p-coordinate i is the row of ṗ_i in the permuted state.
    rows = np.argsort(_state_order())[N_DOF + np.arange(N_DOF)]
    return W @ A[rows], W @ B[rows]


def modal_form(params: VehicleParams,
               x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return Λ (44,), W V₁ (len(x), 44) and V⁻¹ B (44, 4): w(ω) = W V₁ (iω − Λ)⁻¹ V⁻¹ B η.

    The 44-state first-order form decomposed (as ``response.system_transfer``): the carbody
    displacement at ``x`` per unit harmonic input at each axle is a sum over the modes.
    """
    A, B = first_order(params)
    eigenvalues, vectors = np.linalg.eig(A)
    modal_input = np.linalg.solve(vectors, B)
    W = carbody_weights(params, x)
    positions = np.argsort(_state_order())[:N_DOF]   # where each p sits in the state
    return eigenvalues, W @ vectors[positions], modal_input


def axle_transfer_function(params: VehicleParams,
                           x: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """
    Return ω -> the carbody displacement at ``x`` per unit harmonic input at each axle.

    The model is decomposed once (:func:`modal_form`), so that callers evaluating many
    frequency grids (one per speed) pay only the diagonal scaling; each call returns shape
    (n_f, n_x, 4).
    """
    eigenvalues, shapes, modal_input = modal_form(params, x)

    def transfer(omega: np.ndarray) -> np.ndarray:
        with np.errstate(divide='ignore', invalid='ignore'):
            poles = 1.0 / (1j * np.asarray(omega)[:, None] - eigenvalues[None, :])
        return (poles[:, None, :] * shapes[None]) @ modal_input

    return transfer


def axle_transfer(params: VehicleParams, omega: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Return the carbody displacement at ``x`` per unit input at each axle, (n_f, n_x, 4)."""
    return axle_transfer_function(params, x)(omega)
