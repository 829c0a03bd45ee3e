"""
Argparse value types shared by the command line (``cli/``) and the ROS executables (``ros/``).

Here, below both, so that neither imports the other (the CLI drives the ROS shell, never the
reverse).
"""

from __future__ import annotations

import argparse
import math
import sys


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


def one_line(text: object) -> str:
    """Return ``text`` on one line: a parser's multi-line report joined with ' | '."""
    return ' | '.join(line.strip() for line in str(text).splitlines() if line.strip())


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (``PROG: error: ...``) and exit code 2."""

    def error(self, message: str) -> None:  # noqa: D102 (argparse API)
        sys.stderr.write(f'{self.prog}: error: {one_line(message)}\n')
        sys.exit(2)
