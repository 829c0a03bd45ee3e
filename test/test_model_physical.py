"""
The physical 22-DOF assembly from spring elongations reproduces the printed eqs 14-34.

The assembly of ``ride_vibration.model.physical`` never uses ε±, λ± or the printed rows: it
sums n·k·g gᵀ over the elements of Fig. 1. Transformed to the paper's p-coordinates it must
block-diagonalise and equal ROW_SCALE·(printed M, C, K) of ``assembly.py`` (the overall factor
is exactly 1 for both systems), and ½·eq 34 for each bogie's wheelset pair.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg
from numpy.polynomial.legendre import leggauss

from ride_vibration.model import physical
from ride_vibration.model.assembly import (ROW_SCALE, antisymmetric_system, decoupled_system,
                                           symmetric_system)
from ride_vibration.model.beam import carbody_modes
from ride_vibration.params import VehicleParams, reference_params

RTOL = 1e-12


def _generic() -> VehicleParams:
    """Return the reference vehicle with every damper nonzero and no two lever arms alike."""
    base = reference_params().with_damping(zeta_b=0.3, zeta_c=0.2)
    return dataclasses.replace(base, c_thc=4.0e3, h_c=1.05, h_b1=0.17, h_b2=0.31,
                               J_c=0.9 * base.m_c * base.L ** 2 / 12)


PARAM_SETS = {
    'undamped': lambda: reference_params().undamped(),
    'reference': reference_params,
    'all damped, distinct lever arms': _generic,
}


@pytest.fixture(params=sorted(PARAM_SETS), ids=sorted(PARAM_SETS))
def params(request) -> VehicleParams:
    """Return each parameter set in turn."""
    return PARAM_SETS[request.param]()


def _blocks() -> list[tuple[slice, slice]]:
    return [(physical.SYMMETRIC, physical.SYMMETRIC),
            (physical.ANTISYMMETRIC, physical.ANTISYMMETRIC),
            (slice(20, 21), slice(20, 21)), (slice(21, 22), slice(21, 22))]


def _assert_matrix_equal(actual: np.ndarray, expected: np.ndarray, what: str) -> None:
    """Assert equality entry by entry to RTOL, zeros to RTOL of the largest entry."""
    np.testing.assert_allclose(actual, expected, rtol=RTOL,
                               atol=RTOL * np.abs(expected).max(), err_msg=what)


def test_bending_modes_are_orthogonal_to_the_rigid_modes():
    """The mass matrix's carbody block diag(m_c, J_c, m_m2, m_m3) is ρ∫ΦΦᵀ of a uniform beam."""
    params = reference_params()
    modes = carbody_modes(params)
    nodes, weights = leggauss(64)
    L = params.L
    x = (nodes + 1) * L / 2
    shapes = np.array([np.ones_like(x), L / 2 - x,
                       modes.symmetric.shape(x), modes.antisymmetric.shape(x)])
    mass = params.m_c / L * (shapes * weights * L / 2) @ shapes.T
    expected = physical.mass_matrix(params)[:4, :4]
    scale = np.sqrt(np.outer(np.diag(expected), np.diag(expected)))
    assert np.abs(mass - expected).max() < 1e-12 * scale.max()
    assert np.all(np.abs(mass - expected) < 1e-12 * scale)
    assert expected[1, 1] == pytest.approx(params.m_c * L ** 2 / 12, rel=1e-15)


def test_rigid_motion_of_the_vehicle_strains_no_suspension_element():
    """
    Rigid bounce and rigid pitch about the carbody centre leave every suspension unstrained.

    This checks the lever arms independently of the paper: in a rigid nose-up rotation θ a
    point at height z (relative to the carbody neutral fibre) moves θ·z towards the rear; the
    bogie centre is h_c + h_b2 below the fibre and the axle plane another h_b1 below.
    """
    p = _generic()
    a_c, a_b = p.a_c, p.a_b
    index = {name: i for i, name in enumerate(physical.COORDS)}
    bounce = np.zeros(22)
    for name in ('z_c', 'z_b1', 'z_b2', 'z_o1', 'z_o2', 'z_o3', 'z_o4'):
        bounce[index[name]] = 1.0
    theta = 1.0
    pitch = np.zeros(22)
    height_b, height_o = -(p.h_c + p.h_b2), -(p.h_c + p.h_b2 + p.h_b1)
    pitch[index['θ_c']] = pitch[index['θ_b1']] = pitch[index['θ_b2']] = theta
    for i, x_i in ((1, -a_c), (2, a_c)):  # longitudinal position, positive to the rear
        pitch[index[f'z_b{i}']] = -theta * x_i
        pitch[index[f'x_b{i}']] = theta * height_b
        for j, x_j in ((2 * i - 1, x_i - a_b), (2 * i, x_i + a_b)):
            pitch[index[f'z_o{j}']] = -theta * x_j
            pitch[index[f'x_o{j}']] = theta * height_o
    suspension = [e for e in physical.elements(p) if not e.name.startswith(('contact', 'track'))]
    assert len(suspension) == 2 + 3 * 2 + 2 * 4
    for element in suspension:
        scale = np.abs(element.g).sum()
        assert abs(element.g @ bounce) < 1e-14 * scale, element.name
        assert abs(element.g @ pitch) < 1e-14 * scale, element.name


