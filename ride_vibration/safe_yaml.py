"""
YAML from untrusted files (configs, bag metadata) parsed with limits, errors in one line.

PyYAML's ``safe_load`` builds anchors and aliases into shared objects: a 3 KB file of nested
aliases ("billion laughs") becomes a structure of 10^9 nodes that the first walk over it (or
an error message that prints it) expands. Deep nesting ends in a RecursionError traceback.
``load`` walks the parser's events first and refuses aliases (neither rosbag2 nor a vehicle
file uses them), nesting deeper than ``MAX_DEPTH``, more than ``MAX_NODES`` nodes and texts
longer than ``MAX_BYTES``, then builds the document; every parser error becomes a
``RideVibrationError`` of one line. Numbers are left as YAML reads them (``.inf`` and 1e400
are float inf): ``finite_int`` checks the integer fields of a file.
"""

from __future__ import annotations

import math
import pathlib
from typing import Any

import yaml

from ride_vibration.bounded_file import read_bounded
from ride_vibration.errors import RideVibrationError

#: Deeper than any real metadata.yaml (6 levels) or parameter file (3), far below Python's
#: recursion limit.
MAX_DEPTH = 64
#: A metadata.yaml of a bag of thousands of files is a few hundred kB and some 10^4 nodes.
MAX_BYTES = 8 * 2 ** 20
MAX_NODES = 200_000
# libyaml where PyYAML has it (the pure-Python scanner takes minutes on a long flow list).
_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
_OPEN = (yaml.SequenceStartEvent, yaml.MappingStartEvent)
_CLOSE = (yaml.SequenceEndEvent, yaml.MappingEndEvent)


def _one_line(err: yaml.YAMLError) -> str:
    """Return a parser error as one line: the problem and where it is."""
    if isinstance(err, yaml.MarkedYAMLError):
        problem = err.problem or err.context or 'syntax error'
        mark = err.problem_mark or err.context_mark
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        return ' '.join(f'{problem}{where}'.split())
    return ' '.join(str(err).split()) or 'syntax error'


def _check(text: str) -> None:
    """Walk the parser's events once: refuse aliases, deep nesting and too many nodes."""
    depth = nodes = 0
    for event in yaml.parse(text, Loader=_LOADER):
        if isinstance(event, yaml.AliasEvent):
            raise ValueError(f'aliases (*{event.anchor}) are not accepted, at line '
                             f'{event.start_mark.line + 1}')
        if isinstance(event, _OPEN):
            depth += 1
            if depth > MAX_DEPTH:
                raise ValueError(f'nested deeper than {MAX_DEPTH} levels, at line '
                                 f'{event.start_mark.line + 1}')
        elif isinstance(event, _CLOSE):
            depth -= 1
        nodes += 1
        if nodes > MAX_NODES:
            raise ValueError(f'more than {MAX_NODES} nodes')


def load(text: str, where: str) -> Any:
    """Return the document of ``text``; ``where`` names the file in the one-line errors."""
    if len(text) > MAX_BYTES:
        raise RideVibrationError(f'{where}: larger than {MAX_BYTES // 2 ** 20} MiB, not read')
    if '\x00' in text:
        raise RideVibrationError(f'{where}: not a text file (it holds NUL bytes)')
    try:
        _check(text)
        return yaml.load(text, Loader=_LOADER)  # checked: no aliases, shallow, bounded
    except yaml.YAMLError as err:
        raise RideVibrationError(f'{where}: not valid YAML ({_one_line(err)})') from None
    except ValueError as err:
        raise RideVibrationError(f'{where}: not valid YAML ({err})') from None


def read_text(path: str | pathlib.Path) -> str:
    """Return a UTF-8 text file of at most ``MAX_BYTES`` (refused unless a regular file)."""
    raw = read_bounded(path, MAX_BYTES)
    try:
        return raw.decode('utf-8')
    except UnicodeDecodeError:
        raise RideVibrationError(f'{path}: not a UTF-8 text file') from None


def load_file(path: str | pathlib.Path) -> Any:
    """Read and parse a YAML file with ``read_text``'s and ``load``'s limits."""
    return load(read_text(path), str(path))


def finite_int(value: Any, what: str, low: int = 0, high: int = 2 ** 63 - 1) -> int:
    """Return ``value`` as an int in [low, high]; refuse inf, NaN, fractions, text, bools."""
    if isinstance(value, bool):
        raise RideVibrationError(f'{what} {value!r} is not a number')
    if isinstance(value, float):
        if not math.isfinite(value) or value != int(value):
            raise RideVibrationError(f'{what} {value!r} is not a whole finite number')
        value = int(value)
    elif isinstance(value, str):
        try:
            value = int(value.strip())
        except ValueError:
            raise RideVibrationError(f'{what} {value[:40]!r} is not a whole number') from None
    elif not isinstance(value, int):
        raise RideVibrationError(f'{what} is not a number ({type(value).__name__})')
    if not low <= value <= high:
        raise RideVibrationError(f'{what} {value} is outside [{low}, {high}]')
    return value
