"""Comfort classes: the EN 12299 scale for N values and the Sperling ride-quality scale."""

from __future__ import annotations

import math

from ride_vibration.errors import RideVibrationError

#: EN 12299 comfort scale for N: upper bounds of half-open intervals [lo, hi).
EN12299_SCALE = (
    (1.0, 'very comfortable'),
    (2.0, 'comfortable'),
    (4.0, 'medium'),
    (5.0, 'uncomfortable'),
    (math.inf, 'very uncomfortable'),
)

#: Sperling's ride-quality scale (vehicle), marks and their meaning.
SPERLING_SCALE = (
    (1.0, 'very good'),
    (2.0, 'good'),
    (3.0, 'satisfactory'),
    (4.0, 'acceptable for running'),
    (4.5, 'not acceptable for running'),
    (5.0, 'dangerous'),
)

#: How a Wz between two marks is labelled; the first is the default.
SPERLING_RULES = ('ceil', 'floor')


def en12299_class(n: float | None) -> str | None:
    """Return the EN 12299 comfort class of a comfort index N (None for None or nan)."""
    if n is None or math.isnan(n):
        return None
    return next(label for bound, label in EN12299_SCALE if n < bound)


def sperling_class(wz: float | None, rule: str = 'ceil') -> str | None:
    """
    Return the Sperling label of ``wz`` (None for None or nan).

    The scale gives meanings at marks only; between two marks 'ceil' (default, the cautious
    reading) takes the worse mark (Wz = 2.4 is 'satisfactory', above 4.5 'dangerous'),
    'floor' the better one (Wz = 2.4 is 'good', below 1 'very good').
    """
    if rule not in SPERLING_RULES:
        raise RideVibrationError(f'unknown Sperling rule {rule!r}; choose one of '
                                 f'{", ".join(SPERLING_RULES)}')
    if wz is None or math.isnan(wz):
        return None
    if rule == 'ceil':
        return next((label for mark, label in SPERLING_SCALE if wz <= mark),
                    SPERLING_SCALE[-1][1])
    return next((label for mark, label in reversed(SPERLING_SCALE) if wz >= mark),
                SPERLING_SCALE[0][1])
