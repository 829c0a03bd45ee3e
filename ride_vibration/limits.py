"""
Resource limits of the command line: what one request may cost before it is refused.

A subcommand states its *demands* (how many model steps, frequencies, profile samples, bag
messages ... its options ask for), computed from the options alone in floating point, so
that ``--duration 1e300`` is an infinite demand, never an overflow or an allocation.
:func:`check_demands` runs before the subcommand does (``cli.main``) and refuses a request
above a :class:`Limit` with one line that names the options, the amount and the limit.
Subcommands whose demands depend on their input (a CSV's length) call :func:`require`
once they know it, before the work. The limits are in this one table (docs/command-line.md,
"Limits").
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from typing import Callable, Iterable

from ride_vibration.errors import LimitError


@dataclasses.dataclass(frozen=True)
class Limit:
    """The most of one kind of work a request may ask for, and what that much would cost."""

    name: str
    maximum: float
    cost: str


@dataclasses.dataclass(frozen=True)
class Demand:
    """How much of a limit's work the options ask for."""

    limit: Limit
    amount: float
    options: str


# Costs measured with `ride-vibration simulate/psd` on the development machine (2 cores).
MODEL_STEPS = Limit('model steps', 1e8,
                    'about 50 bytes and 2 µs each: 5 GB of memory and minutes of computing')
PROFILE_SAMPLES = Limit('track profile samples', 1e8,
                        'at 0.25 m spacing, 25 000 km of track; 16 bytes each and more to '
                        'write')
BAG_MESSAGES = Limit('bag messages', 1e8, 'about 140 bytes each: 14 GB of bag')
FREQUENCIES = Limit('frequencies', 1e6, 'about 1.3 kB each while computed: 1.3 GB')
SPEEDS = Limit('speeds', 500, 'one damping map over the ratio grid each')
DAMPING_MAP = Limit('damping-map evaluations', 3e7,
                    'about 160 bytes each: 5 GB of memory and minutes of computing')
SECTIONS = Limit('sections', 1e4, 'one Welch fit and one report row each')
LOCAL_WORKERS = Limit('local worker processes', 2 * (os.cpu_count() or 1),
                      'twice the CPUs here: each a Python process of ~150 MB')
INPUT_BYTES = Limit('bytes of input', 1e9,
                    'read whole into memory: about 5e7 samples, several GB while parsed')
LIVE_SECONDS = Limit('seconds of live run', 86400.0,
                     'one day: the recorded bag grows by about 5 MB a minute')
INPUT_LINE_BYTES = Limit('bytes in one line of input', 1e6,
                         'a survey or record row holds under 100 bytes, a header a few '
                         'names: a longer line is no such file, and costs its size many '
                         'times over once read whole')
CLOCK_RATE = Limit('clock messages a second', 1000.0,
                   'the node ticks at most 1000 times a second (tick_rate): a faster /clock '
                   'only loads the middleware and every subscriber')
FOLDER_DEPTH = Limit('folder levels', 100, 'a bag tree is a few levels deep; deeper is a '
                     'mistake or a trap')
FOLDERS = Limit('folders searched', 1e5, 'one listing each: seconds on a local disk, '
                'minutes on a network one')

SURVEY_GRID_SAMPLES = Limit('survey grid samples', 2e7,
                            'a survey resampled at its median spacing for its spectrum: 5000 '
                            'km at 0.25 m; about 50 bytes each while estimated: 1 GB')

#: Physical ranges of measured values: not costs, but where a value stops being a measurement
#: and its arithmetic over- or underflows. A vehicle's modes on its track lie within
#: 0.01-1000 Hz (carbody bounce near 1 Hz, the model's highest track mode under 600 Hz).
MODAL_FREQUENCY_HZ = (0.01, 1000.0)
#: 1-σ uncertainty of a measured modal frequency, relative: a modal test resolves no better
#: than 1 ppm, and an uncertainty above the frequency itself says nothing.
MODAL_UNCERTAINTY = (1e-6, 1.0)

#: Every limit, in the order docs/command-line.md lists them.
LIMITS = (MODEL_STEPS, PROFILE_SAMPLES, BAG_MESSAGES, FREQUENCIES, SPEEDS, DAMPING_MAP,
          SECTIONS, LOCAL_WORKERS, INPUT_BYTES, INPUT_LINE_BYTES, LIVE_SECONDS, CLOCK_RATE,
          FOLDER_DEPTH, FOLDERS, SURVEY_GRID_SAMPLES)

#: The type of a subcommand's demand function.
Demands = Callable[[argparse.Namespace], Iterable[Demand]]


def limit_message(limit: Limit, amount: float, options: str) -> str:
    """Return the one line that refuses ``amount`` of ``limit``'s work asked for by ``options``."""
    return (f'{options} asks for {amount:.3g} {limit.name}; the limit is '
            f'{limit.maximum:.3g} ({limit.cost})')


def require(limit: Limit, amount: float, options: str) -> None:
    """Raise :class:`LimitError` unless ``amount`` (NaN and inf included) is within ``limit``."""
    if not amount <= limit.maximum:
        raise LimitError(limit_message(limit, amount, options))


def too_large(limit: Limit, options: str) -> Callable[[float], LimitError]:
    """Return the maker of ``limit``'s error for ``options`` (a file's size, say) above it."""
    return lambda amount: LimitError(limit_message(limit, amount, options))


def too_long(limit: Limit, source: str) -> Callable[[int, int], LimitError]:
    """
    Return the maker of ``limit``'s error for line ``line`` of ``source`` above it.

    The line's length is known only to be above the limit (it is not read to its end).
    """
    return lambda line, length: LimitError(
        f'{source}:{line}: more than {limit.maximum:.3g} {limit.name}; the limit is '
        f'{limit.maximum:.3g} ({limit.cost})')


def check_demands(args: argparse.Namespace) -> None:
    """Refuse the request if any demand its subcommand declared is above its limit."""
    demands: Demands | None = getattr(args, 'demands', None)
    for demand in demands(args) if demands else ():
        require(demand.limit, demand.amount, demand.options)
