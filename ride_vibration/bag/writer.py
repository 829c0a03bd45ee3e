"""Write rosbag2 bags: a directory of MCAP files and a metadata.yaml, as Jazzy writes them."""

from __future__ import annotations

import datetime
import os
import pathlib
from types import TracebackType
from typing import Mapping, Sequence

import numpy as np
from mcap.records import Channel, Schema

from ride_vibration.bag import metadata
from ride_vibration.bag.mcap_writer import DEFAULT_CHUNK_SIZE, DiskWriteError, McapWriter
from ride_vibration.bag.msgdefs import message_definition, type_hash
from ride_vibration.bag.qos import qos_yaml
from ride_vibration.errors import RideVibrationError
from ride_vibration.qos_profile import QosProfile

LIBRARY = 'ride_vibration bag writer'
#: Space kept free in the bag directory while writing, released when the disk fills up so that
#: the summary, footer and metadata.yaml of what is on disk still fit (1 MiB: the summary of
#: 10 000 chunks).
RESERVE_NAME, RESERVE_BYTES = '.ride_vibration_reserve', 2 ** 20


class BagWriteError(RideVibrationError):
    """The disk refused a write (full, I/O error): writing stopped at the last whole chunk."""


def default_bag_name(now: datetime.datetime | None = None) -> str:
    """Return rosbag2's default bag directory name, ``rosbag2_YYYY_MM_DD-HH_MM_SS``."""
    return (now or datetime.datetime.now()).strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


