"""
Argparse value types shared by the command line (``cli/``) and the ROS executables (``ros/``).

Here, below both, so that neither imports the other (the CLI drives the ROS shell, never the
reverse).
"""

from __future__ import annotations

import argparse
import math


def positive_float(text: str) -> float:
    """Parse a finite number > 0 (an argparse type)."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f'must be > 0, got {text!r}')
    return value


def non_negative_float(text: str) -> float:
    """Parse a finite number >= 0 (an argparse type)."""
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f'must be >= 0, got {text!r}')
    return value


def finite_float(text: str) -> float:
    """Parse a finite number (an argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'must be finite, got {text!r}')
    return value
