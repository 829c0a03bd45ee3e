"""Argument helpers shared by the subcommands: parsing, validation and output."""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from typing import Any, Mapping, Sequence

import numpy as np

from ride_vibration.errors import RideVibrationError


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


def float_list(text: str) -> list[float]:
    """Parse comma-separated positive finite numbers, e.g. ``1,2.5,8`` (an argparse type)."""
    items = [item.strip() for item in text.split(',') if item.strip()]
    if not items:
        raise argparse.ArgumentTypeError('expected comma-separated numbers')
    return [positive_float(item) for item in items]


def add_command(subparsers: Any, name: str, func: Any, help_text: str,
                description: str | None = None) -> argparse.ArgumentParser:
    """Register a subcommand parser that runs ``func(args)``."""
    parser = subparsers.add_parser(name, help=help_text, description=description or help_text)
    parser.set_defaults(func=func, command=name)
    return parser


def add_frequency_arguments(parser: argparse.ArgumentParser, fmin: float = 0.1,
                            fmax: float = 30.0, df: float = 0.05) -> None:
    """``--freqs F1,F2,...`` or ``--fmin/--fmax/--df`` (Hz)."""
    group = parser.add_argument_group('frequencies (Hz)')
    group.add_argument('--freqs', type=float_list, help='explicit list, e.g. 1,2.5,8')
    group.add_argument('--fmin', type=positive_float, default=fmin,
                       help=f'lowest frequency (default {fmin})')
    group.add_argument('--fmax', type=positive_float, default=fmax,
                       help=f'highest frequency (default {fmax})')
    group.add_argument('--df', type=positive_float, default=df,
                       help=f'frequency step (default {df})')


def frequencies(args: argparse.Namespace) -> np.ndarray:
    """Return the frequency grid asked for by :func:`add_frequency_arguments`."""
    if args.freqs is not None:
        return np.asarray(args.freqs, dtype=float)
    if args.fmax <= args.fmin:
        raise RideVibrationError(f'--fmax ({args.fmax}) must be above --fmin ({args.fmin})')
    count = int(math.floor((args.fmax - args.fmin) / args.df + 1e-9)) + 1
    if count > 1_000_000:
        raise RideVibrationError(f'{count} frequencies is too many; raise --df')
    return args.fmin + args.df * np.arange(count)


def add_output_arguments(parser: argparse.ArgumentParser, csv_output: bool = True) -> None:
    """``--json`` / ``--csv`` (mutually exclusive) and ``--plot FILE.png``."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument('--json', action='store_true', help='print JSON on stdout')
    if csv_output:
        group.add_argument('--csv', action='store_true', help='print CSV on stdout')
    parser.add_argument('--plot', metavar='FILE.png', help='write a PNG plot')


def print_json(data: Mapping[str, Any]) -> None:
    """Print ``data`` as JSON (numpy arrays and scalars converted)."""
    json.dump(data, sys.stdout, indent=1, default=_jsonable)
    sys.stdout.write('\n')


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f'not JSON serialisable: {type(value).__name__}')


def print_csv(header: Sequence[str], columns: Sequence[Sequence[float]]) -> None:
    """Print columns as CSV with a header row."""
    writer = csv.writer(sys.stdout, lineterminator='\n')
    writer.writerow(header)
    for row in zip(*columns):
        writer.writerow([f'{value:.10g}' for value in row])


def plot_path(path: str | None) -> str | None:
    """Check that a ``--plot`` path is a PNG file name."""
    if path is not None and not path.lower().endswith('.png'):
        raise RideVibrationError(f'--plot must name a .png file, got {path!r}')
    return path
