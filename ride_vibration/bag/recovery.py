"""
Repair a bag whose writer was killed or whose files are damaged, so every tool reads it again.

A recorder killed with SIGKILL (or a crash, or a power cut) leaves MCAP files without summary
and footer, and no ``metadata.yaml``: ``ros2 bag info`` and most readers refuse such a bag.
Everything up to the last chunk that reached the disk is still there. To get it back::

    from ride_vibration.bag import recover_bag
    report = recover_bag('rosbag2_2025_01_01-12_00_00')
    print(report.messages, 'messages recovered in', report.repaired_files)

``recover_bag`` rewrites each cut-short or damaged file in place (whole chunks only: the chunk
that was being filled when the writer died is lost, at most one chunk per file, and so is a
chunk that fails its CRC) and writes ``metadata.yaml``; sound files are left as they are.
``report.lost`` names every chunk given up. The repaired bag is read back whole before
``recover_bag`` returns: a bag it could not make readable raises. ``open_bag`` reads such a
bag without repairing it (with a ``BagRecoveryWarning``).
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import warnings

from ride_vibration.bag import metadata
from ride_vibration.bag.mcap_records import McapFormatError, iter_messages, read_chunk
from ride_vibration.bag.mcap_writer import McapWriter
from ride_vibration.bag.reader import BagReader, open_bag
from ride_vibration.bag.storage_file import BagRecoveryWarning, StorageFile, bag_files
from ride_vibration.bag.writer import LIBRARY, RESERVE_NAME
from ride_vibration.errors import RideVibrationError


@dataclasses.dataclass
class RecoveryReport:
    """What ``recover_bag`` did."""

    path: pathlib.Path
    repaired_files: list[str]
    messages: int
    counts: dict[str, int]
    problems: list[str]
    lost: list[str] = dataclasses.field(default_factory=list)


def _rewrite(f: StorageFile, bad: set[int]) -> None:
    """Write the readable chunks and loose messages of a file to a complete MCAP file."""
    tmp = f.path.with_name(f.path.name + '.recovering')
    tmp.unlink(missing_ok=True)
    out = McapWriter(str(tmp), LIBRARY, None)
    contents = f.contents
    for schema in sorted(contents.schemas.values(), key=lambda s: s.id):
        out.add_schema(schema)
    for channel in sorted(contents.channels.values(), key=lambda c: c.id):
        out.add_channel(channel)
    for ref in contents.chunks:
        if ref.chunk_start_offset in bad:
            continue
        for message in iter_messages(read_chunk(f.handle, ref)):
            if message.channel_id in contents.channels:
                out.write(message.channel_id, message.log_time, message.data,
                          message.publish_time)
    for log_time, channel_id, pos, length in contents.loose:
        if channel_id in contents.channels:
            out.write(channel_id, log_time, os.pread(f.handle.fileno(), length, pos))
    out.close()
    os.replace(tmp, f.path)


def _damaged_chunks(bag: BagReader) -> dict[str, set[int]]:
    """Return the offsets of the chunks of each file that do not read, by reading them all."""
    bag.read_arrays_many({topic: [] for topic in bag.topics
                          if topic not in bag.report.skipped_topics})
    bad: dict[str, set[int]] = {}
    for name, offset in bag.report.lost_chunks:
        bad.setdefault(name, set()).add(offset)
    return bad


def recover_bag(path: os.PathLike | str) -> RecoveryReport:
    """
    Repair a bag in place: complete or clean its MCAP files and write metadata.yaml.

    Raise ``RideVibrationError`` (one line) where the bag cannot be made readable.
    """
    path = pathlib.Path(path)
    if not path.is_dir():
        raise RideVibrationError(f'{path}: not a bag directory')
    (path / RESERVE_NAME).unlink(missing_ok=True)  # a killed recorder's free-space reserve
    _, described = bag_files(path)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', BagRecoveryWarning)
        bag = open_bag(path)
        try:
            bad = _damaged_chunks(bag)
            lost = list(bag.report.lost)
            repaired = sorted(set(bag.report.recovered_files) | set(bad)
                              | {f.path.name for f in bag.files if f.contents.lost})
            for f in bag.files:
                if f.path.name in repaired:
                    try:
                        _rewrite(f, bad.get(f.path.name, set()))
                    except (McapFormatError, OSError) as err:
                        raise RideVibrationError(f'{f.path}: cannot be repaired ({err})') \
                            from None
        finally:
            bag.close()
    if repaired or described is None:
        _write_metadata(path, described)
    try:
        with open_bag(path, recover=False) as bag:  # the proof: strict, every chunk read
            bag.read_arrays_many({topic: [] for topic in bag.topics
                                  if topic not in bag.report.skipped_topics})
            if lost and not bag.message_count:
                raise RideVibrationError(f'no message is readable ({lost[0]})')
            return RecoveryReport(path, repaired, bag.message_count,
                                  {t: i.count for t, i in bag.topics.items()},
                                  list(bag.report.problems), lost)
    except RideVibrationError as err:
        raise RideVibrationError(f'{path}: could not be made readable ({err})') from None


def _write_metadata(path: pathlib.Path, described: metadata.BagMetadata | None) -> None:
    """Write metadata.yaml for the (now complete) files of the bag."""
    with open_bag(path, recover=False) as bag:
        files = []
        for f in bag.files:
            start, end = f.contents.time_range() or (0, 0)
            files.append(metadata.FileInfo(f.path.name, start, end - start,
                                           f.contents.message_count))
        metadata.write(path, metadata.BagMetadata(
            version=metadata.VERSION, storage_identifier='mcap', start_ns=bag.start_ns,
            duration_ns=bag.duration_ns, count=bag.message_count,
            topics=list(bag.topics.values()), relative_file_paths=[f.path for f in files],
            files=files, custom_data=described.custom_data if described else None))
