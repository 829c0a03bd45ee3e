"""
Output files named by the user, written atomically: a regular file or nothing, never a device.

Every file the command line writes (``--write-config``, ``--plot``, the files of an
``--out`` folder) goes through :func:`atomic_output`: the path must be a regular file or not
exist yet, in an existing folder (an existing device, FIFO, socket or folder is refused in
one line, not replaced: ``/dev/full`` stays a device); the content goes to a temporary file
beside the target (same folder: same file system), which replaces the target only once it is
complete (``os.replace``), so a reader never sees half a file and a failure leaves the old
one. A symbolic link is followed: its target is replaced, the link kept.
"""

from __future__ import annotations

import contextlib
import os
import pathlib
import stat
import tempfile
from typing import IO, Iterator

from ride_vibration.errors import RideVibrationError


def _where(path: str | os.PathLike, what: str) -> str:
    return f'{what} {path}' if what else str(path)


def output_path(path: str | os.PathLike, what: str = '') -> pathlib.Path:
    """
    Return the real path ``path`` will be written at, or refuse it in one line.

    ``what`` names it in the message (``--plot``). Refused: an existing path that is not a
    regular file, and a path whose folder does not exist.
    """
    target = pathlib.Path(os.path.realpath(path))
    try:
        info = os.stat(target)
    except FileNotFoundError:
        info = None
    except OSError as err:
        raise RideVibrationError(f'{_where(path, what)}: cannot write ({err.strerror})') from None
    if info is not None and not stat.S_ISREG(info.st_mode):
        raise RideVibrationError(f'{_where(path, what)}: exists and is not a regular file '
                                 '(not replaced)')
    if not target.parent.is_dir():
        raise RideVibrationError(f'{_where(path, what)}: {target.parent} is not a folder')
    return target


def _mode(target: pathlib.Path) -> int:
    """Return the permissions of the file replaced, or those a new file gets (umask)."""
    try:
        return stat.S_IMODE(os.stat(target).st_mode)
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, what: str = '') -> Iterator[str]:
    """
    Yield a temporary path to write; on success it replaces ``path`` (see the module).

    The temporary file keeps the target's suffix (matplotlib picks the format by it) and is
    removed if the block fails.
    """
    target = output_path(path, what)
    try:
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f'.{target.name}.',
                                   suffix=target.suffix)
    except OSError as err:
        raise RideVibrationError(f'{_where(path, what)}: cannot write ({err.strerror})') from None
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, _mode(target))
        output_path(target, what)  # checked again: made a FIFO or a folder meanwhile?
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def open_output(path: str | os.PathLike, what: str = '',
                newline: str | None = None) -> Iterator[IO[str]]:
    """Yield a UTF-8 text file that replaces ``path`` atomically when the block ends."""
    with atomic_output(path, what) as tmp, open(tmp, 'w', encoding='utf-8',
                                                newline=newline) as handle:
        yield handle


def write_output_text(path: str | os.PathLike, text: str, what: str = '') -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with open_output(path, what) as handle:
        handle.write(text)
