"""
Rows of floats as fixed-point text: the bytes of Python's ``'%.Nf' % value``, built in numpy.

Python's float formatting costs half a microsecond a value (most of a second for the
800 000 rows of an hour's track estimate); here the digits come from integer arithmetic on
whole arrays. ``'%.Nf'`` rounds the exact binary value to N decimals (ties to even), and so
does the nearest integer to ``y = v·10^N`` wherever ``y`` lies further from a half than
eight times its own rounding (2^-53 of it): those values are written from ``rint(|y|)``. The
others (near a half, non-finite, or too large for an exact integer) are formatted by Python
itself, one by one. A negative value is signed even where it rounds to zero, as ``%`` does.
"""

from __future__ import annotations

from typing import Iterator, Sequence

import numpy as np

#: The byte that stands for no character while rows are built (none of the text holds it).
_NONE = 0
#: |v·10^N| below this converts to an exact integer with room for its rounding error.
_EXACT = 2.0 ** 50


def fixed_rows(columns: Sequence[np.ndarray], decimals: Sequence[int],
               block: int = 1 << 14) -> Iterator[str]:
    """
    Yield the rows of ``columns`` as text, ``block`` rows at a time.

    Each row is its values formatted as ``'%.{d}f'`` (``d`` that column's ``decimals``, at
    least 1), joined by commas, ended by a newline: the text of Python's ``%`` operator.
    """
    n = len(columns[0])
    for start in range(0, n, block):
        parts = []
        for k, (values, d) in enumerate(zip(columns, decimals)):
            parts.append(_field(np.asarray(values[start:start + block], dtype=float), d))
            end = ',' if k < len(columns) - 1 else '\n'
            parts.append(np.full((1, parts[-1].shape[1]), ord(end), np.uint8))
        text = np.concatenate(parts).T.ravel()
        yield text[text != _NONE].tobytes().decode('ascii')


def _field(values: np.ndarray, decimals: int) -> np.ndarray:
    """
    Return the values as right-aligned ``'%.{decimals}f'`` text: (width, n) bytes.

    Character by character, each a contiguous row of all the values (the digits by scalar
    division of unsigned integers, which numpy vectorizes; a row per value is transposed
    once at the end).
    """
    scaled = np.abs(values * 10.0 ** decimals)
    with np.errstate(invalid='ignore'):
        exact = (scaled < _EXACT) & (np.abs(scaled - np.floor(scaled) - 0.5)
                                     > scaled * 2.0 ** -50)
    units = np.rint(np.where(exact, scaled, 0.0)).astype(np.int64)
    whole = units // 10 ** decimals
    fraction = units - 10 ** decimals * whole
    digits = 1 + np.searchsorted(10 ** np.arange(1, 19, dtype=np.int64), whole, 'right')
    width = int(digits.max(initial=1))
    others = np.flatnonzero(~exact).tolist()
    texts = [('%.*f' % (decimals, values[i])).encode('ascii') for i in others]
    span = max([1 + width + 1 + decimals, *map(len, texts)])
    cells = np.full((span, values.size), _NONE, np.uint8)
    point = span - decimals - 1
    cells[point + 1:] = _digit_rows(fraction, decimals)
    cells[point] = ord('.')
    cells[point - width:point] = _digit_rows(whole, width) * (
        np.arange(width)[:, None] >= width - digits)
    negative = np.flatnonzero(np.signbit(values))
    cells[point - 1 - digits[negative], negative] = ord('-')
    for i, text in zip(others, texts):
        cells[:, i] = _NONE
        cells[span - len(text):, i] = np.frombuffer(text, np.uint8)
    return cells


def _digit_rows(units: np.ndarray, count: int) -> np.ndarray:
    """Return the ``count`` last ASCII digits of ``units`` (integers >= 0), (count, n)."""
    rest = units.astype(np.uint32 if units.max(initial=0) < 2 ** 32 else np.int64)
    rows = np.empty((count, units.size), np.uint8)
    for j in range(count - 1, -1, -1):
        quotient = rest // 10   # numpy divides by a scalar fast, but not ``%``
        rows[j] = rest - 10 * quotient
        rest = quotient
    return rows + np.uint8(ord('0'))
