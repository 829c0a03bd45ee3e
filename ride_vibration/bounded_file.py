"""
Untrusted input files opened with a byte limit: a regular file only, its size checked first.

A FIFO would block the read (and a device never end); a file of gigabytes read whole to be
refused afterwards costs the memory the limit is there to save. ``open_bounded`` opens
without blocking (``O_NONBLOCK``), refuses anything but a regular file, checks the size of
the opened file (``os.fstat``: no race with a rename between a check and the open) against
the limit, and returns a reader that never reads more than limit + 1 bytes, so that a file
that grows after the check is refused too. A text file may also bound its lines
(``max_line``): a line longer than that is refused as soon as its bytes are read, before a
reader holds it whole (a 500 MB header line would cost gigabytes as a Python string). Errors
are one line naming the file.

``BoundedFile`` cuts the reads of an opened file at its size: a library that reads whatever
length a record claims (the ``mcap`` stream reader) gets a short read for a claimed terabyte,
never an allocation.
"""

from __future__ import annotations

import io
import os
import stat
from typing import BinaryIO, Callable

import numpy as np

from ride_vibration.errors import RideVibrationError

#: What a caller's ``too_large(size)`` returns: the error to raise for a file of ``size`` bytes.
TooLarge = Callable[[int], Exception]
#: What a caller's ``too_long(line, length)`` returns: the error for line number ``line``
#: (1-based) found longer than ``length`` bytes.
TooLong = Callable[[int, int], Exception]


class _Capped(io.RawIOBase):
    """A raw reader that refuses to read past ``max_bytes`` (it reads one byte more to know)."""

    def __init__(self, raw: io.FileIO, max_bytes: int, too_large: TooLarge) -> None:
        super().__init__()
        self._raw, self._max, self._too_large = raw, max_bytes, too_large

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        return self._raw.seek(offset, whence)

    def tell(self) -> int:
        return self._raw.tell()

    def fileno(self) -> int:
        return self._raw.fileno()

    def readinto(self, buffer) -> int:
        position = self._raw.tell()
        room = self._max + 1 - position
        if room <= 0:
            raise self._too_large(position)
        count = self._raw.readinto(memoryview(buffer)[:room]) or 0
        if position + count > self._max:
            raise self._too_large(position + count)
        return count

    def close(self) -> None:
        self._raw.close()
        super().close()


class _LineCapped(_Capped):
    """A capped reader that also refuses a line of more than ``max_line`` bytes."""

    def __init__(self, raw: io.FileIO, max_bytes: int, too_large: TooLarge, max_line: int,
                 too_long: TooLong) -> None:
        super().__init__(raw, max_bytes, too_large)
        self._max_line, self._too_long = max_line, too_long
        self._line, self._length = 1, 0   # the current line's number and bytes so far

    def readinto(self, buffer) -> int:
        count = super().readinto(buffer)
        chunk = bytes(memoryview(buffer)[:count])
        first = chunk.find(b'\n')
        if first < 0:
            self._length += count
        elif count > self._max_line:  # a long chunk may hold a whole long line: every one
            ends = np.flatnonzero(np.frombuffer(chunk, np.uint8) == 10)
            lengths = np.diff(ends, prepend=-1 - self._length) - 1
            long = np.flatnonzero(lengths > self._max_line)
            if long.size:
                raise self._too_long(self._line + int(long[0]), int(lengths[long[0]]))
        elif self._length + first > self._max_line:  # else only the first can be too long
            raise self._too_long(self._line, self._length + first)
        if first >= 0:
            self._line += chunk.count(b'\n')
            self._length = count - 1 - chunk.rfind(b'\n')
        if self._length > self._max_line:
            raise self._too_long(self._line, self._length)
        return count


