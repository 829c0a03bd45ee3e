"""
The ``ride-vibration`` command: one subcommand per module of this package.

Each subcommand module defines ``add_parser(subparsers)`` (which sets ``func`` on its parser)
and a ``run(args) -> int``; its parser may declare ``demands``
(:mod:`ride_vibration.limits`), checked before ``run``. Errors meant for the user
(:class:`RideVibrationError`, bad arguments, a limit) become one line on stderr and exit
code 2, never a traceback; warnings are one line each, printed when the command ends well:
a command refused ends with its one error line alone (a numpy overflow on the way to a
refused value is a symptom of what the error says, not a second message);
anything else is a bug: one line and exit code 1 (the traceback with ``TRACEBACK_ENV`` set).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from typing import Sequence

from ride_vibration import __version__
from ride_vibration.argtypes import OneLineParser, one_line
from ride_vibration.limits import check_demands
from ride_vibration.errors import RideVibrationError
from ride_vibration.executable import prepare_executable

prepare_executable()  # before numpy: one BLAS thread; ``demo`` stops quietly while it starts

#: Set (to anything) to see the traceback of an internal error instead of its one line.
TRACEBACK_ENV = 'RIDE_VIBRATION_TRACEBACK'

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
    'identify',
    'calibrate',
    'health',
    'fleet',
    'track_psd',
    'track_estimate',
    'paper',
    'optimize_damping',
    'demo',
)


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every subcommand registered."""
    parser = OneLineParser(prog='ride-vibration',
                           description='Railway carbody vertical vibration and ride comfort '
                                       '(Dumitriu vehicle-track model).')
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    subparsers = parser.add_subparsers(title='commands', metavar='COMMAND',
                                       parser_class=OneLineParser)
    subparsers.required = True
    for name in SUBCOMMANDS:
        importlib.import_module(f'{__name__}.{name}').add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    prefix = f'ride-vibration {args.command}'
    held: list[str] = []
    with warnings.catch_warnings():
        # A warning is one line on stderr, never the source line Python shows with it.
        warnings.showwarning = lambda message, category, *_: held.append(
            f'{prefix}: warning: {one_line(message)}\n')
        try:
            check_demands(args)
            code = int(args.func(args) or 0)
            sys.stderr.writelines(held)
            return code
        except RideVibrationError as exc:
            sys.stderr.write(f'{prefix}: error: {one_line(exc)}\n')
            return 2
        except OSError as exc:  # an output file or folder that cannot be written
            if isinstance(exc, BrokenPipeError):
                return 0
            where = f'{exc.filename}: ' if exc.filename else ''
            sys.stderr.write(f'{prefix}: error: {where}{one_line(exc.strerror or exc)}\n')
            return 2
        except KeyboardInterrupt:
            sys.stderr.write('ride-vibration: interrupted\n')
            return 130
        except Exception as exc:  # a bug: one line (exit 1), the traceback on request
            if os.environ.get(TRACEBACK_ENV):
                raise
            sys.stderr.write(f'{prefix}: internal error: {type(exc).__name__}: '
                             f'{one_line(exc)} (set {TRACEBACK_ENV}=1 for the traceback)\n')
            return 1
