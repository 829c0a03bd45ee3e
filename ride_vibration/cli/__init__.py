"""
The ``ride-vibration`` command: one subcommand per module of this package.

Each subcommand module defines ``add_parser(subparsers)`` (which sets ``func`` on its parser)
and a ``run(args) -> int``. Errors meant for the user (:class:`RideVibrationError`, bad
arguments) become one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

from ride_vibration import __version__
from ride_vibration.errors import RideVibrationError

#: Subcommand modules, in the order ``--help`` lists them.
SUBCOMMANDS = (
    'modes',
    'response',
    'psd',
    'weighting',
    'comfort',
    'bench',
    'simulate',
    'analyze',
    'track_psd',
    'paper',
    'optimize_damping',
    'demo',
)


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:  # noqa: D102 (argparse API)
        sys.stderr.write(f'{self.prog}: error: {message}\n')
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every subcommand registered."""
    parser = _Parser(prog='ride-vibration',
                     description='Railway carbody vertical vibration and ride comfort '
                                 '(Dumitriu vehicle-track model).')
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    subparsers = parser.add_subparsers(title='commands', metavar='COMMAND',
                                       parser_class=_Parser)
    subparsers.required = True
    for name in SUBCOMMANDS:
        importlib.import_module(f'{__name__}.{name}').add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RideVibrationError as exc:
        sys.stderr.write(f'ride-vibration {args.command}: error: {exc}\n')
        return 2
    except OSError as exc:  # an output file or folder that cannot be written
        where = f'{exc.filename}: ' if exc.filename else ''
        sys.stderr.write(f'ride-vibration {args.command}: error: {where}'
                         f'{exc.strerror or exc}\n')
        return 2
    except KeyboardInterrupt:
        sys.stderr.write('ride-vibration: interrupted\n')
        return 130
    except BrokenPipeError:
        return 0