def test_physical_matrices_are_symmetric_and_definite(params):
    """M and K are symmetric positive definite, C symmetric positive semidefinite."""
    system = physical.physical_system(params)
    for name in ('M', 'C', 'K'):
        X = getattr(system, name)
        np.testing.assert_array_equal(X, X.T, err_msg=name)
    np.linalg.cholesky(system.M)
    np.linalg.cholesky(system.K)  # the track is anchored: no rigid-body mode
    damping = np.linalg.eigvalsh(system.C)
    assert damping.min() >= -1e-12 * max(damping.max(), 1.0)
    assert system.F.shape == (22, 4)


def test_p_transform_is_the_papers_definitions():
    """T q written out against the p-definitions before eq 14 for a random q."""
    q = dict(zip(physical.COORDS, np.random.default_rng(7).normal(size=22)))
    zo = [q[f'z_o{j}'] for j in range(1, 5)]
    xo = [q[f'x_o{j}'] for j in range(1, 5)]
    zs = [q[f'z_s{j}'] for j in range(1, 5)]
    expected = [
        q['z_c'], q['T_2'], (q['z_b1'] + q['z_b2']) / 2, (q['θ_b1'] - q['θ_b2']) / 2,
        (q['x_b1'] - q['x_b2']) / 2, (zo[0] + zo[1] + zo[2] + zo[3]) / 4,
        (zo[0] - zo[1] - zo[2] + zo[3]) / 4, (xo[0] + xo[1] - xo[2] - xo[3]) / 4,
        (zs[0] + zs[1] + zs[2] + zs[3]) / 4, (zs[0] - zs[1] - zs[2] + zs[3]) / 4,
        q['θ_c'], q['T_3'], (q['z_b1'] - q['z_b2']) / 2, (q['θ_b1'] + q['θ_b2']) / 2,
        (q['x_b1'] + q['x_b2']) / 2, (zo[0] + zo[1] - zo[2] - zo[3]) / 4,
        (zo[0] - zo[1] + zo[2] - zo[3]) / 4, (xo[0] + xo[1] + xo[2] + xo[3]) / 4,
        (zs[0] + zs[1] - zs[2] - zs[3]) / 4, (zs[0] - zs[1] + zs[2] - zs[3]) / 4,
        xo[0] - xo[1], xo[2] - xo[3],
    ]
    T = physical.p_transform()
    np.testing.assert_allclose(T @ np.array(list(q.values())), expected, rtol=0, atol=1e-15)
    assert abs(np.linalg.det(T)) > 0


def test_p_coordinates_block_diagonalise(params):
    """Off the symmetric, antisymmetric and two eq 34 blocks every term vanishes to rounding."""
    matrices = physical.to_p_coordinates(physical.physical_system(params))[:3]
    for name, X in zip('MCK', matrices):
        off = X.copy()
        for rows, cols in _blocks():
            off[rows, cols] = 0
        assert np.abs(off).max() <= 1e-14 * np.abs(X).max(), name


