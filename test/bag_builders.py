"""
Test-only message builders: CDR bytes from nested dicts, through rosbags' Jazzy typestore.

Not in the package: the package writes what ROS or the vectorised encoder (``encode_rows``)
produced; tests need a short way to spell any message by hand.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from rosbags.typesys.store import Typestore

from ride_vibration.bag.cdr import SCALARS, TIME_TYPES
from ride_vibration.bag.msgdefs import jazzy_typestore
from ride_vibration.errors import RideVibrationError

_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4  # rosbags' field kinds


def _fields(store: Typestore, msgtype: str) -> list[tuple[str, tuple[int, Any]]]:
    try:
        return store.fielddefs[msgtype][1]
    except KeyError:
        raise RideVibrationError(f'unknown message type {msgtype!r}') from None


def _default(store: Typestore, desc: tuple[int, Any]) -> Any:
    kind, spec = desc
    if kind == _BASE:
        name = spec[0]
        if name == 'string':
            return ''
        if name == 'bool':
            return False
        return 0.0 if name.startswith('float') else 0
    if kind == _NAME:
        return build(spec, {}, store)
    sub, length = spec
    if sub[0] == _BASE and sub[1][0] in SCALARS:
        return np.zeros(length if kind == _ARRAY else 0, SCALARS[sub[1][0]])
    return [_default(store, sub) for _ in range(length)] if kind == _ARRAY else []


def _convert(store: Typestore, desc: tuple[int, Any], value: Any, path: str) -> Any:
    kind, spec = desc
    if kind == _NAME:
        return build(spec, value, store, path)
    if kind == _BASE:
        name = spec[0]
        if name == 'string':
            return str(value)
        if name == 'bool':
            return bool(value)
        return float(value) if name.startswith('float') else int(value)
    sub, length = spec
    if sub[0] == _BASE and sub[1][0] in SCALARS:
        array = np.asarray(value, SCALARS[sub[1][0]])
        if kind == _ARRAY and array.shape != (length,):
            raise RideVibrationError(f'{path}: expected {length} values, got {array.size}')
        return array
    items = [_convert(store, sub, item, f'{path}[{i}]') for i, item in enumerate(value)]
    if kind == _ARRAY and len(items) != length:
        raise RideVibrationError(f'{path}: expected {length} items, got {len(items)}')
    return items


def build(msgtype: str, value: Mapping[str, Any] | Any, store: Typestore | None = None,
          path: str = '') -> Any:
    """
    Return a typestore message of ``msgtype`` from nested dicts; missing fields default.

    A ``builtin_interfaces/msg/Time`` or ``Duration`` may also be given as integer ns.
    """
    store = store or jazzy_typestore()
    cls = store.types.get(msgtype)
    if cls is None:
        raise RideVibrationError(f'unknown message type {msgtype!r}')
    if isinstance(value, cls):
        return value
    if msgtype in TIME_TYPES and isinstance(value, (int, np.integer)):
        sec, nanosec = divmod(int(value), 1_000_000_000)
        return cls(sec=sec, nanosec=nanosec)
    if not isinstance(value, Mapping):
        raise RideVibrationError(f'{path or msgtype}: expected a mapping of fields, got '
                                 f'{type(value).__name__}')
    fields = _fields(store, msgtype)
    names = {name for name, _ in fields}
    unknown = set(value) - names
    if unknown:
        raise RideVibrationError(f'{path or msgtype}: unknown field(s) {sorted(unknown)}')
    kwargs = {}
    for name, desc in fields:
        sub = f'{path}.{name}' if path else name
        kwargs[name] = (_convert(store, desc, value[name], sub) if name in value
                        else _default(store, desc))
    return cls(**kwargs)


def serialize(msgtype: str, value: Mapping[str, Any] | Any,
              store: Typestore | None = None) -> bytes:
    """Return the CDR bytes of a message given as nested dicts (or a typestore message)."""
    store = store or jazzy_typestore()
    return bytes(store.serialize_cdr(build(msgtype, value, store), msgtype))


def deserialize(msgtype: str, data: bytes | memoryview, store: Typestore | None = None) -> Any:
    """Return the typestore message that CDR ``data`` of ``msgtype`` holds."""
    store = store or jazzy_typestore()
    return store.deserialize_cdr(data, msgtype)


def write_message(bag, topic: str, timestamp_ns: int, value: Mapping[str, Any] | Any) -> None:
    """Serialize a message given as nested dicts and write it to a ``BagWriter``."""
    bag.write(topic, timestamp_ns, serialize(bag.topics[topic].msgtype, value))
