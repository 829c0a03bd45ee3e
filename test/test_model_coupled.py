"""
Per-bogie suspension: the coupled 44-state model and the ``rear_bogie`` parameter section.

Independent checks: with identical bogies the coupled assembly (physical elements, p-transform)
equals the decoupled eqs 14-33 model; a vehicle with a worn front damper is the mirror image of
one with a worn rear damper running the other way (nothing in the code knows that symmetry);
the time-domain coupled model reaches the steady state of the coupled frequency response.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from ride_vibration.errors import ParameterError
from ride_vibration.model import coupled
from ride_vibration.model.points import point_positions
from ride_vibration.model.response import acceleration_response, displacement_response
from ride_vibration.model.statespace import BlockSimulator, StreamingStepper, continuous_model
from ride_vibration.params import config_dir, params_from_mapping, reference_params
from ride_vibration.track.profile import axle_offsets

REFERENCE = yaml.safe_load((config_dir() / 'reference_vehicle.yaml').read_text())
SPEED = 200 / 3.6


def _rear(**entries) -> dict:
    data = copy.deepcopy(REFERENCE)
    data['rear_bogie'] = {name: {'value': value, 'unit': unit, 'provenance': 'test'}
                          for name, (value, unit) in entries.items()}
    return data


def _worn_rear():
    return reference_params().with_bogie_damping(2, zeta_c=0.06)


def test_identical_rear_values_give_exactly_todays_model():
    same = params_from_mapping(_rear(k_zc=(0.60e6, 'N/m'), zeta_c=(0.12, '1'),
                                     k_zb=(1.10e6, 'N/m'), c_xb=(9.0e3, 'N*s/m')))
    assert same.is_symmetric and same == reference_params()
    for a, b in zip(vars(continuous_model(same)).values(),
                    vars(continuous_model(reference_params())).values()):
        assert np.array_equal(a, b)


def test_coupled_assembly_of_identical_bogies_is_the_decoupled_model():
    params = reference_params().with_damping(zeta_b=0.3, zeta_c=0.2)
    decoupled = continuous_model(params)
    A, B = coupled.first_order(params)
    C, D = coupled.output_rows(params, A, B, point_positions(params))
    scale = np.abs(decoupled.A).max()
    np.testing.assert_allclose(A[:40, :40], decoupled.A, atol=1e-9 * scale)
    assert np.abs(A[:40, 40:]).max() < 1e-9 * scale and np.abs(A[40:, :40]).max() < 1e-9 * scale
    np.testing.assert_allclose(B[:40], decoupled.B, atol=1e-9 * np.abs(decoupled.B).max())
    np.testing.assert_allclose(C[:, :40], decoupled.C, atol=1e-9 * np.abs(decoupled.C).max())
    np.testing.assert_allclose(D, decoupled.D, atol=1e-9 * np.abs(decoupled.D).max())
    # The frequency response through each axle's delay equals eqs 36-37's split.
    f = np.linspace(0.3, 30.0, 300)
    omega = 2 * np.pi * f
    delays = np.exp(1j * omega[:, None] * axle_offsets(params.a_c, params.a_b) / SPEED)
    h = np.einsum('fxj,fj->xf', coupled.axle_transfer(params, omega, point_positions(params)),
                  delays)
    expected = displacement_response(params, SPEED, f)
    np.testing.assert_allclose(h, expected, rtol=1e-7, atol=1e-9 * np.abs(expected).max())


def test_worn_front_damper_is_the_mirror_of_a_worn_rear_one():
    """Rear worn, response at x from axle j = front worn, at L − x from axle 5 − j."""
    rear_worn = _worn_rear()
    front_worn = reference_params().with_bogie_damping(1, zeta_c=0.06)
    assert not rear_worn.is_symmetric and rear_worn.bogie_zeta(2) == pytest.approx((0.22, 0.06))
    omega = 2 * np.pi * np.linspace(0.5, 25.0, 120)
    x = np.array([3.0, 13.2, 20.0])
    h_rear = coupled.axle_transfer(rear_worn, omega, x)
    h_front = coupled.axle_transfer(front_worn, omega, rear_worn.L - x)[:, :, ::-1]
    np.testing.assert_allclose(np.abs(h_rear), np.abs(h_front), rtol=1e-6,
                               atol=1e-9 * np.abs(h_rear).max())
    # ... and the coupling is real: at V/(4a_c) the symmetric input η₁⁺ vanishes, so the
    # centre of a symmetric vehicle barely moves (eq 43); a worn damper couples pitch into it.
    f = np.array([SPEED / (4 * rear_worn.a_c)])
    worn = np.abs(acceleration_response(rear_worn, SPEED, f))[0, 0]
    nominal = np.abs(acceleration_response(reference_params(), SPEED, f))[0, 0]
    assert worn > 10 * nominal


def test_coupled_time_domain_reaches_the_coupled_steady_state():
    params = _worn_rear()
    dt, f_hz, eta0 = 1e-3, 1.3, 1e-3
    offsets = axle_offsets(params.a_c, params.a_b)
    n = 40_000
    s = SPEED * dt * np.arange(n)
    u = eta0 * np.cos(2 * np.pi * f_hz * (s[:, None] + offsets[None, :]) / SPEED)
    y = BlockSimulator(params, dt).run(u)
    stepper = StreamingStepper(params, dt)
    np.testing.assert_allclose(stepper.step_block(u[:3000]), y[:3000], rtol=1e-9, atol=1e-12)
    m = int(round(10 / (f_hz * dt)))
    t = dt * np.arange(n - m, n)
    basis = np.column_stack([np.cos(2 * np.pi * f_hz * t), np.sin(2 * np.pi * f_hz * t)])
    coef, *_ = np.linalg.lstsq(basis, y[-m:], rcond=None)
    fitted = coef[0] - 1j * coef[1]
    zoh = np.sinc(f_hz * dt) * np.exp(-1j * np.pi * f_hz * dt)
    expected = acceleration_response(params, SPEED, np.array([f_hz]))[:, 0] * eta0 * zoh
    np.testing.assert_allclose(fitted, expected, rtol=1e-4)


def test_stepper_moves_between_coupled_and_decoupled_keeping_the_state():
    stepper = StreamingStepper(_worn_rear(), 1e-3)
    rng = np.random.default_rng(3)
    stepper.step_block(rng.normal(scale=1e-3, size=(500, 4)))
    before = stepper.state
    assert before.shape == (44,)
    stepper.set_damping(0.22, 0.12)     # both bogies: identical again, decoupled
    assert stepper.params.is_symmetric and stepper.state.shape == (40,)
    np.testing.assert_array_equal(stepper.state, before[:40])


def test_rear_bogie_section_values_and_errors():
    params = params_from_mapping(_rear(k_zc=(0.66e6, 'N/m'), zeta_c=(0.06, '1')))
    s = params.suspension(2)
    assert s['k_zc'] == 0.66e6 and params.k_zc == 0.60e6
    assert params.bogie_zeta(2)[1] == pytest.approx(0.06)
    assert params.bogie_zeta(1) == pytest.approx((0.22, 0.12))
    # A rear damper not given is the front's part: same c, so a different ratio if k differs.
    stiffer = params_from_mapping(_rear(k_zb=(1.32e6, 'N/m')))
    assert stiffer.suspension(2)['c_zb'] == stiffer.c_zb
    for data, message in ((_rear(m_b=(3000.0, 'kg')), 'unknown parameter'),
                          (_rear(zeta_c=(0.1, '1'), c_zc=(1e4, 'N*s/m')), 'not both'),
                          (_rear(k_zc=(0.6e6, 'N')), 'unit must be'),
                          (_rear(k_zc=(-1.0, 'N/m')), 'must be positive')):
        with pytest.raises(ParameterError, match=message):
            params_from_mapping(data)
    # Damping ratios set for both bogies use each bogie's own stiffness (eq 46).
    both = params.with_damping(zeta_c=0.2)
    assert both.bogie_zeta(1)[1] == pytest.approx(0.2) and both.bogie_zeta(2)[1] == \
        pytest.approx(0.2)
    assert both.suspension(2)['c_zc'] != both.c_zc   # the rear's k_zc is stiffer
