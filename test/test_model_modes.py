"""Carbody bending constants, natural frequencies against the paper, and the response solve."""

import numpy as np
import pytest

from ride_vibration.model.assembly import antisymmetric_system, symmetric_system
from ride_vibration.model.beam import carbody_modes
from ride_vibration.model.modes import natural_modes
from ride_vibration.model.points import harmonic_system_inputs, point_positions, point_weights
from ride_vibration.model.response import displacement_response
from ride_vibration.params import reference_params

#: The paper's ten undamped frequencies (section 4, Fig. 2 discussion), Hz, with the name
#: this implementation gives the mode from its kinetic-energy distribution.
PAPER_MODES = [
    ('symmetric', 'low (carbody) bounce', 1.17),
    ('symmetric', 'bogie forward', 3.76),
    ('symmetric', 'high (bogie) bounce', 6.61),
    ('symmetric', 'carbody symmetric bending', 8.20),
    ('symmetric', 'bogie pitch', 9.63),
    ('antisymmetric', 'low (carbody) pitch', 1.46),
    ('antisymmetric', 'bogie forward', 3.81),
    ('antisymmetric', 'bogie antisymmetric bounce', 6.66),
    ('antisymmetric', 'high (bogie) pitch', 9.61),
    ('antisymmetric', 'carbody antisymmetric bending', 22.25),
]


@pytest.fixture(scope='module')
def params():
    return reference_params()


def test_bending_constants_of_model_notes(params):
    modes = carbody_modes(params)
    assert modes.eps_plus == pytest.approx(-0.72402, abs=2e-5)
    assert modes.lam_plus == pytest.approx(-0.34351, abs=2e-5)
    assert modes.eps_minus == pytest.approx(0.10746, abs=2e-5)
    assert modes.lam_minus == pytest.approx(-0.49901, abs=2e-5)
    assert modes.symmetric.mass == pytest.approx(35222, rel=1e-4)
    assert modes.antisymmetric.mass == pytest.approx(33947, rel=1e-4)
    assert modes.symmetric.stiffness == pytest.approx(9.018e7, rel=1e-3)
    assert modes.antisymmetric.stiffness == pytest.approx(6.605e8, rel=1e-3)


def test_bending_modal_stiffness_is_eq6_frequency(params):
    """k_mn = ω_n² m_mn with β⁴ = ω²ρ_c/EI (eq 6 corrected): two independent integrals."""
    modes = carbody_modes(params)
    rho = params.m_c / params.L
    for mode in (modes.symmetric, modes.antisymmetric):
        omega2 = mode.beta ** 4 * params.EI / rho
        assert mode.stiffness == pytest.approx(omega2 * mode.mass, rel=1e-10)
    # Free-free symmetry: X₂ even and X₃ odd about the centre, X₃(L/2) = 0 (eq 43).
    x = np.linspace(0, params.L / 2, 7)
    X2, X3 = modes.symmetric, modes.antisymmetric
    np.testing.assert_allclose(X2.shape(x), X2.shape(params.L - x), atol=1e-9)
    np.testing.assert_allclose(X3.shape(x), -X3.shape(params.L - x), atol=1e-9)
    assert abs(X3.shape(params.L / 2)) < 1e-9


@pytest.mark.parametrize('system, name, frequency', PAPER_MODES)
def test_paper_frequencies_within_one_percent(params, system, name, frequency):
    candidates = [m for m in natural_modes(params) if m.system == system and m.name == name]
    assert len(candidates) == 1, f'{system} {name!r}: {candidates}'
    assert candidates[0].frequency_hz == pytest.approx(frequency, rel=0.01)


def test_each_named_mode_is_dominated_by_its_body(params):
    modes = {(m.system, m.name): m for m in natural_modes(params)}
    assert modes[('symmetric', 'low (carbody) bounce')].energy['carbody rigid'] > 0.9
    assert modes[('symmetric', 'carbody symmetric bending')].energy['carbody bending'] > 0.9
    assert modes[('antisymmetric', 'high (bogie) pitch')].energy['bogie pitch'] > 0.9
    assert modes[('symmetric', 'bogie forward')].energy['longitudinal'] > 0.9


def _direct_response(system, omega, inputs):
    """Solve (K − ω²M + iωC) p = E u per ω: a reference independent of the modal path."""
    out = []
    for w, u in zip(omega, inputs):
        dynamic = system.K - w ** 2 * system.M + 1j * w * system.C
        out.append(np.linalg.solve(dynamic, system.E @ u)[:2])
    return np.array(out)


@pytest.mark.parametrize('zeta_b, zeta_c, speed', [(0.22, 0.12, 55.6), (0.44, 0.24, 27.8),
                                                   (0.05, 0.6, 70.0)])
def test_modal_response_equals_direct_solve(params, zeta_b, zeta_c, speed):
    vehicle = params.with_damping(zeta_b=zeta_b, zeta_c=zeta_c)
    f = np.geomspace(0.2, 40, 97)
    omega = 2 * np.pi * f
    sym_in, anti_in = harmonic_system_inputs(vehicle, omega, speed)
    w_sym, w_anti = point_weights(vehicle, carbody_modes(vehicle), point_positions(vehicle))
    expected = (w_sym @ _direct_response(symmetric_system(vehicle), omega, sym_in).T
                + w_anti @ _direct_response(antisymmetric_system(vehicle), omega, anti_in).T)
    actual = displacement_response(vehicle, speed, f)
    np.testing.assert_allclose(actual, expected, rtol=1e-8, atol=1e-12 * np.abs(expected).max())


def test_quasi_static_limit_follows_the_track(params):
    """A very long wavelength lifts the whole vehicle: H̄ → 1 at every point as ω → 0."""
    h = displacement_response(params, 55.6, [1e-3])
    np.testing.assert_allclose(np.abs(h[:, 0]), 1.0, rtol=1e-4)
