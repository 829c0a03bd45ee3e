"""
One topic's chosen fields read as numpy columns, a part a chunk, chunks read ahead on threads.

``BagReader.read_arrays_many`` reads each chunk once for all the topics asked for:
``chunk_records`` finds each topic's message records in a chunk (vectorized where its messages
are of one length, through the message indexes where the file has them, else record by
record), ``decode_records`` decodes their fields with ``cdr.decode_columns`` and
``TopicColumns`` gathers the parts in log-time order. ``read_ahead`` runs that a few chunks
ahead on worker threads (decompression and CRC checks release the GIL).
"""

from __future__ import annotations

import collections
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable, Iterator

import numpy as np
from mcap.records import ChunkIndex
from rosbags.typesys.store import Typestore

from ride_vibration.bag import cdr
from ride_vibration.bag.mcap_records import (McapFormatError, MessageRecords, chunk_messages,
                                             indexed_messages, join_messages,
                                             read_message_index, uniform_messages)
from ride_vibration.bag.storage_file import StorageFile, warn
from ride_vibration.errors import RideVibrationError

_WORKERS = min(4, os.cpu_count() or 1)  # threads that read and decode chunks ahead


class TopicColumns:
    """One topic's columns as ``read_arrays_many`` gathers them, a part a chunk."""

    def __init__(self, msgtype: str, store: Typestore, fields: list[str]) -> None:
        """Check that ``fields`` can be read as columns of ``msgtype``."""
        self.msgtype, self.store, self.fields = msgtype, store, fields
        self.empty = cdr.decode_columns(np.zeros(0, np.uint8), np.zeros(0, np.int64), msgtype,
                                        fields, store)
        self.times: list[np.ndarray] = []
        self.parts: dict[str, list[np.ndarray]] = {name: [] for name in fields}

    def decode(self, f: StorageFile, buf: np.ndarray, starts: np.ndarray | range,
               sizes: np.ndarray | int) -> dict[str, np.ndarray]:
        """Return the fields of the messages at ``starts`` in ``buf``, of lengths ``sizes``."""
        try:
            return cdr.decode_columns(buf, starts, self.msgtype, self.fields, self.store, sizes)
        except RideVibrationError as err:
            raise RideVibrationError(f'{f.path}: {err}') from None

    def add(self, stamps: np.ndarray, values: dict[str, np.ndarray]) -> None:
        """Append a part: log times and fields."""
        self.times.append(stamps)
        for name in self.fields:
            self.parts[name].append(values[name])

    def add_loose(self, f: StorageFile, channels: list[int]) -> None:
        """Append the messages of ``channels`` that ``f`` holds outside chunks, if any."""
        loose = [(t, pos, n) for t, cid, pos, n in f.contents.loose if cid in channels]
        if loose:
            data = bytearray()
            offsets = []
            for _, pos, length in loose:
                offsets.append(len(data))
                data += os.pread(f.handle.fileno(), length, pos)
            self.add(np.array([t for t, _, _ in loose], np.int64),
                     self.decode(f, np.frombuffer(bytes(data), np.uint8),
                                 np.array(offsets, np.int64),
                                 np.array([n for _, _, n in loose], np.int64)))

    def result(self) -> dict[str, np.ndarray]:
        """Return the log times (``'timestamp'``) and the fields, in log-time order."""
        if not self.times:
            return {'timestamp': np.zeros(0, np.int64), **self.empty}
        stamp = np.concatenate(self.times)
        order = np.argsort(stamp, kind='stable') if np.any(stamp[1:] < stamp[:-1]) else None
        result = {'timestamp': stamp if order is None else stamp[order]}
        for name in self.fields:
            column = np.concatenate(self.parts[name])
            result[name] = column if order is None else column[order]
        return result


def read_ahead(func: Callable[[Any], Any], items: list) -> Iterator[Any]:
    """Yield ``func(item)`` of each item in order, computed a few items ahead on threads."""
    pool = ThreadPoolExecutor(_WORKERS)
    try:
        ahead: collections.deque = collections.deque()
        for item in items:
            ahead.append(pool.submit(func, item))
            if len(ahead) > 2 * _WORKERS:
                yield ahead.popleft().result()
        while ahead:
            yield ahead.popleft().result()
    finally:
        pool.shutdown(cancel_futures=True)


def chunk_records(f: StorageFile, ref: ChunkIndex, raw: bytes, ids: dict[str, list[int]],
                  strict: bool) -> dict[str, MessageRecords]:
    """
    Return each topic's message records in a chunk's records ``raw`` (topic -> channel ids).

    A chunk of messages of one length is parsed vectorized; another through the message
    indexes of the topics' channels where the file has them, else (or where an index misses
    its records, warned unless ``strict``) record by record. Raise McapFormatError if the
    chunk is damaged.
    """
    records = uniform_messages(raw)
    if records is None and f.contents.indexed:
        try:
            return _indexed_records(f, ref, raw, ids)
        except McapFormatError as err:
            if strict:
                raise
            warn(f'{f.path}: chunk at byte {ref.chunk_start_offset}: {err}; read '
                 'record by record')
            records = chunk_messages(raw)
    elif records is None:
        records = chunk_messages(raw)
    return {topic: records.select(topic_ids) for topic, topic_ids in ids.items()}


def _indexed_records(f: StorageFile, ref: ChunkIndex, raw: bytes, ids: dict[str, list[int]]
                     ) -> dict[str, MessageRecords]:
    """Return each topic's records of a chunk found through its message indexes."""
    offsets = ref.message_index_offsets
    chosen = {}
    for topic, topic_ids in ids.items():
        parts = [indexed_messages(raw, read_message_index(
            f.handle, offsets[c], f.size)[:, 1], c) for c in topic_ids if c in offsets]
        if parts:
            chosen[topic] = join_messages(parts)
    return chosen


def decode_records(f: StorageFile, raw: bytes, chosen: dict[str, MessageRecords],
                   columns: dict[str, TopicColumns]
                   ) -> list[tuple[str, np.ndarray, dict[str, np.ndarray]]]:
    """Return (topic, log times, fields) of each topic's records in a chunk's records."""
    buf = np.frombuffer(raw, np.uint8)
    return [(topic, mine.log_time, columns[topic].decode(f, buf, mine.start, mine.size))
            for topic, mine in chosen.items() if len(mine)]
