"""
Message definitions and type hashes for MCAP schemas, without rclpy.

The schema text is built as rosbag2's MCAP plugin builds it: the type's own ``.msg`` file from
its package's share folder, then each dependency once, after a line of 80 ``=`` and
``MSG: pkg/Type``. Where no ``.msg`` file is installed, the text is generated from rosbags'
Jazzy typestore (same fields, no comments).
"""

from __future__ import annotations

import functools
import os
import pathlib
import re
import sys

from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from ride_vibration.errors import RideVibrationError

_TYPENAME = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
               'int32', 'uint32', 'int64', 'uint64', 'string'}
DELIMITER = '=' * 80 + '\n'


@functools.lru_cache(maxsize=1)
def jazzy_typestore() -> Typestore:
    """Return the shared rosbags typestore of ROS 2 Jazzy (do not register types in it)."""
    return get_typestore(Stores.ROS2_JAZZY)


def _share_dirs() -> list[pathlib.Path]:
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    return [pathlib.Path(p) / 'share' for p in dict.fromkeys(prefixes)]


def _msg_file(name: str) -> tuple[str, str] | None:
    match = _TYPENAME.match(name)
    if not match:
        return None
    package, namespace, typename = match[1], (match[2] or 'msg/').rstrip('/'), match[3]
    for share in _share_dirs():
        path = share / package / namespace / f'{typename}.msg'
        if path.is_file():
            return package, path.read_text(encoding='utf-8')
    return None


def _full_text_from_files(msgtype: str) -> str | None:
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        found = _msg_file(name)
        if found is None or depth <= 0:
            raise LookupError(name)
        package, text = found
        deps = set()
        for field_type in _FIELD_TYPE.findall(text):
            if field_type in _PRIMITIVES:
                continue
            deps.add(field_type if '/' in field_type else f'{package}/{field_type}')
        result = text
        for dep in sorted(deps):
            if dep not in seen:
                seen.add(dep)
                result += '\n' + DELIMITER + f'MSG: {dep}\n' + append(dep, depth - 1)
        return result

    try:
        return append(msgtype, 50)
    except LookupError:
        return None


@functools.lru_cache(maxsize=None)
def message_definition(msgtype: str) -> tuple[str, str]:
    """Return (schema encoding, schema text) of ``msgtype`` as rosbag2 writes it to MCAP."""
    text = _full_text_from_files(msgtype)
    if text is not None:
        return 'ros2msg', text
    store = jazzy_typestore()
    if msgtype not in store.fielddefs:
        raise RideVibrationError(f'unknown message type {msgtype!r}: no .msg file and not a '
                                 'ROS 2 Jazzy type')
    return 'ros2msg', store.generate_msgdef(msgtype, ros_version=2)[0]


@functools.lru_cache(maxsize=None)
def type_hash(msgtype: str) -> str:
    """Return the RIHS01 type description hash of a Jazzy message type ('' if unknown)."""
    store = jazzy_typestore()
    if msgtype not in store.fielddefs:
        return ''
    return store.hash_rihs01(msgtype)
