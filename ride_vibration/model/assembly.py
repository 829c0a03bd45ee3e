"""
Mass, damping, stiffness and input matrices of the paper's equations of motion.

The 22 equations split into a symmetric and an antisymmetric 10-DOF system (eqs 14-23 and
24-33, coordinates p₁±…p₁₀± defined before eq 14) and the decoupled longitudinal wheelset
motion of eq 34. Each row below is the printed equation, transcribed term by term; the
readings of docs/model-notes.md apply: "c_0c", "k_0c" of eqs 24-27 are c_θc, k_θc, and the
symmetric system is driven by η₁⁺, η₂⁺ (eqs 36-37 swap the labels).

The printed rows are scaled differently (carbody rows in full, bogie rows halved, wheelset and
rail rows quartered), so the printed K is not symmetric; ``ROW_SCALE``·K is. Eigenvalues and
responses do not depend on it.

Each system is M p̈ + C ṗ + K p = E η with η = [η₁, η₂] of that system (eqs 36-37).
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from ride_vibration.model.beam import CarbodyModes, carbody_modes
from ride_vibration.params import VehicleParams

#: p-coordinates of the symmetric system (before eq 14).
SYMMETRIC_DOFS = ('z_c', 'T_2', '(z_b1+z_b2)/2', '(θ_b1−θ_b2)/2', '(x_b1−x_b2)/2',
                  '(z_o1+z_o2+z_o3+z_o4)/4', '(z_o1−z_o2−z_o3+z_o4)/4',
                  '(x_o1+x_o2−x_o3−x_o4)/4', '(z_s1+z_s2+z_s3+z_s4)/4',
                  '(z_s1−z_s2−z_s3+z_s4)/4')
#: p-coordinates of the antisymmetric system.
ANTISYMMETRIC_DOFS = ('θ_c', 'T_3', '(z_b1−z_b2)/2', '(θ_b1+θ_b2)/2', '(x_b1+x_b2)/2',
                      '(z_o1+z_o2−z_o3−z_o4)/4', '(z_o1−z_o2+z_o3−z_o4)/4',
                      '(x_o1+x_o2+x_o3+x_o4)/4', '(z_s1+z_s2−z_s3−z_s4)/4',
                      '(z_s1−z_s2+z_s3−z_s4)/4')
#: S with S·K symmetric (docs/model-notes.md): undoes the paper's row scaling.
ROW_SCALE = np.array([1, 1, 2, 2, 2, 4, 4, 4, 4, 4], dtype=float)


@dataclasses.dataclass(frozen=True)
class Subsystem:
    """One decoupled system M p̈ + C ṗ + K p = E·[η₁, η₂] in the paper's row scaling."""

    name: str
    dofs: tuple[str, ...]
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    E: np.ndarray
    carbody: CarbodyModes

    @property
    def size(self) -> int:
        """Return the number of degrees of freedom."""
        return len(self.dofs)

    def first_order(self) -> tuple[np.ndarray, np.ndarray]:
        """Return A, B of ẋ = A x + B u with x = [p, ṗ] and u = [η₁, η₂] of this system."""
        n = self.size
        minv = np.linalg.inv(self.M)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ self.K, -minv @ self.C]])
        return A, np.vstack([np.zeros_like(self.E), minv @ self.E])


@dataclasses.dataclass(frozen=True)
class _Level:
    """Spring or damper constants of one kind (stiffness or damping) for one matrix."""

    zc: float
    xc: float
    thc: float
    zb: float
    xb: float
    zs: float
    H: float
    m2: float   # bending-mode stiffness or damping, k_mn or c_mn


