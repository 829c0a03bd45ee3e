"""
A bag's storage files: found through metadata.yaml (or its ``.mcap`` files), each opened.

``bag_files`` lists a bag's files and parses its metadata; ``open_storage_file`` opens one,
refusing a path that is not a regular file without reading it, and reads what it holds from
its summary, or by a streaming scan where its writer was killed (``BagRecoveryWarning``).
What a damaged or cut-short file cost goes into the ``ReadReport``.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import re
import warnings
from typing import Any, BinaryIO

from ride_vibration import safe_yaml
from ride_vibration.bag import metadata
from ride_vibration.bag.mcap_contents import McapContents, read_header, read_summary, scan
from ride_vibration.bag.mcap_records import McapFormatError
from ride_vibration.bag.metadata import BagMetadata
from ride_vibration.bounded_file import BoundedFile, open_regular
from ride_vibration.errors import RideVibrationError


class BagRecoveryWarning(UserWarning):
    """A bag was incomplete (its writer died) and was read by a streaming scan."""


def warn(text: str) -> None:
    """Issue a ``BagRecoveryWarning`` that prints as one line (no Python source line)."""
    warnings.warn_explicit(text, BagRecoveryWarning, 'ride_vibration.bag', 0)


@dataclasses.dataclass
class ReadReport:
    """
    What reading a bag found beyond its messages.

    ``recovered_files``: files read by a scan (writer killed); ``lost``: chunks that could not
    be read, each named with its file, place and why; ``skipped_topics``: topics that cannot
    be decoded; ``problems``: disagreements between metadata.yaml and the files.
    """

    recovered_files: list[str] = dataclasses.field(default_factory=list)
    skipped_topics: dict[str, str] = dataclasses.field(default_factory=dict)
    problems: list[str] = dataclasses.field(default_factory=list)
    lost: list[str] = dataclasses.field(default_factory=list)
    lost_chunks: set[tuple[str, int]] = dataclasses.field(default_factory=set)


@dataclasses.dataclass
class StorageFile:
    """One opened storage file of a bag: its path, handle, size and what it holds."""

    path: pathlib.Path
    handle: BinaryIO
    size: int
    contents: McapContents


def _natural_key(path: pathlib.Path) -> tuple[Any, ...]:
    return tuple(int(part) if part.isdigit() else part for part in re.split(r'(\d+)', path.name))


def open_storage_file(path: pathlib.Path, recover: bool, report: ReadReport) -> StorageFile:
    """
    Open a storage file and read what it holds: its summary, else a streaming scan.

    With ``recover`` a cut-short file or damaged chunks are warned about and noted in
    ``report``; without, they raise.
    """
    try:
        fd, size = open_regular(path)
    except FileNotFoundError:
        raise RideVibrationError(f'{path}: storage file listed in metadata.yaml is missing') \
            from None
    except OSError as err:
        raise RideVibrationError(f'{path}: cannot open ({err.strerror})') from None
    handle = os.fdopen(fd, 'rb')
    try:
        bounded = BoundedFile(handle, size)
        try:
            header = read_header(bounded)
        except McapFormatError as err:
            raise RideVibrationError(f'{path}: not an MCAP file ({err})') from None
        if header.profile != 'ros2':
            raise RideVibrationError(f'{path}: MCAP profile is {header.profile!r}, not ros2')
        try:
            contents = read_summary(bounded)
            problem = ''
        except McapFormatError as err:
            contents, problem = None, str(err)
            if not recover:
                raise RideVibrationError(f'{path}: {err}') from None
        if contents is None:
            contents = scan(bounded)
            if problem or not contents.complete:
                if contents.problem and contents.problem != problem:
                    problem = f'{problem}; {contents.problem}' if problem else contents.problem
                report.recovered_files.append(path.name)
                warn(f'{path}: {problem}; read {len(contents.chunks)} complete chunk(s) by a '
                     'streaming scan (ride_vibration.bag.recover_bag repairs the bag)')
            contents.problem = problem
        if contents.lost:
            if not recover:
                raise RideVibrationError(f'{path}: {contents.lost[0]}')
            report.lost += [f'{path.name}: {lost}' for lost in contents.lost]
            warn(f'{path}: {len(contents.lost)} damaged chunk(s) not read ({contents.lost[0]}'
                 f'{"; ..." if len(contents.lost) > 1 else ""})')
        return StorageFile(path, handle, size, contents)
    except BaseException:
        handle.close()
        raise


def bag_files(path: pathlib.Path) -> tuple[list[pathlib.Path], BagMetadata | None]:
    """Return a bag's storage files and its metadata (None if it has no metadata.yaml)."""
    if path.is_file():
        if path.name == metadata.FILE_NAME:
            path = path.parent
        else:
            return [path], None
    meta_path = path / metadata.FILE_NAME
    if not meta_path.exists():
        files = sorted(path.glob('*.mcap'), key=_natural_key)
        if not files:
            raise RideVibrationError(f'{path}: not a bag (no metadata.yaml and no .mcap file)')
        return files, None
    meta = metadata.parse(safe_yaml.read_text(meta_path), str(meta_path))
    if meta.storage_identifier != 'mcap':
        raise RideVibrationError(f'{meta_path}: storage is {meta.storage_identifier!r}; only mcap '
                                 'bags are read (ros2 bag convert makes one)')
    if meta.compression_mode:
        raise RideVibrationError(f'{meta_path}: {meta.compression_mode}-compressed bags are not '
                                 'read (ros2 bag decompress, or record with chunk compression)')
    files = []
    for name in meta.relative_file_paths:
        candidate = path / name
        if not candidate.exists() and (path / pathlib.Path(name).name).exists():
            candidate = path / pathlib.Path(name).name  # very old bags: paths with the folder
        files.append(candidate)
    if not files:
        raise RideVibrationError(f'{meta_path}: lists no storage files')
    return files, meta