def test_blocks_equal_the_printed_equations(params):
    """Each 10×10 block is ROW_SCALE·(printed M, C, K) of eqs 14-23 and 24-33, factor 1."""
    M_p, C_p, K_p, _ = physical.to_p_coordinates(physical.physical_system(params))
    for block, subsystem in ((physical.SYMMETRIC, symmetric_system(params)),
                             (physical.ANTISYMMETRIC, antisymmetric_system(params))):
        factor = M_p[block, block][0, 0] / subsystem.M[0, 0]
        assert factor == pytest.approx(1.0, rel=1e-15)
        for name, X in (('M', M_p), ('C', C_p), ('K', K_p)):
            printed = ROW_SCALE[:, None] * getattr(subsystem, name)
            _assert_matrix_equal(X[block, block], factor * printed,
                                 f'{subsystem.name} {name}')


def test_damping_blocks_exercise_every_damper():
    """
    With every damper nonzero, the printed C has a term wherever K has, but wheel-rail.

    The contact k_H has no damper (eq 12), so only the wheelset-rail couplings p₆-p₉ and
    p₇-p₁₀ are in K alone; the equality tests above then cover every damping term.
    """
    params = _generic()
    contact = np.zeros((10, 10), dtype=bool)
    contact[[5, 6, 8, 9], [8, 9, 5, 6]] = True
    for subsystem in (symmetric_system(params), antisymmetric_system(params)):
        np.testing.assert_array_equal(subsystem.C != 0, (subsystem.K != 0) & ~contact)


def test_input_matrix_maps_to_the_excitation_modes(params):
    """F_p·P⁻¹ is ROW_SCALE·E of each system on its own η± (eqs 36-37) and zero elsewhere."""
    _, _, _, F_p = physical.to_p_coordinates(physical.physical_system(params))
    E_p = F_p @ np.linalg.inv(physical.excitation_modes())
    expected = np.zeros((22, 4))
    expected[physical.SYMMETRIC, 0:2] = ROW_SCALE[:, None] * symmetric_system(params).E
    expected[physical.ANTISYMMETRIC, 2:4] = ROW_SCALE[:, None] * antisymmetric_system(params).E
    _assert_matrix_equal(E_p, expected, 'E')


def test_decoupled_blocks_are_eq_34(params):
    """In p = x_o1 − x_o2 (x_o3 − x_o4) the 1-DOF blocks are ½·eq 34: Lagrange in that p."""
    M_p, C_p, K_p, F_p = physical.to_p_coordinates(physical.physical_system(params))
    eq34 = decoupled_system(params)
    for k in (20, 21):
        assert M_p[k, k] == pytest.approx(eq34.mass / 2, rel=RTOL)
        assert C_p[k, k] == pytest.approx(eq34.damping / 2, rel=RTOL, abs=1e-9)
        assert K_p[k, k] == pytest.approx(eq34.stiffness / 2, rel=RTOL)
        assert not F_p[k].any()


def _state_eigenvalues(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> np.ndarray:
    n = len(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    return np.linalg.eigvals(A)


def _assert_same_spectrum(actual: np.ndarray, expected: np.ndarray) -> None:
    assert len(actual) == len(expected)
    for a, b in ((actual, expected), (expected, actual)):
        for value in a:
            assert np.min(np.abs(b - value)) <= 1e-9 * abs(value), value


def test_natural_frequencies_are_the_union_of_the_systems():
    """The 22 undamped frequencies are those of eqs 14-23, 24-33 and eq 34 (twice)."""
    params = _generic().undamped()
    system = physical.physical_system(params)
    omega2 = scipy.linalg.eigh(system.K, system.M, eigvals_only=True)
    expected = [eq34.stiffness / eq34.mass for eq34 in [decoupled_system(params)] * 2]
    for subsystem in (symmetric_system(params), antisymmetric_system(params)):
        expected += list(np.linalg.eigvals(np.linalg.solve(subsystem.M, subsystem.K)).real)
    np.testing.assert_allclose(np.sort(omega2), np.sort(expected), rtol=1e-10)


def test_damped_eigenvalues_are_the_union_of_the_systems():
    """The 44 complex eigenvalues of the damped physical system are those of the three parts."""
    params = _generic()
    system = physical.physical_system(params)
    expected = []
    for subsystem in (symmetric_system(params), antisymmetric_system(params)):
        expected += list(_state_eigenvalues(subsystem.M, subsystem.C, subsystem.K))
    eq34 = decoupled_system(params)
    one = [[eq34.mass]], [[eq34.damping]], [[eq34.stiffness]]
    expected += list(_state_eigenvalues(*map(np.array, one))) * 2
    _assert_same_spectrum(_state_eigenvalues(system.M, system.C, system.K), np.array(expected))