def _levels(params: VehicleParams, modes: CarbodyModes, mode: int) -> tuple[_Level, _Level]:
    bend = modes.symmetric if mode == 2 else modes.antisymmetric
    stiffness = _Level(params.k_zc, params.k_xc, params.k_thc, params.k_zb, params.k_xb,
                       params.k_zs, params.k_H, bend.stiffness)
    # The wheel-rail contact is a spring only (eq 12): no damping term.
    damping = _Level(params.c_zc, params.c_xc, params.c_thc, params.c_zb, params.c_xb,
                     params.c_zs, 0.0, bend.damping)
    return stiffness, damping


def _matrix(rows: Callable[[_Level], list[dict[int, float]]], level: _Level) -> np.ndarray:
    """Assemble a 10×10 matrix from per-row {column: coefficient} terms (p₁ is column 0)."""
    matrix = np.zeros((10, 10))
    for i, terms in enumerate(rows(level)):
        for j, coefficient in terms.items():
            matrix[i, j] += coefficient
    return matrix


def _add(*groups: tuple[float, dict[int, float]]) -> dict[int, float]:
    """Sum of factor·(linear form) groups: the bracketed terms of one printed equation."""
    out: dict[int, float] = {}
    for factor, form in groups:
        for j, coefficient in form.items():
            out[j] = out.get(j, 0.0) + factor * coefficient
    return out


def symmetric_system(params: VehicleParams) -> Subsystem:
    """Return the symmetric system, eqs 14-23 (p₁⁺ = z_c, p₂⁺ = T₂, …)."""
    modes = carbody_modes(params)
    e, lam = modes.eps_plus, modes.lam_plus
    hc, hb1, hb2, ab = params.h_c, params.h_b1, params.h_b2, params.a_b

    def rows(k: _Level) -> list[dict[int, float]]:
        sec_z = {0: 1, 1: e, 2: -1}                     # p1 + ε p2 − p3
        sec_x = {1: hc * lam, 3: hb2, 4: 1}            # hc λ p2 + hb2 p4 + p5
        sec_t = {1: lam, 3: -1}                        # λ p2 − p4
        return [
            _add((4 * k.zc, sec_z)),                                              # eq 14
            _add((k.m2, {1: 1}), (4 * k.zc * e, sec_z), (4 * k.xc * hc * lam, sec_x),
                 (4 * k.thc * lam, sec_t)),                                       # eq 15
            _add((4 * k.zb, {2: 1, 5: -1}), (-2 * k.zc, sec_z)),                  # eq 16
            _add((4 * k.zb * ab, {3: ab, 6: -1}), (4 * k.xb * hb1, {3: hb1, 4: -1, 7: 1}),
                 (2 * k.xc * hb2, sec_x), (-2 * k.thc, sec_t)),                   # eq 17
            _add((4 * k.xb, {4: 1, 3: -hb1, 7: -1}), (2 * k.xc, sec_x)),          # eq 18
            _add((2 * k.zb, {5: 1, 2: -1}), (2 * k.H, {5: 1, 8: -1})),            # eq 19
            _add((2 * k.zb, {6: 1, 3: -ab}), (2 * k.H, {6: 1, 9: -1})),           # eq 20
            _add((2 * k.xb, {7: 1, 3: hb1, 4: -1})),                              # eq 21
            _add((2 * k.zs, {8: 1}), (2 * k.H, {8: 1, 5: -1})),                   # eq 22
            _add((2 * k.zs, {9: 1}), (2 * k.H, {9: 1, 6: -1})),                   # eq 23
        ]

    mass = np.diag([params.m_c, modes.symmetric.mass, params.m_b, params.J_b, params.m_b,
                    params.m_o, params.m_o, params.m_o, params.m_s, params.m_s])
    return _subsystem('symmetric', SYMMETRIC_DOFS, mass, rows, params, modes, mode=2)


