"""Argument helpers shared by the subcommands: parsing, validation and output."""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ride_vibration import strict_json
# The basic number types live below cli/ and ros/ (both use them); re-exported here.
from ride_vibration.argtypes import finite_float, non_negative_float, positive_float  # noqa: F401
from ride_vibration.limits import FREQUENCIES, Demand, Demands, require
from ride_vibration.comfort.digital import MAX_FS_HZ, MIN_FS_HZ
from ride_vibration.errors import RideVibrationError
from ride_vibration.output_file import output_path

#: Frequencies accepted (Hz): the model's modes (≤ 600 Hz), the weightings (ISO 8041 up to
#: 400 Hz) and the digital filters (up to 100 kHz) lie well inside; outside, ω⁴ and the track
#: spectra over- or underflow.
MIN_FREQUENCY_HZ = 1e-3
MAX_FREQUENCY_HZ = 1e5


def bounded_float(low: float, high: float, unit: str) -> Callable[[str], float]:
    """
    Return an argparse type for a finite number in [``low``, ``high``] ``unit``.

    For quantities whose extremes are numerically hopeless (a speed of 1e-300 km/h overflows
    the track spectrum) rather than merely expensive (those are :mod:`limits`' business).
    """
    def parse(text: str) -> float:
        value = finite_float(text)
        if not low <= value <= high:
            span = f'at least {low:g}' if math.isinf(high) else f'within {low:g}-{high:g}'
            raise argparse.ArgumentTypeError(f'must be {span} {unit}, got {text!r}')
        return value

    parse.__name__ = f'number in {low:g}-{high:g} {unit}'  # argparse names the type by it
    return parse


def bounded_int(low: int, high: int, unit: str) -> Callable[[str], int]:
    """Return an argparse type for a whole number in [``low``, ``high``] (``1e3`` accepted)."""
    def parse(text: str) -> int:
        value = finite_float(text)
        if value != int(value):
            raise argparse.ArgumentTypeError(f'not a whole number: {text!r}')
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f'must be within {low}-{high} {unit}, '
                                             f'got {text!r}')
        return int(value)

    parse.__name__ = f'whole number in {low}-{high} {unit}'
    return parse


#: An argparse type: a frequency in Hz within MIN_FREQUENCY_HZ-MAX_FREQUENCY_HZ.
frequency_hz = bounded_float(MIN_FREQUENCY_HZ, MAX_FREQUENCY_HZ, 'Hz')
#: Argparse types: a sample rate in Hz that the comfort filters can be designed for.
sample_rate_hz = bounded_float(MIN_FS_HZ, MAX_FS_HZ, 'Hz')
rate_hz = bounded_int(int(MIN_FS_HZ), int(MAX_FS_HZ), 'Hz')


#: The longest line name (``simulate --line``, ``fleet --line``): a label, not a document.
MAX_LINE_NAME = 200


def printable_name(text: str, what: str, kind: str, longest: int) -> str:
    """
    Return ``text`` if it names something: not blank, printable (one line), ``longest`` at most.

    ``what`` is the thing named ("a line"), ``kind`` the word for the text ("name"): they
    make the argparse error.
    """
    if not text.strip():
        raise argparse.ArgumentTypeError(f"must name {what}, got ''")
    if len(text) > longest or not text.isprintable():
        raise argparse.ArgumentTypeError(f'must be a printable {kind} of at most {longest} '
                                         f'characters, got {text[:40]!r}')
    return text


def line_name(text: str) -> str:
    """Parse a line's name: not blank, printable (one line), at most MAX_LINE_NAME characters."""
    return printable_name(text, 'a line', 'name', MAX_LINE_NAME)


def float_list(text: str) -> list[float]:
    """Parse comma-separated frequencies in Hz, e.g. ``1,2.5,8`` (an argparse type)."""
    items = [item.strip() for item in text.split(',') if item.strip()]
    if not items:
        raise argparse.ArgumentTypeError('expected comma-separated numbers')
    return [frequency_hz(item) for item in items]