class BagWriter:
    """
    Write a rosbag2 directory in MCAP storage (chunked, optionally zstd, optionally split).

    Use as a context manager::

        with BagWriter('session', compression='zstd') as bag:
            bag.add_topic('carbody/accel/center', 'geometry_msgs/msg/AccelStamped')
            bag.write('carbody/accel/center', t_ns, cdr_bytes)            # one message
            bag.write_rows('carbody/accel/center', stamps_ns, rows)         # many, fast

    ``write`` takes CDR bytes (as rclpy or a typestore serializes them); ``write_rows`` takes
    an (N, size) uint8 array of equal-size messages (see ``cdr.encode_rows``). The log time of
    each message is ``timestamp_ns``. A new file starts when the written bytes of the current
    one reach ``split_size_bytes`` (at chunk granularity, like rosbag2) or when a message is
    more than ``split_duration_s`` after the first message of the current file. The bag is
    complete (footer, summary, metadata.yaml) only after ``close()``; if the process dies
    before, ``recover_bag`` gets back every chunk that reached the disk.

    When the disk refuses a write (no space left, I/O error), the write raises
    ``BagWriteError`` (one line) and every later one too; the file is cut back to its last
    whole chunk, and ``close()`` then completes the bag with what is on disk (summary, footer
    and metadata.yaml, in the space a reserve file kept free) and leaves ``failed`` set.
    """

    def __init__(self, path: os.PathLike | str, compression: str | None = None,
                 split_size_bytes: int | None = None, split_duration_s: float | None = None,
                 chunk_size: int = DEFAULT_CHUNK_SIZE,
                 custom_data: Mapping[str, str] | None = None) -> None:
        """Prepare a writer for the new bag directory ``path`` (it must not exist)."""
        self.path = pathlib.Path(path)
        if compression not in (None, '', 'none', 'zstd'):
            raise RideVibrationError(f'compression {compression!r} is not supported '
                                     '(use zstd or none)')
        self.compression = compression if compression == 'zstd' else None
        if split_size_bytes is not None and split_size_bytes < 1024:
            raise RideVibrationError(f'split size {split_size_bytes} B is below 1024 B')
        if split_duration_s is not None and not split_duration_s > 0:
            raise RideVibrationError(f'split duration {split_duration_s} s is not positive')
        if chunk_size < 1:
            raise RideVibrationError(f'chunk size {chunk_size} B is not positive')
        self.split_size = split_size_bytes
        self.split_duration_ns = (None if split_duration_s is None
                                  else int(round(split_duration_s * 1e9)))
        self.chunk_size = chunk_size
        self.custom_data = dict(custom_data or {})
        self.topics: dict[str, metadata.TopicInfo] = {}
        self._schemas: dict[str, Schema] = {}
        self._channels: dict[str, Channel] = {}
        self._files: list[metadata.FileInfo] = []
        self._file: McapWriter | None = None
        self._closed_bytes = 0
        self._file_first: int | None = None
        self._file_last = 0
        self.message_count = 0
        self.failed: str | None = None

    # -- life cycle ------------------------------------------------------------------------

    def open(self) -> BagWriter:
        """Create the bag directory and its first file."""
        if self._file is not None:
            return self
        try:
            self.path.mkdir(parents=True)
        except FileExistsError:
            raise RideVibrationError(f'{self.path}: exists already; a bag is never '
                                     'overwritten') from None
        except OSError as err:
            raise RideVibrationError(f'{self.path}: cannot create ({err.strerror})') from None
        try:
            (self.path / RESERVE_NAME).write_bytes(bytes(RESERVE_BYTES))
            self._open_file()
        except OSError as err:
            raise RideVibrationError(f'{self.path}: cannot write ({err.strerror})') from None
        return self

    def _fail(self, err: OSError) -> BagWriteError:
        """Note a refused write; return the one-line error to raise."""
        if self.failed is None:
            self.failed = (f'{self.path}: the disk refused a write ({err.strerror}); the bag '
                           'ends at its last whole chunk')
        (self.path / RESERVE_NAME).unlink(missing_ok=True)
        return BagWriteError(self.failed)

    def __enter__(self) -> BagWriter:
        """Open the bag."""
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Close the bag, complete with what was written, even after an error."""
        self.close()

    def _file_name(self, index: int) -> str:
        return f'{self.path.name}_{index}.mcap'

    def _open_file(self) -> None:
        name = self._file_name(len(self._files))
        self._file = McapWriter(str(self.path / name), LIBRARY, self.compression,
                                self.chunk_size)
        for schema in self._schemas.values():
            self._file.add_schema(schema)
        for channel in self._channels.values():
            self._file.add_channel(channel)
        self._file_first = None
        self._file_last = 0

    def _close_file(self) -> None:
        """Complete the current file with what reached its disk (after a failure too)."""
        mcap = self._file
        assert mcap is not None
        self._file = None
        if self.failed is None:
            try:
                mcap.flush_chunk()
            except DiskWriteError as err:
                self._fail(err)
        if self.failed is not None:
            mcap.drop_pending()
        first = mcap.start_time if mcap.message_count else 0
        last = mcap.end_time if mcap.message_count else 0
        self._files.append(metadata.FileInfo(pathlib.Path(mcap.path).name, first,
                                             last - first, mcap.message_count))
        for topic, channel in self._channels.items():
            self.topics[topic].count += mcap.channel_counts[channel.id]
        text = metadata.dump(self._metadata())
        mcap.failed = None  # the summary gets its try in the space released
        try:
            mcap.close({'rosbag2': {'serialized_metadata': text}})
        except DiskWriteError as err:  # no footer: recover_bag and open_bag still read it
            self._fail(err)
        self._closed_bytes += os.path.getsize(mcap.path)
        self.message_count = sum(f.count for f in self._files)

    def split(self) -> None:
        """Close the current file and continue in a new one."""
        self._require_open()
        self._close_file()
        self._open_file()

    def flush(self) -> None:
        """Write the pending chunk to the file now (what a SIGKILL then cannot lose)."""
        if self._file is not None:
            try:
                self._file.flush_chunk()
            except DiskWriteError as err:
                raise self._fail(err) from None

    def close(self) -> None:
        """Write the last chunk, the file's summary and footer, and metadata.yaml."""
        if self._file is None:
            return
        self._close_file()
        (self.path / RESERVE_NAME).unlink(missing_ok=True)
        try:
            metadata.write(self.path, self._metadata())
        except OSError as err:
            self._fail(err)
            self.failed += f'; metadata.yaml not written ({err.strerror})'

    def abort(self) -> None:
        """Stop without completing the bag (tests use it to play a killed writer)."""
        if self._file is not None:
            self._file.abort()
            self._file = None

    def _require_open(self) -> McapWriter:
        if self._file is None:
            raise RideVibrationError(f'{self.path}: bag is not open')
        return self._file

    def _metadata(self) -> metadata.BagMetadata:
        """Return the bag's metadata from its closed files (what is on disk)."""
        spans = [(f.start_ns, f.start_ns + f.duration_ns) for f in self._files if f.count]
        first = min((a for a, _ in spans), default=0)
        last = max((b for _, b in spans), default=0)
        return metadata.BagMetadata(
            version=metadata.VERSION, storage_identifier='mcap', start_ns=first,
            duration_ns=last - first, count=sum(f.count for f in self._files),
            topics=list(self.topics.values()),
            relative_file_paths=[f.path for f in self._files], files=list(self._files),
            custom_data=self.custom_data or None)

    # -- topics ----------------------------------------------------------------------------

    def add_topic(self, name: str, msgtype: str,
                  qos: QosProfile | Sequence[QosProfile] | None = None,
                  msgdef: tuple[str, str] | None = None, rihs01: str | None = None) -> None:
        """
        Declare a topic: its type, the QoS profiles its publishers offered.

        ``msgdef`` is (encoding, text) of the schema, by default found from the type name
        (installed .msg files, else the Jazzy typestore); ``rihs01`` the type hash.
        Declaring a topic again with the same type does nothing.
        """
        mcap = self._require_open()
        if name in self.topics:
            if self.topics[name].msgtype != msgtype:
                raise RideVibrationError(f'topic {name!r} is {self.topics[name].msgtype}, '
                                         f'not {msgtype}')
            return
        profiles = [qos] if isinstance(qos, QosProfile) else list(qos or [])
        schema = self._schemas.get(msgtype)
        if schema is None:
            encoding, text = msgdef or message_definition(msgtype)
            schema = Schema(id=len(self._schemas) + 1, name=msgtype, encoding=encoding,
                            data=text.encode('utf-8'))
            self._schemas[msgtype] = schema
            mcap.add_schema(schema)
        digest = type_hash(msgtype) if rihs01 is None else rihs01
        channel = Channel(id=len(self._channels) + 1, schema_id=schema.id, topic=name,
                          message_encoding='cdr', metadata={
                              'offered_qos_profiles': qos_yaml(profiles),
                              'topic_type_hash': digest})
        self._channels[name] = channel
        mcap.add_channel(channel)
        self.topics[name] = metadata.TopicInfo(name, msgtype, 0, profiles, 'cdr', digest)

    # -- messages --------------------------------------------------------------------------

    def _channel(self, topic: str) -> int:
        try:
            return self._channels[topic].id
        except KeyError:
            raise RideVibrationError(f'topic {topic!r} was not added to the bag') from None

    def _before(self, first: int) -> McapWriter:
        mcap = self._require_open()
        if self._file_first is not None and (
                (self.split_size is not None and mcap.flushed_bytes >= self.split_size)
                or (self.split_duration_ns is not None
                    and first - self._file_first > self.split_duration_ns)):
            self.split()
            mcap = self._require_open()
        return mcap

    def _times(self, first: int, last: int) -> None:
        if self._file_first is None or first < self._file_first:
            self._file_first = first
        if last > self._file_last:
            self._file_last = last

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview,
              publish_time_ns: int | None = None) -> None:
        """Write one message: CDR bytes, logged at ``timestamp_ns``."""
        channel = self._channel(topic)
        if self.failed is not None:
            raise BagWriteError(self.failed)
        try:
            mcap = self._before(timestamp_ns)
            mcap.write(channel, timestamp_ns, data, publish_time_ns)
        except DiskWriteError as err:
            raise self._fail(err) from None
        self._times(timestamp_ns, timestamp_ns)
        self.message_count += 1

    def write_rows(self, topic: str, timestamps_ns: Sequence[int] | np.ndarray,
                   rows: np.ndarray) -> None:
        """Write N equal-size messages at once: ``rows`` (N, size) uint8, times (N,) ns."""
        channel = self._channel(topic)
        times = np.asarray(timestamps_ns, dtype=np.int64)
        rows = np.asarray(rows, dtype=np.uint8)
        if rows.ndim != 2 or rows.shape[0] != times.size:
            raise RideVibrationError(f'{topic}: {times.size} timestamps for rows of shape '
                                     f'{rows.shape}')
        if times.size and times.min() < 0:
            raise RideVibrationError(f'{topic}: negative timestamps')
        if self.failed is not None:
            raise BagWriteError(self.failed)
        try:
            self._write_rows(channel, times, rows)
        except DiskWriteError as err:
            raise self._fail(err) from None

    def _write_rows(self, channel: int, times: np.ndarray, rows: np.ndarray) -> None:
        done = 0
        while done < times.size:
            mcap = self._before(int(times[done]))
            stop = times.size
            if self.split_duration_ns is not None:
                start = self._file_first if self._file_first is not None else int(times[done])
                late = np.nonzero(times[done:] - start > self.split_duration_ns)[0]
                if late.size:
                    stop = done + max(1, int(late[0]))
            if self.split_size is not None:
                room = self.split_size - mcap.flushed_bytes - mcap.pending_bytes
                if room <= 0:  # fill the pending chunk: once written, the file splits
                    room = self.chunk_size - mcap.pending_bytes
                per = rows.shape[1] + 31
                stop = min(stop, done + max(1, -(-room // per)))
            block = times[done:stop]
            mcap.write_batch(channel, block, rows[done:stop])
            self._times(int(block.min()), int(block.max()))
            self.message_count += stop - done
            done = stop

    @property
    def size_bytes(self) -> int:
        """Return the bytes written so far (closed files, current file, pending chunk)."""
        mcap = self._file
        current = mcap.flushed_bytes + mcap.pending_bytes if mcap else 0
        return self._closed_bytes + current

    @property
    def file_count(self) -> int:
        """Return the number of storage files started so far."""
        return len(self._files) + (self._file is not None)

    def counts(self) -> dict[str, int]:
        """Return the messages written per topic so far."""
        current = self._file.channel_counts if self._file else {}
        return {name: info.count + current.get(self._channels[name].id, 0)
                for name, info in self.topics.items()}
