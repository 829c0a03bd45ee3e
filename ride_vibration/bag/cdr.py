"""
CDR (little-endian XCDR1, as ROS 2 serializes) without rclpy: generic and vectorized paths.

- Single messages are rosbags' Jazzy typestore's (``serialize_cdr``, ``deserialize_cdr``);
  building one from nested dicts is a test helper (``test/bag_builders.py``).
- ``encode_rows(msgtype, stamps_ns, values)`` packs many messages of a fixed-layout type
  (every field a scalar: AccelStamped, TwistStamped, PointStamped, Clock, ...) with numpy, one
  message per row; the bytes equal the typestore's, padding zeroed.
- ``decode_columns(buf, starts, msgtype, fields)`` is the inverse for chosen fields: it walks
  the CDR layout with one offset for all messages while they share a layout (a strided read a
  field) and one offset per message where they do not, so frame ids of any length and
  sequences of scalars before the wanted field are fine.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np
from rosbags.typesys.store import Typestore

from ride_vibration.bag.msgdefs import jazzy_typestore
from ride_vibration.errors import RideVibrationError

ENCAPSULATION_LE = b'\x00\x01\x00\x00'
_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4
SCALARS = {
    'bool': '<u1', 'byte': '<u1', 'char': '<u1', 'int8': '<i1', 'uint8': '<u1',
    'int16': '<i2', 'uint16': '<u2', 'int32': '<i4', 'uint32': '<u4', 'int64': '<i8',
    'uint64': '<u8', 'float32': '<f4', 'float64': '<f8',
}
TIME_TYPES = ('builtin_interfaces/msg/Time', 'builtin_interfaces/msg/Duration')


def _fields(store: Typestore, msgtype: str) -> list[tuple[str, tuple[int, Any]]]:
    try:
        return store.fielddefs[msgtype][1]
    except KeyError:
        raise RideVibrationError(f'unknown message type {msgtype!r}') from None


# -- fixed layouts, vectorized -----------------------------------------------------------------


def _align(offset: Any, size: int) -> Any:
    """Align a payload offset (from the end of the encapsulation header) to ``size``."""
    return offset + (-offset) % size


def fixed_layout(msgtype: str, frame_id: str = '',
                 store: Typestore | None = None) -> tuple[int, list[tuple[str, str, int]]]:
    """
    Return (payload size, [(field path, dtype, offset)]) of a type made of scalars.

    Every string field holds ``frame_id`` (a stamped type has one: ``header.frame_id``).
    Offsets count from the start of the message bytes (encapsulation header included).
    """
    store = store or jazzy_typestore()
    leaves: list[tuple[str, str, int]] = []
    text = frame_id.encode('utf-8') + b'\x00'

    def walk(name: str, prefix: str, offset: int) -> int:
        for field, (kind, spec) in _fields(store, name):
            path = f'{prefix}{field}'
            if kind == _NAME:
                offset = walk(spec, path + '.', offset)
            elif kind == _BASE and spec[0] in SCALARS:
                dtype = SCALARS[spec[0]]
                size = np.dtype(dtype).itemsize
                offset = _align(offset, size)
                leaves.append((path, dtype, 4 + offset))
                offset += size
            elif kind == _BASE and spec[0] == 'string':
                offset = _align(offset, 4)
                leaves.append((path, 'string', 4 + offset))
                offset += 4 + len(text)
            elif kind == _ARRAY and spec[0][0] == _BASE and spec[0][1][0] in SCALARS:
                # A fixed-size array of scalars (Imu's covariances): no length prefix.
                dtype = SCALARS[spec[0][1][0]]
                size = np.dtype(dtype).itemsize
                offset = _align(offset, size)
                for i in range(spec[1]):
                    leaves.append((f'{path}[{i}]', dtype, 4 + offset + i * size))
                offset += spec[1] * size
            else:
                raise RideVibrationError(f'{msgtype} has a sequence or array ({path}): not a '
                                         'fixed layout')
        return offset

    return 4 + walk(msgtype, '', 0), leaves


def encode_rows(msgtype: str, stamps_ns: Sequence[int] | np.ndarray,
                values: Mapping[str, Sequence[float] | np.ndarray | float],
                frame_id: str = '', store: Typestore | None = None) -> np.ndarray:
    """
    Return N messages of a fixed-layout type as an (N, size) uint8 array of CDR bytes.

    ``stamps_ns`` fills the type's header stamp (or, for rosgraph_msgs/Clock, ``clock``);
    ``values`` maps field paths (``'accel.linear.z'``) to arrays or scalars; other fields are 0.
    """
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    size, leaves = fixed_layout(msgtype, frame_id, store)
    paths = {path for path, _, _ in leaves}
    unknown = set(values) - paths
    if unknown:
        raise RideVibrationError(f'{msgtype} has no field(s) {sorted(unknown)}')
    stamp = 'clock' if 'clock.sec' in paths else 'header.stamp'
    if f'{stamp}.sec' not in paths:
        raise RideVibrationError(f'{msgtype} has no header stamp')
    rows = np.zeros((stamps.size, size), np.uint8)
    rows[:, :4] = np.frombuffer(ENCAPSULATION_LE, np.uint8)
    sec, nanosec = np.divmod(stamps, 1_000_000_000)
    columns: dict[str, Any] = dict(values)
    columns[f'{stamp}.sec'] = sec
    columns[f'{stamp}.nanosec'] = nanosec
    text = np.frombuffer(frame_id.encode('utf-8') + b'\x00', np.uint8)
    for path, dtype, offset in leaves:
        if dtype == 'string':
            rows[:, offset:offset + 4].view('<u4')[:, 0] = text.size
            rows[:, offset + 4:offset + 4 + text.size] = text
            continue
        if path in columns:
            width = np.dtype(dtype).itemsize
            rows[:, offset:offset + width].view(dtype)[:, 0] = columns[path]
    return rows


def _spacing(starts: np.ndarray | range) -> tuple[np.ndarray | range, int | None]:
    """Return ``starts`` (an int64 array, or a range) and their step if it is one, else None."""
    if isinstance(starts, range) and starts.step > 0:
        return starts, starts.step
    starts = np.asarray(starts, np.int64)
    if starts.size < 2:
        return starts, 1
    steps = np.diff(starts)
    step = int(steps[0])
    return starts, step if step > 0 and np.all(steps == step) else None


def _steady(values: np.ndarray) -> int | np.ndarray:
    """Return ``values`` as one int if they are all equal, else as int64."""
    if values.size and values.min() == values.max():
        return int(values[0])
    return values.astype(np.int64)


def _take(buf: np.ndarray, starts: np.ndarray | range, stride: int | None,
          offset: int | np.ndarray, dtype: str, copy: bool = True) -> np.ndarray:
    """
    Return the ``dtype`` value at ``offset`` (one for all messages, or one each) of each.

    Evenly spaced messages with a common offset are read through one strided view (copied
    unless ``copy`` is false); else through a view with a ``dtype`` item at every byte,
    indexed once per message.
    """
    count = len(starts)
    if not count:
        return np.zeros(0, dtype)
    width = np.dtype(dtype).itemsize
    if stride is not None and isinstance(offset, int):
        first = int(starts[0]) + offset
        if first + (count - 1) * stride + width > buf.size:
            raise IndexError
        view = np.ndarray(count, dtype, buf, first, (stride,))
        return view.copy() if copy else view
    if isinstance(starts, range):
        starts = np.arange(starts.start, starts.stop, starts.step, np.int64)
    return np.ndarray(max(buf.size - width + 1, 0), dtype, buf, 0, (1,))[starts + offset]


def decode_columns(buf: np.ndarray, starts: np.ndarray | range, msgtype: str,
                   fields: Sequence[str], store: Typestore | None = None,
                   sizes: np.ndarray | int | None = None) -> dict[str, np.ndarray]:
    """
    Return the chosen fields of the messages at ``starts`` (byte offsets into ``buf``).

    A field is a dotted path to a scalar, or to a Time/Duration (returned as int64 ns). The
    messages must be little-endian CDR; a field after a sequence of non-scalars, or a string
    field, is refused (read those with the per-message path). ``sizes`` (the message lengths,
    one int for all) are checked to hold the fields.

    Messages of one layout (strings and sequences before the fields of one length in all, as
    in fixed-size types such as AccelStamped with one frame id) at evenly spaced ``starts``
    (a range, or an array) are read with one strided view a field; scattered ones of one
    size are first gathered into rows, one copy each. Other messages cost a gather a field.
    """
    store = store or jazzy_typestore()
    starts, stride = _spacing(starts)
    try:
        buf, starts, stride = _gather_rows(buf, starts, stride, sizes)
        if np.any(_take(buf, starts, stride, 1, '<u1', False) != 1):
            raise RideVibrationError(f'{msgtype} messages are not little-endian CDR; read '
                                     'them with messages()')
        walk = _LayoutWalk(buf, starts, stride, msgtype, fields, store)
        walk.walk(msgtype, '')
        if sizes is not None and np.any(4 + walk.offset > sizes):
            raise IndexError
    except IndexError:
        raise RideVibrationError(f'a {msgtype} message is shorter than its layout') from None
    missing = walk.wanted - set(walk.found)
    if missing:
        raise RideVibrationError(f'{msgtype} has no scalar field(s) {sorted(missing)}')
    return {path: walk.found[path] for path in fields}


def _gather_rows(buf: np.ndarray, starts: np.ndarray | range, stride: int | None,
                 sizes: np.ndarray | int | None
                 ) -> tuple[np.ndarray, np.ndarray | range, int | None]:
    """Return ``buf``, ``starts`` and their stride, scattered messages of one size gathered."""
    row = None if stride is not None or sizes is None else _steady(
        np.broadcast_to(sizes, len(starts)))
    if isinstance(row, int) and row > 0:  # scattered rows of one size: gather them once
        buf = np.ndarray(max(buf.size - row + 1, 0), f'V{row}', buf, 0, (1,))[starts]
        buf = buf.view(np.uint8)
        starts, stride = range(0, buf.size, row), row
    return buf, starts, stride


class _LayoutWalk:
    """
    A walk of a type's CDR layout over all the messages at once, taking the wanted fields.

    ``offset`` (from the end of the encapsulation header) is one int while the messages
    share a layout, one per message (int64) after a string or sequence of varying length.
    """

    def __init__(self, buf: np.ndarray, starts: np.ndarray | range, stride: int | None,
                 msgtype: str, fields: Sequence[str], store: Typestore) -> None:
        self.buf, self.starts, self.stride = buf, starts, stride
        self.msgtype, self.store = msgtype, store
        self.wanted = set(fields)
        self.found: dict[str, np.ndarray] = {}
        self.offset: int | np.ndarray = 0

    def take(self, dtype: str, copy: bool = True) -> np.ndarray:
        """Return the ``dtype`` value at the offset of each message."""
        return _take(self.buf, self.starts, self.stride, 4 + self.offset, dtype, copy)

    def walk(self, name: str, prefix: str) -> None:
        """Walk the fields of type ``name`` (paths ``prefix`` + field) until all are found."""
        for field, (kind, spec) in _fields(self.store, name):
            if self.wanted.issubset(self.found):
                return
            path = f'{prefix}{field}'
            if kind == _NAME:
                self.walk(spec, path + '.')
                if spec in TIME_TYPES and path in self.wanted:
                    self._join_time(path)
            elif kind == _BASE and spec[0] in SCALARS:
                self._scalar(path, SCALARS[spec[0]])
            elif kind == _BASE and spec[0] == 'string':
                if path in self.wanted:
                    raise RideVibrationError(f'{path} is a string: read it with messages()')
                self.offset = _align(self.offset, 4)
                self.offset = self.offset + 4 + _steady(self.take('<u4', False))
            elif kind in (_SEQUENCE, _ARRAY) and spec[0][0] == _BASE \
                    and spec[0][1][0] in SCALARS:
                self._scalar_array(path, kind, spec)
            else:
                raise RideVibrationError(f'{path} ({self.msgtype}) holds messages of varying '
                                         'layout: fields after it cannot be read as columns; '
                                         'use messages()')

    def _scalar(self, path: str, dtype: str) -> None:
        """Step over a scalar field, taking it if it is wanted (or part of a wanted time)."""
        size = np.dtype(dtype).itemsize
        self.offset = _align(self.offset, size)
        if path in self.wanted or _time_part(path, self.wanted):
            self.found[path] = self.take(dtype)
        self.offset = self.offset + size

    def _scalar_array(self, path: str, kind: int, spec: Any) -> None:
        """Step over a sequence (length-prefixed) or fixed-size array of scalars."""
        size = np.dtype(SCALARS[spec[0][1][0]]).itemsize
        if kind == _SEQUENCE:
            self.offset = _align(self.offset, 4)
            count = _steady(self.take('<u4', False))
            self.offset = self.offset + 4
        else:
            count = spec[1]
        if path in self.wanted:
            raise RideVibrationError(f'{path} is an array: read it with messages()')
        self.offset = (_align(self.offset, size) + count * size if size > 1
                       else self.offset + count)

    def _join_time(self, path: str) -> None:
        """Replace a wanted Time's sec and nanosec by its int64 ns (keeping wanted parts)."""
        sec, nanosec = f'{path}.sec', f'{path}.nanosec'
        found = self.found
        found[path] = found[sec].astype(np.int64) * 1_000_000_000 + found[nanosec]
        for part in (sec, nanosec):
            if part not in self.wanted:
                del found[part]


def _time_part(path: str, wanted: set[str]) -> bool:
    head, _, tail = path.rpartition('.')
    return tail in ('sec', 'nanosec') and head in wanted
