"""
Repair a bag whose writer was killed, so that every tool can read it again.

A recorder killed with SIGKILL (or a crash, or a power cut) leaves MCAP files without summary
and footer, and no ``metadata.yaml``: ``ros2 bag info`` and most readers refuse such a bag.
Everything up to the last chunk that reached the disk is still there. To get it back::

    from ride_vibration.bag import recover_bag
    report = recover_bag('rosbag2_2025_01_01-12_00_00')
    print(report.messages, 'messages recovered in', report.repaired_files)

``recover_bag`` rewrites each damaged file in place (whole chunks only: the chunk that was
being filled when the writer died is lost, at most one chunk, 768 KiB, per file) and writes
``metadata.yaml``; complete files are left as they are. ``open_bag`` reads such a bag without
repairing it (with a ``BagRecoveryWarning``).
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import struct
import warnings

from ride_vibration.bag import mcapfile, metadata
from ride_vibration.bag.reader import BagRecoveryWarning, bag_files, open_bag
from ride_vibration.bag.writer import LIBRARY
from ride_vibration.errors import RideVibrationError

_MESSAGE = struct.Struct('<HIQQ')


@dataclasses.dataclass
class RecoveryReport:
    """What ``recover_bag`` did."""

    path: pathlib.Path
    repaired_files: list[str]
    messages: int
    counts: dict[str, int]
    problems: list[str]


def _rewrite(f, target: pathlib.Path, meta_text: str) -> None:
    """Write the whole chunks and loose messages of a scanned file to a complete MCAP file."""
    tmp = target.with_name(target.name + '.recovering')
    if tmp.exists():
        tmp.unlink()
    out = mcapfile.McapWriter(str(tmp), LIBRARY, None)
    for schema in sorted(f.schemas.values(), key=lambda s: s.id):
        out.add_schema(schema)
    for channel in sorted(f.channels.values(), key=lambda c: c.id):
        out.add_channel(channel)
    for ref in f.chunks:
        for opcode, body in mcapfile.iter_records(mcapfile.read_chunk(f.handle, ref)):
            if opcode == mcapfile.OP_MESSAGE:
                channel_id, _, log_time, publish_time = _MESSAGE.unpack_from(body)
                out.write(channel_id, log_time, bytes(body[22:]), publish_time)
    for log_time, channel_id, pos, length in f.loose:
        f.handle.seek(pos)
        out.write(channel_id, log_time, f.handle.read(length))
    out.close({'rosbag2': {'serialized_metadata': meta_text}} if meta_text else None)
    os.replace(tmp, target)


def recover_bag(path: os.PathLike | str) -> RecoveryReport:
    """Repair a bag in place: complete its cut-short MCAP files and write metadata.yaml."""
    path = pathlib.Path(path)
    if not path.is_dir():
        raise RideVibrationError(f'{path}: not a bag directory')
    _, described = bag_files(path)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', BagRecoveryWarning)
        bag = open_bag(path)
    try:
        repaired = list(bag.report.recovered_files)
        for f in bag._files:
            if f.path.name in repaired:
                try:
                    _rewrite(f, f.path, '')
                except mcapfile.McapFormatError as err:
                    raise RideVibrationError(f'{f.path}: cannot be repaired ({err})') from None
    finally:
        bag.close()
    if not repaired and described is not None:
        with open_bag(path) as bag:
            return RecoveryReport(path, [], bag.message_count,
                                  {t: i.count for t, i in bag.topics.items()},
                                  list(bag.report.problems))
    with open_bag(path, recover=False) as bag:
        files = []
        for f in bag._files:
            count = sum(f.counts.values())
            start = min((c.start_time for c in f.chunks), default=0)
            end = max((c.end_time for c in f.chunks), default=0)
            files.append(metadata.FileInfo(f.path.name, start, end - start, count))
        meta = metadata.BagMetadata(
            version=metadata.VERSION, storage_identifier='mcap', start_ns=bag.start_ns,
            duration_ns=bag.duration_ns, count=bag.message_count,
            topics=list(bag.topics.values()), relative_file_paths=[f.path for f in files],
            files=files, custom_data=described.custom_data if described else None)
        metadata.write(path, meta)
        return RecoveryReport(path, repaired, bag.message_count,
                              {t: i.count for t, i in bag.topics.items()},
                              list(bag.report.problems))
