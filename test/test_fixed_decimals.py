"""fixed_rows writes the very text of Python's % operator, the hard cases included."""

from __future__ import annotations

import numpy as np
import pytest

from ride_vibration.fixed_decimals import fixed_rows

SPECIAL = [0.0, -0.0, 1e-9, -1e-9, 5e-6, -5e-6, 1.5e-5, 2.5e-8, np.nan, np.inf, -np.inf,
           1e20, -1e20, 0.125, 0.375, 123456.789, 5e-324, -5e-324, 1e15, -0.0000049999,
           9.9999995, 999.9995, -999.99951]


def percent(columns, decimals) -> str:
    """Return the rows as Python's % operator formats them."""
    form = ','.join(f'%.{d}f' for d in decimals) + '\n'
    return ''.join(form % row for row in zip(*(c.tolist() for c in columns)))


def test_rows_are_the_percent_operators_text_on_a_profile_and_hard_values():
    rng = np.random.default_rng(3)
    chainage = 1234.0 + 0.25 * np.arange(100_000)
    eta = rng.normal(scale=3.0, size=chainage.size)
    eta[:len(SPECIAL)] = SPECIAL
    chainage[-len(SPECIAL):] = SPECIAL
    text = ''.join(fixed_rows([chainage, eta], [3, 5], block=4096))
    assert text == percent([chainage, eta], [3, 5])


@pytest.mark.parametrize('decimals', [1, 3, 5])
def test_values_at_and_beside_a_half_round_as_percent_does(decimals):
    rng = np.random.default_rng(decimals)
    halves = (rng.integers(-10 ** 7, 10 ** 7, 20_000) + 0.5) / 10 ** decimals
    values = np.concatenate([halves, np.nextafter(halves, np.inf),
                             np.nextafter(halves, -np.inf), rng.normal(scale=1e6, size=10_000)])
    assert ''.join(fixed_rows([values], [decimals])) == percent([values], [decimals])


def test_no_rows_is_no_text():
    assert ''.join(fixed_rows([np.zeros(0), np.zeros(0)], [3, 5])) == ''