def add_command(subparsers: Any, name: str, func: Any, help_text: str,
                description: str | None = None,
                demands: Demands | None = None) -> argparse.ArgumentParser:
    """
    Register a subcommand parser that runs ``func(args)``.

    ``demands(args)`` states the work its options ask for; ``cli.main`` checks it against the
    limits before ``func`` runs (:mod:`ride_vibration.limits`).
    """
    parser = subparsers.add_parser(name, help=help_text, description=description or help_text)
    parser.set_defaults(func=func, command=name, demands=demands)
    return parser


def add_frequency_arguments(parser: argparse.ArgumentParser, fmin: float = 0.1,
                            fmax: float = 30.0, df: float = 0.05) -> None:
    """``--freqs F1,F2,...`` or ``--fmin/--fmax/--df`` (Hz)."""
    group = parser.add_argument_group('frequencies (Hz)')
    group.add_argument('--freqs', type=float_list, help='explicit list, e.g. 1,2.5,8')
    group.add_argument('--fmin', type=frequency_hz, default=fmin,
                       help=f'lowest frequency (default {fmin})')
    group.add_argument('--fmax', type=frequency_hz, default=fmax,
                       help=f'highest frequency (default {fmax})')
    group.add_argument('--df', type=positive_float, default=df,
                       help=f'frequency step (default {df})')


def frequency_demands(args: argparse.Namespace) -> list[Demand]:
    """Return the size of the grid of :func:`add_frequency_arguments` (a ``demands``)."""
    if args.freqs is not None:
        return [Demand(FREQUENCIES, len(args.freqs), '--freqs')]
    return [Demand(FREQUENCIES, _frequency_count(args), '(--fmax - --fmin) / --df')]


def _frequency_count(args: argparse.Namespace) -> float:
    return math.floor((args.fmax - args.fmin) / args.df + 1e-9) + 1.0


def frequencies(args: argparse.Namespace) -> np.ndarray:
    """Return the frequency grid asked for by :func:`add_frequency_arguments`."""
    if args.freqs is not None:
        return np.asarray(args.freqs, dtype=float)
    if args.fmax <= args.fmin:
        raise RideVibrationError(f'--fmax ({args.fmax}) must be above --fmin ({args.fmin})')
    for demand in frequency_demands(args):  # also when a subcommand forgot its demands
        require(demand.limit, demand.amount, demand.options)
    if _frequency_count(args) < 2:
        raise RideVibrationError(f'--df ({args.df:g} Hz) leaves one frequency in --fmin..--fmax'
                                 f' ({args.fmin:g}-{args.fmax:g} Hz): lower it')
    return args.fmin + args.df * np.arange(int(_frequency_count(args)))


def add_output_arguments(parser: argparse.ArgumentParser, csv_output: bool = True) -> None:
    """``--json`` / ``--csv`` (mutually exclusive) and ``--plot FILE.png``."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument('--json', action='store_true', help='print JSON on stdout')
    if csv_output:
        group.add_argument('--csv', action='store_true', help='print CSV on stdout')
    parser.add_argument('--plot', metavar='FILE.png', help='write a PNG plot')


def print_json(data: Mapping[str, Any]) -> None:
    """Print ``data`` as strict JSON: numpy converted, NaN/inf as null (:mod:`strict_json`)."""
    sys.stdout.write(strict_json.dumps(data) + '\n')


def print_csv(header: Sequence[str], columns: Sequence[Sequence[float]]) -> None:
    """Print columns as CSV with a header row."""
    writer = csv.writer(sys.stdout, lineterminator='\n')
    writer.writerow(header)
    for row in zip(*columns):
        writer.writerow([f'{value:.10g}' for value in row])


def output_folder(path: str, option: str) -> str:
    """Create the output folder ``path`` (of ``option``) now, so that a bad one costs no work."""
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as err:  # a regular file on the way, no permission, a full disk
        raise RideVibrationError(f'{option} {path}: cannot create the folder '
                                 f'({err.strerror})') from None
    return path


def plot_path(path: str | None) -> str | None:
    """Check that a ``--plot`` path is a PNG file one may write, before any computing."""
    if path is None:
        return None
    if not path.lower().endswith('.png'):
        raise RideVibrationError(f'--plot must name a .png file, got {path!r}')
    output_path(path, '--plot')
    return path


def write_config_path(path: str | None) -> str | None:
    """Check that a ``--write-config`` path is a file one may write, before any computing."""
    if path is not None:
        output_path(path, '--write-config')
    return path
