"""
The bags that ``fleet``'s BAG, DIR and GLOB arguments name: literal first, folders walked flat.

- **Literal first.** An argument that exists as a path is that path, brackets and stars
  included (``lit/coach[1]`` is the folder of that name). Only an argument that is no path
  and has glob characters is expanded, and a note says so.
- **What a bag is** (rosbag2's layouts): a folder with ``metadata.yaml`` is one bag (its
  storage files and subfolders are its own); a folder without it but with ``.mcap`` files
  and no bag below is one bag too (as ``ros2 bag reindex`` leaves one to be repaired); a
  ``.mcap`` file is a bag of its own. A folder that holds ``.mcap`` files beside bag folders
  is not one bag: each of its ``.mcap`` files is a bag (with its own row), and the folders
  below are searched, so a stray file never hides the bags beside it.
- **Walked without recursion**, links followed once (a link loop ends there), at most
  ``limits.FOLDER_DEPTH`` levels and ``limits.FOLDERS`` folders: a deeper or larger tree is
  refused in one line before any bag is opened.
"""

from __future__ import annotations

import dataclasses
import glob
import os
import pathlib
from typing import Callable

from ride_vibration.errors import RideVibrationError
from ride_vibration.limits import FOLDER_DEPTH, FOLDERS, require

METADATA = 'metadata.yaml'
SUFFIX = '.mcap'


def find_bags(specs: list[str], note: Callable[[str], None] | None = None) -> list[str]:
    """
    Return the absolute paths of the bags that BAG, DIR or GLOB arguments name, in order.

    A named path that holds no bag stays in the list (its row will say why it is not one);
    a path that does not exist, or a glob that matches nothing, is an error. ``note`` gets
    one line for each argument taken as a glob.
    """
    found: list[str] = []
    seen: set[str] = set()
    for spec in specs:
        for match in _expand(spec, note):
            path = pathlib.Path(match)
            for item in (_bags_below(path) if path.is_dir() else []) or [str(path)]:
                item = os.path.abspath(item)
                if item not in seen:
                    seen.add(item)
                    found.append(item)
    return found


def check_bags(paths: list[str]) -> None:
    """
    Refuse a list of paths none of which can be a bag, before any cluster is started.

    Cheap (names and folder listings, nothing opened): a path that cannot be a bag (a FIFO,
    a file not named ``.mcap``, a folder with none below it) among bags keeps its row in the
    report; when every path is such, nothing could be analysed and the run is refused.
    """
    if paths and not any(_is_bag(pathlib.Path(path)) for path in paths):
        more = f' (and {len(paths) - 1} more paths)' if len(paths) > 1 else ''
        raise RideVibrationError(f'{paths[0]}{more}: not a bag (a folder with metadata.yaml '
                                 'or .mcap files, or a .mcap file) and no bag below it')


def _expand(spec: str, note: Callable[[str], None] | None) -> list[str]:
    """Return ``spec`` itself if it exists, else its glob matches (noted); else refuse."""
    if os.path.exists(spec):
        return [spec]
    if not glob.has_magic(spec):
        raise RideVibrationError(f'{spec}: no such file or folder')
    matches = sorted(glob.glob(spec))
    if not matches:
        raise RideVibrationError(f'{spec}: no such path, and no file or folder matches it as '
                                 'a glob')
    if note:
        note(f'{spec}: no such path; taken as a glob: {len(matches)} '
             f'match{"es" if len(matches) > 1 else ""}')
    return matches


@dataclasses.dataclass
class _Folder:
    """One folder of the walk: its bag files, its subfolders (indices), bags below it."""

    path: str
    metadata: bool
    mcaps: list[str]
    children: list[int] = dataclasses.field(default_factory=list)
    bags_below: bool = False


def _bags_below(root: pathlib.Path) -> list[str]:
    """Return the bags in and below the folder ``root``, in sorted pre-order."""
    folders = _walk(root)
    for folder in reversed(folders):    # children come after their parent: bottom-up
        folder.bags_below = any(folders[c].metadata or folders[c].mcaps
                                or folders[c].bags_below for c in folder.children)
    bags: list[str] = []
    for folder in folders:
        if folder.metadata or (folder.mcaps and not folder.bags_below):
            bags.append(folder.path)
        elif folder.mcaps:
            bags += folder.mcaps
    return bags


def _walk(root: pathlib.Path) -> list[_Folder]:
    """List the folders from ``root`` in sorted pre-order with an explicit stack, bounded."""
    folders: list[_Folder] = []
    visited: set[str] = set()
    stack: list[tuple[str, int, int | None]] = [(str(root), 0, None)]
    while stack:
        path, depth, parent = stack.pop()
        real = os.path.realpath(path)
        if real in visited:
            continue
        visited.add(real)
        require(FOLDER_DEPTH, depth, f'{root} (searched for bags)')
        require(FOLDERS, len(folders) + 1, f'{root} (searched for bags)')
        subfolders, mcaps, metadata = _list(path)
        if parent is not None:
            folders[parent].children.append(len(folders))
        folders.append(_Folder(path, metadata, mcaps))
        if not metadata:               # a bag's own folders are its own
            here = len(folders) - 1
            stack += [(sub, depth + 1, here) for sub in reversed(subfolders)]
    return folders


def _list(path: str) -> tuple[list[str], list[str], bool]:
    """Return a folder's subfolders, its .mcap files (sorted) and whether it has metadata."""
    subfolders, mcaps, metadata = [], [], False
    try:
        with os.scandir(path) as entries:
            for entry in entries:
                try:
                    if entry.is_dir():
                        subfolders.append(entry.path)
                    elif entry.is_file():
                        metadata |= entry.name == METADATA
                        if entry.name.endswith(SUFFIX):
                            mcaps.append(entry.path)
                except OSError:        # vanished or unreadable: not part of the walk
                    continue
    except OSError:                    # an unreadable folder holds no bag we could read
        pass
    return sorted(subfolders), sorted(mcaps), metadata


def _is_bag(path: pathlib.Path) -> bool:
    if path.is_file():
        return path.suffix == SUFFIX
    return path.is_dir() and ((path / METADATA).is_file() or any(path.glob(f'*{SUFFIX}')))
