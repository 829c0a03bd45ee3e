"""
Read rosbag2 MCAP bags (any metadata version, split or not, complete or cut short).

``open_bag(path)`` takes a bag directory (or one ``.mcap`` file) and returns a ``BagReader``:
``topics`` (name -> TopicInfo: type, count, QoS), ``start_ns``/``end_ns``/``duration``,
``messages()`` (time-ordered, decoded) and ``read_arrays()`` (chosen scalar fields of a topic
as numpy columns, vectorized; ``read_arrays_many()`` for several topics in one pass). Problems
with the bag raise ``RideVibrationError`` with one line that names the file and what is wrong.

A bag whose writer was killed (no ``metadata.yaml``, files without MCAP footer) is read by a
streaming scan of its files: every chunk that reached the disk whole is read, and a
``BagRecoveryWarning`` says so. A damaged chunk (CRC, sizes, compression) costs that chunk
only: the rest is read and ``report.lost`` names what was lost (a message index that misses
its records costs nothing: the chunk is read record by record). ``open_bag(path,
recover=False)`` raises on any of these instead. ``recover_bag`` (ride_vibration.bag.recovery)
repairs such a bag in place for other tools. Paths that are not regular files (a FIFO, a
folder named ``x.mcap``) are refused without being read. The files are opened in
``storage_file``, the columns gathered in ``topic_columns``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import heapq
import os
import pathlib
from types import TracebackType
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np
from mcap.records import Channel, ChunkIndex, Schema
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ride_vibration.bag.mcap_records import McapFormatError, read_chunk
from ride_vibration.bag.metadata import BagMetadata, TopicInfo
from ride_vibration.bag.qos import parse_qos
from ride_vibration.bag.storage_file import (ReadReport, StorageFile, bag_files,
                                             open_storage_file, warn)
from ride_vibration.bag.topic_columns import (TopicColumns, chunk_records, decode_records,
                                              read_ahead)
from ride_vibration.errors import RideVibrationError


class BagReader:
    """A rosbag2 MCAP bag opened for reading; use ``open_bag`` to make one."""

    def __init__(self, path: pathlib.Path, files: list[StorageFile], meta: BagMetadata | None,
                 report: ReadReport, strict: bool = False) -> None:
        """Index the opened files (use ``open_bag``); ``strict``: damage raises."""
        self.path = path
        self.strict = strict
        self.metadata = meta
        self.report = report
        self._files = files
        self.typestore: Typestore = get_typestore(Stores.ROS2_JAZZY)
        self._stores: dict[str, Typestore | None] = {}
        self._channel_topic: dict[tuple[int, int], str] = {}
        self._held: dict[str, dict[str, np.ndarray]] = {}   # one_pass's columns
        self.topics: dict[str, TopicInfo] = {}
        described = {t.name: t for t in meta.topics} if meta else {}
        for index, f in enumerate(files):
            for channel in f.contents.channels.values():
                schema = f.contents.schemas.get(channel.schema_id)
                msgtype = schema.name if schema else ''
                self._channel_topic[(index, channel.id)] = channel.topic
                info = self.topics.get(channel.topic)
                if info is None:
                    known = described.get(channel.topic)
                    qos = known.qos if known else self._channel_qos(channel)
                    info = self.topics[channel.topic] = TopicInfo(
                        channel.topic, msgtype or (known.msgtype if known else ''), 0, qos,
                        channel.message_encoding,
                        channel.metadata.get('topic_type_hash', '')
                        or (known.type_hash if known else ''))
                info.count += f.contents.counts.get(channel.id, 0)
                if schema is not None and msgtype not in self._stores:
                    self._stores[msgtype] = self._store_for(schema, channel)
        for name, known in described.items():
            if name not in self.topics:
                self.topics[name] = dataclasses.replace(known, count=0)
            elif not (report.recovered_files or report.lost) \
                    and known.count != self.topics[name].count:
                report.problems.append(f'{name}: metadata.yaml says {known.count} messages, '
                                       f'the files hold {self.topics[name].count}')
        for name, info in self.topics.items():
            if info.serialization_format != 'cdr':
                report.skipped_topics[name] = (f'serialization {info.serialization_format!r} '
                                               'is not cdr')
            elif self._stores.get(info.msgtype) is None:
                report.skipped_topics.setdefault(
                    name, f'type {info.msgtype or "?"} is unknown and its schema gives no '
                    'usable definition')
        times = [r for r in (f.contents.time_range() for f in files) if r is not None]
        self.message_count = sum(info.count for info in self.topics.values())
        if times:
            self.start_ns = min(t for t, _ in times)
            self.end_ns = max(t for _, t in times)
        elif meta is not None:
            self.start_ns, self.end_ns = meta.start_ns, meta.start_ns + meta.duration_ns
        else:
            self.start_ns = self.end_ns = 0

    @staticmethod
    def _channel_qos(channel: Channel) -> list:
        try:
            return parse_qos(channel.metadata.get('offered_qos_profiles', ''))
        except RideVibrationError:
            return []

    def _store_for(self, schema: Schema, channel: Channel) -> Typestore | None:
        name = schema.name
        digest = channel.metadata.get('topic_type_hash', '')
        if name in self.typestore.types:
            if not digest or digest == self.typestore.hash_rihs01(name) or not schema.data:
                return self.typestore
            store = get_typestore(Stores.EMPTY)  # another definition than Jazzy's
        else:
            store = self.typestore
        try:
            text = schema.data.decode('utf-8')
            if schema.encoding == 'ros2msg':
                types = get_types_from_msg(text, name)
            elif schema.encoding == 'ros2idl':
                types = get_types_from_idl(text)
            else:
                return None
            store.register(types)
            store.hash_rihs01(name)  # resolves every field type: fails on an undefined one
        except Exception:  # rosbags raises several kinds for a definition it cannot parse
            return None
        return store if name in store.types else None

    @property
    def files(self) -> list[StorageFile]:
        """Return the bag's opened storage files, in order."""
        return list(self._files)

    # -- time ------------------------------------------------------------------------------

    @property
    def duration_ns(self) -> int:
        """Return the time from the first to the last message, ns."""
        return self.end_ns - self.start_ns

    @property
    def duration(self) -> float:
        """Return the time from the first to the last message, s."""
        return self.duration_ns / 1e9

    # -- messages --------------------------------------------------------------------------

    def _wanted(self, topics: Iterable[str] | None) -> set[str]:
        if topics is None:
            return {t for t in self.topics if t not in self.report.skipped_topics}
        wanted = set(topics)
        missing = wanted - set(self.topics)
        if missing:
            raise RideVibrationError(f'{self.path}: no topic(s) {sorted(missing)} in the bag '
                                     f'(it has {sorted(self.topics)})')
        return wanted

    def _damaged(self, f: StorageFile, ref: ChunkIndex, err: Exception) -> None:
        """Raise (strict) or name the loss of a chunk in ``report.lost`` and warn once."""
        text = f'{f.path}: chunk at byte {ref.chunk_start_offset}: {err}'
        if self.strict:
            raise RideVibrationError(text) from None
        if (f.path.name, ref.chunk_start_offset) in self.report.lost_chunks:
            return  # named when it was first met
        self.report.lost.append(f'{f.path.name}: chunk at byte {ref.chunk_start_offset} '
                                f'({ref.message_start_time}..{ref.message_end_time} ns): {err}')
        self.report.lost_chunks.add((f.path.name, ref.chunk_start_offset))
        warn(f'{text}; the chunk is not read, the rest of the bag is')

    def _chunk(self, f: StorageFile, ref: ChunkIndex) -> bytes | None:
        """Return a chunk's records, None if it is damaged (and not strict)."""
        try:
            return read_chunk(f.handle, ref)
        except McapFormatError as err:
            self._damaged(f, ref, err)
            return None

    def raw_messages(self, topics: Iterable[str] | None = None
                     ) -> Iterator[tuple[str, int, bytes]]:
        """Yield (topic, log time ns, CDR bytes) of the chosen topics in log-time order."""
        wanted = self._wanted(topics)
        blocks = []
        for index, f in enumerate(self._files):
            ids = {cid for (i, cid), name in self._channel_topic.items()
                   if i == index and name in wanted}
            if not ids:
                continue
            for ref in f.contents.chunks:
                if not f.contents.indexed or ids & set(ref.message_index_offsets):
                    blocks.append((ref.message_start_time, index, ref, ids))
            if f.contents.loose:
                blocks.append((min(t for t, *_ in f.contents.loose), index, None, ids))
        blocks.sort(key=lambda b: (b[0], b[1]))
        heap: list[tuple[int, int, str, bytes]] = []
        serial = 0
        for start, index, ref, ids in blocks:
            while heap and heap[0][0] < start:
                t, _, topic, data = heapq.heappop(heap)
                yield topic, t, data
            f = self._files[index]
            if ref is None:
                for t, cid, pos, length in f.contents.loose:
                    if cid in ids:
                        heapq.heappush(heap, (t, serial, self._channel_topic[(index, cid)],
                                              os.pread(f.handle.fileno(), length, pos)))
                        serial += 1
                continue
            raw = self._chunk(f, ref)
            if raw is None:
                continue
            try:
                # Through the message indexes (as read_arrays_many): a chunk of a few clouds
                # among an hour's IMU samples is not parsed record by record.
                records = chunk_records(f, ref, raw, {'': sorted(ids)}, self.strict).get('')
            except McapFormatError as err:
                self._damaged(f, ref, err)
                continue
            if records is None:
                continue
            starts = records.starts()
            order = np.argsort(starts, kind='stable')  # record order, as the chunk holds them
            sizes = np.broadcast_to(records.size, records.log_time.shape)[order]
            for cid, t, pos, length in zip(records.channel[order].tolist(),
                                           records.log_time[order].tolist(),
                                           starts[order].tolist(), sizes.tolist()):
                heapq.heappush(heap, (t, serial, self._channel_topic[(index, cid)],
                                      raw[pos:pos + length]))
                serial += 1
        while heap:
            t, _, topic, data = heapq.heappop(heap)
            yield topic, t, data

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, Any]]:
        """
        Yield (topic, log time ns, decoded message) in log-time order.

        Messages are rosbags typestore objects (``msg.accel.linear.z``). Topics whose type
        cannot be decoded are left out (``report.skipped_topics`` says why); naming one in
        ``topics`` raises.
        """
        chosen = self._wanted(topics)
        for name in chosen:
            if name in self.report.skipped_topics:
                raise RideVibrationError(f'{self.path}: topic {name} cannot be decoded: '
                                         f'{self.report.skipped_topics[name]}')
        decoders = {name: (self._stores[self.topics[name].msgtype], self.topics[name].msgtype)
                    for name in chosen}
        for topic, t, data in self.raw_messages(chosen):
            store, msgtype = decoders[topic]
            try:
                yield topic, t, store.deserialize_cdr(data, msgtype)
            except Exception as err:  # rosbags raises several kinds for bad bytes
                raise RideVibrationError(f'{self.path}: a {msgtype} message on {topic} at '
                                         f'{t} ns does not decode ({err})') from None

    def read_arrays(self, topic: str, fields: Sequence[str]) -> dict[str, np.ndarray]:
        """
        Return the log times (key ``'timestamp'``, int64 ns) and chosen fields of a topic.

        Fields are dotted paths to scalars (``'accel.linear.z'``) or to a Time
        (``'header.stamp'``, int64 ns). Arrays are in log-time order. Vectorized: an hour
        of 1 kHz AccelStamped at three points reads in seconds (``read_arrays_many`` reads
        several topics in one pass over the chunks).
        """
        return self.read_arrays_many({topic: fields})[topic]

    def read_arrays_many(self, requests: Mapping[str, Sequence[str]],
                         progress: Callable[[float], None] | None = None
                         ) -> dict[str, dict[str, np.ndarray]]:
        """
        Return ``read_arrays(topic, fields)`` of each topic -> fields in ``requests``.

        Each chunk is read, decompressed and decoded once for all the topics, a few chunks
        ahead on worker threads (decompression and CRC checks release the GIL).
        ``progress(fraction)`` is called after each chunk (fraction of the chunks to read).
        Inside ``one_pass`` a request it read is answered from its columns.
        """
        self._wanted(requests)
        held = self._held
        if requests and all(topic in held and set(fields) <= held[topic].keys()
                            for topic, fields in requests.items()):
            if progress:
                progress(1.0)
            return {topic: {'timestamp': held[topic]['timestamp'],
                            **{name: held[topic][name] for name in fields}}
                    for topic, fields in requests.items()}
        columns: dict[str, TopicColumns] = {}
        for topic, fields in requests.items():
            if topic in self.report.skipped_topics:
                raise RideVibrationError(f'{self.path}: topic {topic} cannot be decoded: '
                                         f'{self.report.skipped_topics[topic]}')
            msgtype = self.topics[topic].msgtype
            columns[topic] = TopicColumns(msgtype, self._stores[msgtype], list(fields))
        plan = []
        for index, f in enumerate(self._files):
            ids: dict[str, list[int]] = {}
            for (i, cid), name in self._channel_topic.items():
                if i == index and name in columns:
                    ids.setdefault(name, []).append(cid)
            channels = [cid for topic_ids in ids.values() for cid in topic_ids]
            refs = [ref for ref in f.contents.chunks if not f.contents.indexed
                    or any(c in ref.message_index_offsets for c in channels)]
            plan.append((f, ids, refs if channels else []))
        total, done = max(1, sum(len(refs) for _, _, refs in plan)), 0
        for f, ids, refs in plan:
            if not ids:
                continue
            for parts in read_ahead(functools.partial(self._decode_chunk, f, ids, columns), refs):
                for topic, stamps, values in parts:
                    columns[topic].add(stamps, values)
                done += 1
                if progress:
                    progress(done / total)
            for topic, topic_ids in ids.items():
                columns[topic].add_loose(f, topic_ids)
        return {topic: parts.result() for topic, parts in columns.items()}

    @contextlib.contextmanager
    def one_pass(self, requests: Mapping[str, Sequence[str]]) -> Iterator[None]:
        """
        Read the topics of ``requests`` (topic -> fields) in one pass; use them in the block.

        Functions that each read their own topics then share one read of the chunks
        (decompressed and decoded once, not once per function): inside the block,
        ``read_arrays_many`` answers from these columns. Topics the bag lacks or cannot
        decode are left to the calls inside, which raise as they would without it.
        """
        self._held = self.read_arrays_many(
            {topic: fields for topic, fields in requests.items()
             if topic in self.topics and topic not in self.report.skipped_topics})
        try:
            yield
        finally:
            self._held = {}

    def _decode_chunk(self, f: StorageFile, ids: dict[str, list[int]],
                      columns: dict[str, TopicColumns], ref: ChunkIndex
                      ) -> list[tuple[str, np.ndarray, dict[str, np.ndarray]]]:
        """Return (topic, log times, fields) of each topic's messages in a chunk."""
        raw = self._chunk(f, ref)
        if raw is None:
            return []
        try:
            chosen = chunk_records(f, ref, raw, ids, self.strict)
        except McapFormatError as err:
            self._damaged(f, ref, err)
            return []
        return decode_records(f, raw, chosen, columns)

    # -- life cycle ------------------------------------------------------------------------

    def close(self) -> None:
        """Close the bag's files."""
        for f in self._files:
            f.handle.close()

    def __enter__(self) -> BagReader:
        """Return the reader."""
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Close the bag's files."""
        self.close()


def bag_topics(reader: BagReader) -> dict[str, str]:
    """Return the bag's decodable topics, name -> type."""
    return {name: info.msgtype for name, info in reader.topics.items()}


def open_bag(path: os.PathLike | str, recover: bool = True) -> BagReader:
    """
    Open a bag directory (or a single .mcap file) for reading.

    An incomplete bag (writer killed: no metadata.yaml or no MCAP footer) is read by a
    streaming scan with a ``BagRecoveryWarning``; with ``recover=False`` it raises instead.
    """
    path = pathlib.Path(path)
    if not path.exists():
        raise RideVibrationError(f'{path}: no such bag')
    files, meta = bag_files(path)
    report = ReadReport()
    opened: list[StorageFile] = []
    try:
        for file_path in files:
            opened.append(open_storage_file(file_path, recover, report))
        return BagReader(path, opened, meta, report, strict=not recover)
    except BaseException:
        for f in opened:
            f.handle.close()
        raise
