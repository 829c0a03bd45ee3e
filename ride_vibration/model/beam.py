"""
Carbody bending: free-free Euler-Bernoulli beam modes (paper eqs 3-6 and 35).

The carbody coordinate x runs from the front end (x = 0) to the rear (x = L). Mode shapes are
eq 5 exactly, not normalised; physical results do not depend on the normalisation, but the
modal masses and the coupling coefficients ε±, λ± of eqs 14-33 do (docs/model-notes.md).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.polynomial.legendre import leggauss

from ride_vibration.params import VehicleParams

#: β_n·L of the free-free beam, cos(βL)·cosh(βL) = 1: n = 2 symmetric, n = 3 antisymmetric.
BETA_L = {2: 4.730040744862704, 3: 7.853204624095838}

_GAUSS_X, _GAUSS_W = leggauss(64)


def mode_shape(n: int, beta: float, L: float, x: np.ndarray, derivative: int = 0) -> np.ndarray:
    """
    Return X_n(x) of eq 5, or its first or second derivative in x.

    X_n = sin βx + sinh βx − r (cos βx + cosh βx), r = (sin βL − sinh βL)/(cos βL − cosh βL).
    """
    x = np.asarray(x, dtype=float)
    bL = beta * L
    r = (math.sin(bL) - math.sinh(bL)) / (math.cos(bL) - math.cosh(bL))
    bx = beta * x
    if derivative == 0:
        return np.sin(bx) + np.sinh(bx) - r * (np.cos(bx) + np.cosh(bx))
    if derivative == 1:
        return beta * (np.cos(bx) + np.cosh(bx) - r * (-np.sin(bx) + np.sinh(bx)))
    if derivative == 2:
        return beta ** 2 * (-np.sin(bx) + np.sinh(bx) - r * (-np.cos(bx) + np.cosh(bx)))
    raise ValueError(f'derivative must be 0, 1 or 2, got {derivative}')


def _integral(values_at, L: float) -> float:
    """∫₀ᴸ f dx by 64-point Gauss-Legendre (exact to rounding for these smooth shapes)."""
    x = (_GAUSS_X + 1) * L / 2
    return float(np.sum(_GAUSS_W * values_at(x)) * L / 2)


@dataclasses.dataclass(frozen=True)
class BendingMode:
    """One carbody bending mode: shape constant, modal mass, stiffness, damping (eq 35)."""

    n: int
    beta: float          #: β_n, 1/m (eq 6 corrected: β⁴ = ω²·ρ_c/EI)
    mass: float          #: m_mn = ρ_c ∫X_n² dx, kg
    stiffness: float     #: k_mn = EI ∫(X_n'')² dx, N/m
    damping: float       #: c_mn = (μ/E)·k_mn, N·s/m
    L: float

    @property
    def frequency_hz(self) -> float:
        """Free-free bending frequency of the carbody alone, √(k/m)/2π."""
        return math.sqrt(self.stiffness / self.mass) / (2 * math.pi)

    def shape(self, x: np.ndarray, derivative: int = 0) -> np.ndarray:
        """Return X_n(x) (eq 5) or its derivative."""
        return mode_shape(self.n, self.beta, self.L, x, derivative)


@dataclasses.dataclass(frozen=True)
class CarbodyModes:
    """
    The two bending modes kept by the paper and their coupling at the bogies.

    ε⁺ = X₂(l1) = X₂(l2), λ⁺ = −X₂′(l1) = X₂′(l2), ε⁻ = X₃(l1) = −X₃(l2),
    λ⁻ = −X₃′(l1) = −X₃′(l2) (docs/model-notes.md; l1 = L/2 − a_c, l2 = L/2 + a_c).
    """

    symmetric: BendingMode
    antisymmetric: BendingMode
    eps_plus: float
    lam_plus: float
    eps_minus: float
    lam_minus: float


def carbody_modes(params: VehicleParams) -> CarbodyModes:
    """
    Compute the bending modes of eqs 5, 6 and 35 and the ε±, λ± of eqs 14-33.

    The structural damping μ is not given by the paper: c_m2 = 2ζ_m√(k_m2·m_m2) from the
    damping ratio ζ_m of mode 2, and c_m3 = (c_m2/k_m2)·k_m3, the stiffness-proportional
    law of eq 35 (c_mn = (μ/E)·k_mn).
    """
    L = params.L
    rho = params.m_c / L
    modes = {}
    for n, beta_L in BETA_L.items():
        beta = beta_L / L
        mass = rho * _integral(lambda x: mode_shape(n, beta, L, x) ** 2, L)
        stiffness = params.EI * _integral(lambda x: mode_shape(n, beta, L, x, 2) ** 2, L)
        modes[n] = (beta, mass, stiffness)
    _, m2, k2 = modes[2]
    mu_over_e = 2 * params.zeta_m * math.sqrt(k2 * m2) / k2
    bending = {n: BendingMode(n, beta, mass, stiffness, mu_over_e * stiffness, L)
               for n, (beta, mass, stiffness) in modes.items()}
    l1 = L / 2 - params.a_c
    X2, X3 = bending[2], bending[3]
    return CarbodyModes(
        symmetric=X2, antisymmetric=X3,
        eps_plus=float(X2.shape(l1)), lam_plus=float(-X2.shape(l1, 1)),
        eps_minus=float(X3.shape(l1)), lam_minus=float(-X3.shape(l1, 1)))