def antisymmetric_system(params: VehicleParams) -> Subsystem:
    """Return the antisymmetric system, eqs 24-33 (p₁⁻ = θ_c, p₂⁻ = T₃, …)."""
    modes = carbody_modes(params)
    e, lam = modes.eps_minus, modes.lam_minus
    hc, hb1, hb2, ab, ac = params.h_c, params.h_b1, params.h_b2, params.a_b, params.a_c

    def rows(k: _Level) -> list[dict[int, float]]:
        sec_z = {0: ac, 1: e, 2: -1}                   # a_c p1 + ε p2 − p3
        sec_x = {0: hc, 1: hc * lam, 3: hb2, 4: 1}     # hc (p1 + λ p2) + hb2 p4 + p5
        sec_t = {0: 1, 1: lam, 3: -1}                  # p1 + λ p2 − p4
        return [
            _add((4 * k.zc * ac, sec_z), (4 * k.xc * hc, sec_x), (4 * k.thc, sec_t)),  # eq 24
            _add((k.m2, {1: 1}), (4 * k.zc * e, sec_z), (4 * k.xc * hc * lam, sec_x),
                 (4 * k.thc * lam, sec_t)),                                       # eq 25
            _add((4 * k.zb, {2: 1, 5: -1}), (-2 * k.zc, sec_z)),                  # eq 26
            _add((4 * k.zb * ab, {3: ab, 6: -1}), (4 * k.xb * hb1, {3: hb1, 4: -1, 7: 1}),
                 (2 * k.xc * hb2, sec_x), (-2 * k.thc, sec_t)),                   # eq 27
            _add((4 * k.xb, {4: 1, 3: -hb1, 7: -1}), (2 * k.xc, sec_x)),          # eq 28
            _add((2 * k.zb, {5: 1, 2: -1}), (2 * k.H, {5: 1, 8: -1})),            # eq 29
            _add((2 * k.zb, {6: 1, 3: -ab}), (2 * k.H, {6: 1, 9: -1})),           # eq 30
            _add((2 * k.xb, {7: 1, 3: hb1, 4: -1})),                              # eq 31
            _add((2 * k.zs, {8: 1}), (2 * k.H, {8: 1, 5: -1})),                   # eq 32
            _add((2 * k.zs, {9: 1}), (2 * k.H, {9: 1, 6: -1})),                   # eq 33
        ]

    mass = np.diag([params.J_c, modes.antisymmetric.mass, params.m_b, params.J_b, params.m_b,
                    params.m_o, params.m_o, params.m_o, params.m_s, params.m_s])
    return _subsystem('antisymmetric', ANTISYMMETRIC_DOFS, mass, rows, params, modes, mode=3)


def _subsystem(name: str, dofs: tuple[str, ...], mass: np.ndarray, rows, params: VehicleParams,
               modes: CarbodyModes, mode: int) -> Subsystem:
    stiffness, damping = _levels(params, modes, mode)
    # Excitation: +2k_H η on the wheelset rows (eqs 19-20, 29-30), −2k_H η on the rail rows
    # (eqs 22-23, 32-33); columns are [η₁, η₂] of the system.
    E = np.zeros((10, 2))
    E[5, 0] = E[6, 1] = 2 * params.k_H
    E[8, 0] = E[9, 1] = -2 * params.k_H
    return Subsystem(name, dofs, mass, _matrix(rows, damping), _matrix(rows, stiffness), E,
                     modes)


@dataclasses.dataclass(frozen=True)
class DecoupledSystem:
    """Eq 34: relative longitudinal motion of the two wheelsets of one bogie (twice)."""

    mass: float
    damping: float
    stiffness: float

    @property
    def frequency_hz(self) -> float:
        """Undamped natural frequency √(k/m)/2π."""
        return float(np.sqrt(self.stiffness / self.mass) / (2 * np.pi))


def decoupled_system(params: VehicleParams) -> DecoupledSystem:
    """Return eq 34: m_o(ẍ_j − ẍ_j+1) + 2c_xb(…) + 2k_xb(…) = 0, for each bogie."""
    return DecoupledSystem(params.m_o, 2 * params.c_xb, 2 * params.k_xb)