def open_regular(path: str | os.PathLike) -> tuple[int, int]:
    """
    Open a regular file for reading without blocking; return its descriptor and size.

    A FIFO's open does not wait for a writer (O_NONBLOCK), and nothing is read from it:
    anything but a regular file (a FIFO, a device, a directory) is closed again and raises a
    RideVibrationError naming it. An OSError of the open itself passes to the caller, which
    says what the file was for.
    """
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, 'O_CLOEXEC', 0))
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise RideVibrationError(f'{path}: not a regular file')
    except BaseException:
        os.close(fd)
        raise
    return fd, info.st_size


def open_bounded(path: str | os.PathLike, max_bytes: int,
                 too_large: TooLarge | None = None, max_line: int | None = None,
                 too_long: TooLong | None = None) -> BinaryIO:
    """
    Open the regular file ``path`` for reading at most ``max_bytes`` bytes (buffered).

    ``too_large(size)`` makes the error for a larger file (default: a RideVibrationError
    naming the limit); it is raised before anything is read when the size is known, or by
    the read that passes the limit. With ``max_line``, a line (up to a newline) longer than
    that many bytes raises ``too_long(line, length)`` (default: a RideVibrationError naming
    the line) from the read that passes it.
    """
    def default(size: int) -> Exception:
        return RideVibrationError(f'{path}: larger than {max_bytes / 2 ** 20:.4g} MiB, not read')

    too_large = too_large or default
    try:
        fd, size = open_regular(path)
    except OSError as err:
        raise RideVibrationError(f'{path}: cannot read ({err.strerror})') from None
    if size > max_bytes:
        os.close(fd)
        raise too_large(size)
    raw = io.FileIO(fd, 'rb', closefd=True)
    if max_line is None:
        return io.BufferedReader(_Capped(raw, max_bytes, too_large))
    too_long = too_long or (lambda line, length: RideVibrationError(
        f'{path}:{line}: a line of more than {max_line} bytes, not read'))
    return io.BufferedReader(_LineCapped(raw, max_bytes, too_large, max_line, too_long))


def read_bounded(path: str | os.PathLike, max_bytes: int,
                 too_large: TooLarge | None = None) -> bytes:
    """Return the bytes of the regular file ``path``, refused above ``max_bytes``."""
    with open_bounded(path, max_bytes, too_large) as f:
        try:
            return f.read()
        except OSError as err:
            raise RideVibrationError(f'{path}: cannot read ({err.strerror})') from None


def open_bounded_text(path: str | os.PathLike, max_bytes: int, too_large: TooLarge | None = None,
                      encoding: str = 'utf-8', newline: str | None = None,
                      max_line: int | None = None,
                      too_long: TooLong | None = None) -> io.TextIOWrapper:
    """Open the regular file ``path`` as text, refused above ``max_bytes`` bytes (or a line)."""
    return io.TextIOWrapper(open_bounded(path, max_bytes, too_large, max_line, too_long),
                            encoding=encoding, newline=newline)


class BoundedFile:
    """
    A file whose reads stop at ``size``: a record's claimed length allocates nothing.

    Not an ``io.RawIOBase``: the library would buffer it, and ``tell()`` is the place of the
    record the stream reader has just returned.
    """

    def __init__(self, f: BinaryIO, size: int) -> None:
        """Read ``f`` (its first ``size`` bytes)."""
        self._f, self.size, self.pos = f, size, 0

    def readable(self) -> bool:
        """Return True."""
        return True

    def seekable(self) -> bool:
        """Return True."""
        return True

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        """Move to ``offset`` (from the start, the position or the end)."""
        base = {io.SEEK_SET: 0, io.SEEK_CUR: self.pos, io.SEEK_END: self.size}[whence]
        self.pos = max(0, base + offset)
        return self.pos

    def tell(self) -> int:
        """Return the position."""
        return self.pos

    def read(self, size: int = -1) -> bytes:
        """Return up to ``size`` bytes, never past the bound."""
        left = max(0, self.size - self.pos)
        size = left if size is None or size < 0 else min(size, left)
        data = os.pread(self._f.fileno(), size, self.pos) if size else b''
        self.pos += len(data)
        return data
