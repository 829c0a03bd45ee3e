"""
An independent second assembly of the model from its elements, in physical coordinates.

A cross-check of the printed equations 14-34. The vehicle-track model is written in
the 22 physical generalised coordinates ``COORDS``. Every spring/damper is an element whose
elongation is linear in q and in the axle irregularities η = [η₁..η₄] (eq 2):
e = g·q − h·η. With V = ½Σ n·k·e², the Rayleigh function D = ½Σ n·c·(g·q̇)² and the kinetic
energy ½q̇ᵀMq̇, Lagrange's equations give M q̈ + C q̇ + K q = F η with

    K = Σ n·k·g gᵀ,   C = Σ n·c·g gᵀ,   F = Σ n·k·g hᵀ,

n being the number of identical elements in parallel (the paper's "per": 2k_zc per bogie is
one k_zc on each side, 2k_zb per wheelset one k_zb on each axle box, and so on).

Geometry (docs/model-notes.md): carbody x runs from the front (x = 0) to the rear; the deflection
is w(x) = z_c + (L/2 − x)θ_c + X₂(x)T₂ + X₃(x)T₃ (eq 41); θ is positive nose-up and x_b, x_o
positive towards the rear. A small nose-up rotation φ moves a point at height z above the
reference by φ·z towards the rear, and the carbody section at x rotates nose-up by
φ(x) = −∂w/∂x. Bogie i sits at l_i = L/2 ∓ a_c, its front axle at z_b + a_b·θ_b (eq 8). The
secondary longitudinal link is h_c below the carbody neutral fibre and h_b2 above the bogie
centre of gravity, the primary longitudinal guidance h_b1 below it (the axle plane); the
carbody has no longitudinal DOF, so its end of the link moves by −h_c·φ(l_i) only. These
choices make a rigid pitch of the whole vehicle strain no suspension element, and they give
the relative signs of h_c, h_b1, h_b2 in eqs 15, 17, 18, 21, 24, 27, 28, 31.

``p_transform`` is the paper's change of coordinates (definitions before eq 14, completed by
the eq 34 coordinates x_o1 − x_o2, x_o3 − x_o4); ``to_p_coordinates`` rewrites the Lagrangian
in p, which block-diagonalises into the symmetric and antisymmetric systems and eq 34.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ride_vibration.model.beam import carbody_modes
from ride_vibration.params import VehicleParams

#: The 22 physical generalised coordinates.
COORDS = ('z_c', 'θ_c', 'T_2', 'T_3', 'z_b1', 'z_b2', 'θ_b1', 'θ_b2', 'x_b1', 'x_b2',
          'z_o1', 'z_o2', 'z_o3', 'z_o4', 'x_o1', 'x_o2', 'x_o3', 'x_o4',
          'z_s1', 'z_s2', 'z_s3', 'z_s4')
_INDEX = {name: i for i, name in enumerate(COORDS)}

#: Rows of the p-coordinates: symmetric p₁⁺..p₁₀⁺, antisymmetric p₁⁻..p₁₀⁻, then eq 34.
SYMMETRIC = slice(0, 10)
ANTISYMMETRIC = slice(10, 20)
DECOUPLED = slice(20, 22)

# Sign patterns over the four axles (or bogies, for the first two entries) used by the
# p-definitions and by eqs 36-37.
_ALL = (1, 1, 1, 1)          # p₆⁺, p₉⁺, p₈⁻, η₁⁺
_BOGIE = (1, 1, -1, -1)      # p₆⁻, p₉⁻, p₈⁺, η₁⁻
_CROSS = (1, -1, -1, 1)      # p₇⁺, p₁₀⁺, η₂⁺
_ALTERNATE = (1, -1, 1, -1)  # p₇⁻, p₁₀⁻, η₂⁻


@dataclasses.dataclass(frozen=True)
class Element:
    """One spring-damper (or modal) element: elongation e = g·q − h·η, n of them in parallel."""

    name: str
    count: int
    stiffness: float
    damping: float
    g: np.ndarray
    h: np.ndarray


@dataclasses.dataclass(frozen=True)
class PhysicalSystem:
    """M q̈ + C q̇ + K q = F η in the 22 physical coordinates, η = [η₁, η₂, η₃, η₄]."""

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    F: np.ndarray
    coords: tuple[str, ...] = COORDS


def _vector(terms: dict[str, float]) -> np.ndarray:
    """Return the gradient vector (22,) with the given coefficients."""
    g = np.zeros(len(COORDS))
    for name, value in terms.items():
        g[_INDEX[name]] += value
    return g


def elements(params: VehicleParams) -> list[Element]:
    """List every spring/damper element of Fig. 1 with its elongation gradient."""
    p = params
    modes = carbody_modes(p)
    X2, X3 = modes.symmetric, modes.antisymmetric
    no_eta = np.zeros(4)
    out = [Element('bending T_2 (eq 35)', 1, X2.stiffness, X2.damping,
                   _vector({'T_2': 1.0}), no_eta),
           Element('bending T_3 (eq 35)', 1, X3.stiffness, X3.damping,
                   _vector({'T_3': 1.0}), no_eta)]
    for i, l_i in ((1, p.L / 2 - p.a_c), (2, p.L / 2 + p.a_c)):
        # Carbody deflection w(l_i) (eq 41) and nose-up section rotation φ(l_i) = −w'(l_i).
        w = {'z_c': 1.0, 'θ_c': p.L / 2 - l_i,
             'T_2': float(X2.shape(l_i)), 'T_3': float(X3.shape(l_i))}
        phi = {'θ_c': 1.0, 'T_2': -float(X2.shape(l_i, 1)), 'T_3': -float(X3.shape(l_i, 1))}
        z_b, th_b, x_b = f'z_b{i}', f'θ_b{i}', f'x_b{i}'
        s = p.suspension(i)  # this bogie's springs and dampers (per-bogie values, params.py)
        # Secondary vertical: carbody at l_i against the bogie centre (eqs 3, 7).
        out.append(Element(f'secondary vertical {i}', 2, s['k_zc'], s['c_zc'],
                           _vector(w) - _vector({z_b: 1.0}), no_eta))
        # Secondary longitudinal link: bogie point h_b2 above its centre moves x_b + h_b2·θ_b,
        # carbody point h_c below the neutral fibre moves −h_c·φ (eqs 3, 8, 9).
        out.append(Element(f'secondary longitudinal {i}', 2, s['k_xc'], s['c_xc'],
                           _vector({x_b: 1.0, th_b: p.h_b2})
                           + p.h_c * _vector(phi), no_eta))
        # Secondary pitch: carbody section rotation against bogie pitch (eqs 3, 8).
        out.append(Element(f'secondary pitch {i}', 2, s['k_thc'], s['c_thc'],
                           _vector(phi) - _vector({th_b: 1.0}), no_eta))
        for j, sign in ((2 * i - 1, 1.0), (2 * i, -1.0)):
            z_o, x_o, z_s = f'z_o{j}', f'x_o{j}', f'z_s{j}'
            # Primary vertical: axle box at z_b ± a_b·θ_b against the wheelset (eqs 7, 8, 10).
            out.append(Element(f'primary vertical {j}', 2, s['k_zb'], s['c_zb'],
                               _vector({z_b: 1.0, th_b: sign * p.a_b, z_o: -1.0}), no_eta))
            # Primary longitudinal guidance in the axle plane, h_b1 below the bogie centre
            # (eqs 8, 9, 11): the wheelset against the bogie point at x_b − h_b1·θ_b.
            out.append(Element(f'primary longitudinal {j}', 2, s['k_xb'], s['c_xb'],
                               _vector({x_o: 1.0, x_b: -1.0, th_b: p.h_b1}), no_eta))
            # Wheel-rail contact, compression z_o − z_s − η_j (eq 12), one per wheel.
            out.append(Element(f'contact {j}', 2, p.k_H, 0.0,
                               _vector({z_o: 1.0, z_s: -1.0}), np.eye(4)[j - 1]))
            # Track under the wheelset, one k_zs per rail (eq 13).
            out.append(Element(f'track {j}', 2, p.k_zs, p.c_zs, _vector({z_s: 1.0}), no_eta))
    return out


def mass_matrix(params: VehicleParams) -> np.ndarray:
    """
    Return the 22×22 mass matrix of the kinetic energy.

    The carbody block is diag(m_c, J_c, m_m2, m_m3): for a free-free uniform beam the bending
    modes are orthogonal to the rigid modes 1 and (L/2 − x) and to each other.
    """
    p = params
    modes = carbody_modes(p)
    return np.diag([p.m_c, p.J_c, modes.symmetric.mass, modes.antisymmetric.mass]
                   + [p.m_b] * 2 + [p.J_b] * 2 + [p.m_b] * 2
                   + [p.m_o] * 8 + [p.m_s] * 4)


def physical_system(params: VehicleParams) -> PhysicalSystem:
    """Assemble M, C, K, F in the 22 physical coordinates from the elements."""
    n = len(COORDS)
    K, C, F = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, 4))
    for e in elements(params):
        K += e.count * e.stiffness * np.outer(e.g, e.g)
        C += e.count * e.damping * np.outer(e.g, e.g)
        F += e.count * e.stiffness * np.outer(e.g, e.h)
    return PhysicalSystem(mass_matrix(params), C, K, F)


def _axles(kind: str, signs: tuple[int, ...], scale: float) -> dict[str, float]:
    return {f'{kind}{j}': scale * s for j, s in enumerate(signs, start=1)}


def p_transform() -> np.ndarray:
    """
    Return T (22×22) with p = T q: the p-definitions before eq 14, then eq 34's x_j − x_j+1.

    Rows: p₁⁺..p₁₀⁺ (``SYMMETRIC``), p₁⁻..p₁₀⁻ (``ANTISYMMETRIC``), x_o1 − x_o2, x_o3 − x_o4.
    """
    half, quarter = 0.5, 0.25
    rows = [
        # Symmetric p⁺.
        {'z_c': 1.0}, {'T_2': 1.0},
        {'z_b1': half, 'z_b2': half}, {'θ_b1': half, 'θ_b2': -half},
        {'x_b1': half, 'x_b2': -half},
        _axles('z_o', _ALL, quarter), _axles('z_o', _CROSS, quarter),
        _axles('x_o', _BOGIE, quarter),
        _axles('z_s', _ALL, quarter), _axles('z_s', _CROSS, quarter),
        # Antisymmetric p⁻.
        {'θ_c': 1.0}, {'T_3': 1.0},
        {'z_b1': half, 'z_b2': -half}, {'θ_b1': half, 'θ_b2': half},
        {'x_b1': half, 'x_b2': half},
        _axles('z_o', _BOGIE, quarter), _axles('z_o', _ALTERNATE, quarter),
        _axles('x_o', _ALL, quarter),
        _axles('z_s', _BOGIE, quarter), _axles('z_s', _ALTERNATE, quarter),
        # Eq 34.
        {'x_o1': 1.0, 'x_o2': -1.0}, {'x_o3': 1.0, 'x_o4': -1.0},
    ]
    return np.array([_vector(r) for r in rows])


def excitation_modes() -> np.ndarray:
    """
    Return P (4×4) with [η₁⁺, η₂⁺, η₁⁻, η₂⁻] = P·[η₁..η₄] (eqs 36-37, labels as model-notes).

    η₁⁺, η₂⁺ drive the symmetric system, η₁⁻, η₂⁻ the antisymmetric one.
    """
    return np.array([_ALL, _CROSS, _BOGIE, _ALTERNATE], dtype=float) / 4


def to_p_coordinates(system: PhysicalSystem) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                      np.ndarray]:
    """
    Return (M_p, C_p, K_p, F_p): Lagrange's equations in p = T q.

    With q = T⁻¹p the energies become quadratic forms in p: M_p = T⁻ᵀ M T⁻¹ (likewise C, K)
    and F_p = T⁻ᵀ F, still on the physical η = [η₁..η₄]; F_p·P⁻¹ is on the η± of eqs 36-37.
    """
    T_inv = np.linalg.inv(p_transform())
    return (T_inv.T @ system.M @ T_inv, T_inv.T @ system.C @ T_inv,
            T_inv.T @ system.K @ T_inv, T_inv.T @ system.F)
