"""
Track-geometry survey files: the vertical irregularity of a real line, read and validated.

A survey is η(x) of one line, x the chainage (m) and η the vertical longitudinal level (m, up
positive), as a recording car delivers it. Two sources:

- **CSV**: ``#`` comment lines anywhere, then a header naming each column with its unit,
  ``chainage_m`` or ``chainage_km``, and ``eta_m`` or ``eta_mm``, or one ``left_…_m|mm`` and
  one ``right_…_m|mm`` column (per rail, e.g. ``left_mm,right_mm``). Per-rail levels are
  averaged: this model is a pitch-plane (vertical) model with one irregularity per wheelset,
  the level of the track centre line; the half difference (cross level) excites roll, which
  the model does not have. Other columns are ignored. Spacing may be irregular; NaN or empty
  cells are missing samples, i.e. a gap (the profile buffer interpolates only across spacings
  up to ``profile_max_gap``, so a gap wider than that is zero excitation, flagged, never
  bridged). Comment lines before the header may declare the wavelength band of the survey:
  ``# wavelength_band_m: 3, 25`` or ``# wavelength_band_m: D1`` (EN 13848-1 longitudinal
  level D1 = 3-25 m, D2 = 25-70 m, D3 = 70-150 m).
- **A bag** (directory or ``.mcap``) holding ``track/vertical_profile`` clouds or
  ``track/vertical_irregularity`` samples, e.g. recorded from a measuring train: where a
  chainage was sent twice the later sample wins.

Chainage must increase strictly; a decreasing or duplicated chainage, an unknown unit, a
non-numeric cell or an absurd η (> 0.5 m: a unit error) is one error line naming the file,
the line and the problem. The reader is chunked numpy (a 1000-km file of 4 M samples loads in
about a second and holds 2 × 32 MB); :meth:`Survey.window` serves segments as views.
"""

from __future__ import annotations

import dataclasses
import io
import math
import os
import pathlib
import re
import warnings

import numpy as np

from ride_vibration.bounded_file import open_bounded_text
from ride_vibration.errors import LimitError, RideVibrationError
from ride_vibration.fixed_decimals import fixed_rows
from ride_vibration.output_file import open_output
from ride_vibration.limits import INPUT_BYTES, INPUT_LINE_BYTES, too_large, too_long

#: Column name -> factor to metres, for the chainage.
CHAINAGE_COLUMNS = {'chainage_m': 1.0, 'chainage_km': 1000.0}
#: Unit suffix of a level column (eta_*, left_*, right_*) -> factor to metres.
LEVEL_UNITS = {'m': 1.0, 'mm': 1.0e-3}
#: EN 13848-1 wavelength ranges of the longitudinal level, m.
EN13848_BANDS_M = {'D1': (3.0, 25.0), 'D2': (25.0, 70.0), 'D3': (70.0, 150.0)}
#: A level beyond this is not track geometry but a unit, file or message error, m (the bound
#: of the survey reader and of the live pipeline).
MAX_ABS_ETA_M = 0.5
#: Two chainages of a bag source closer than this (1 µm) are one sample (ProfileBuffer's rule).
SAME_CHAINAGE_M = 1.0e-6
#: A chainage beyond ± this (m; a million km) is no line's: a unit or file error (the node and
#: track_server take chainage origins within it).
MAX_ABS_CHAINAGE_M = 1.0e9
_CHUNK_BYTES = 1 << 24
_EMPTY_CELL = re.compile(r'(?m)(?<=,)[ \t]*(?=,|\r?$)|^[ \t]*(?=,)')
_BAND_DIRECTIVE = re.compile(r'^#\s*wavelength_band_m\s*[:=]\s*(.*)$', re.IGNORECASE)


@dataclasses.dataclass(frozen=True)
class Survey:
    """
    A line's vertical irregularity: chainage (m, strictly increasing) and η (m), finite.

    Missing samples are absent (``missing`` counts them). ``form`` says how η was read (e.g.
    'eta_mm', 'mean of left_mm and right_mm'); ``declared_band_m`` is the wavelength band the
    file declares (m), or None.
    """

    source: str
    chainage_m: np.ndarray
    eta_m: np.ndarray
    missing: int = 0
    form: str = 'eta_m'
    declared_band_m: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        """Refuse arrays that break the invariants the server and the buffer rely on."""
        x, z = self.chainage_m, self.eta_m
        if x.ndim != 1 or x.shape != z.shape or x.size < 2:
            raise RideVibrationError(f'{self.source}: a survey needs at least two samples')
        if np.any(np.diff(x) <= 0):
            raise RideVibrationError(f'{self.source}: chainage must increase strictly')

    @property
    def start_m(self) -> float:
        """Return the first chainage, m."""
        return float(self.chainage_m[0])

    @property
    def end_m(self) -> float:
        """Return the last chainage, m."""
        return float(self.chainage_m[-1])

    @property
    def spacing_m(self) -> float:
        """Return the median sample spacing, m."""
        return float(np.median(np.diff(self.chainage_m)))

    def window(self, lo_m: float, hi_m: float) -> tuple[np.ndarray, np.ndarray]:
        """
        Return (chainage, η) of the samples from the one at or before lo_m to the one after hi_m.

        Views into the survey, never copies: a server can send look-ahead segments of a
        1000-km line without copying it. One sample either side of the interval is included
        so that η is interpolable over all of it.
        """
        i0 = max(0, int(np.searchsorted(self.chainage_m, lo_m, 'right')) - 1)
        i1 = min(self.chainage_m.size, int(np.searchsorted(self.chainage_m, hi_m, 'left')) + 1)
        return self.chainage_m[i0:i1], self.eta_m[i0:i1]

    def gaps(self, max_gap_m: float) -> np.ndarray:
        """Return the (start, end) chainages (m) of spacings wider than max_gap_m, shape (n, 2)."""
        wide = np.flatnonzero(np.diff(self.chainage_m) > max_gap_m)
        return np.column_stack((self.chainage_m[wide], self.chainage_m[wide + 1]))

    def describe(self) -> dict:
        """Return the survey's extent and form (for summaries and --json)."""
        return {'source': self.source, 'form': self.form, 'samples': int(self.chainage_m.size),
                'missing_samples': int(self.missing), 'start_m': self.start_m,
                'end_m': self.end_m, 'spacing_m': self.spacing_m,
                'declared_wavelength_band_m': (list(self.declared_band_m)
                                               if self.declared_band_m else None)}


def read_survey(path: os.PathLike | str) -> Survey:
    """Read a survey CSV or a bag of profile messages (see the module docstring)."""
    p = pathlib.Path(path)
    if p.is_dir() or p.suffix.lower() == '.mcap':
        return _read_bag(p)
    return _read_csv(p)


def parse_band(text: str, where: str) -> tuple[float, float]:
    """Return a wavelength band (m) from 'D1'…'D3' or 'lo, hi' (m), or raise naming where."""
    value = text.strip()
    if value.upper() in EN13848_BANDS_M:
        return EN13848_BANDS_M[value.upper()]
    parts = [part for part in re.split(r'[,\s:]+', value) if part]
    try:
        lo, hi = (float(part) for part in parts)
    except ValueError:
        raise RideVibrationError(f'{where}: wavelength band must be D1, D2, D3 or "min, max" '
                                 f'in m, got {text.strip()!r}') from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise RideVibrationError(f'{where}: wavelength band needs 0 < min < max, got '
                                 f'{text.strip()!r}')
    return lo, hi


@dataclasses.dataclass(frozen=True)
class _Layout:
    """Which columns of a CSV hold what: indices, factors to m, and the form's name."""

    chainage: int
    chainage_scale: float
    levels: tuple[int, ...]
    level_scales: tuple[float, ...]
    form: str
    width: int


def _open(path: pathlib.Path) -> io.TextIOWrapper:
    """Open a survey CSV: a regular file within the input limits (1000 km: ~100 MB)."""
    return open_bounded_text(path, int(INPUT_BYTES.maximum), too_large(INPUT_BYTES, str(path)),
                             encoding='utf-8-sig', newline='',  # -sig: Excel's BOM
                             max_line=int(INPUT_LINE_BYTES.maximum),
                             too_long=too_long(INPUT_LINE_BYTES, str(path)))


def _read_csv(path: pathlib.Path) -> Survey:
    try:
        with _open(path) as f:
            header_line, header, band = _header(f, path)
            layout = _layout(header, path, header_line)
            columns = [layout.chainage, *layout.levels]
            data = _read_rows(f, path, header_line, columns)
    except (OSError, UnicodeDecodeError) as err:
        raise RideVibrationError(f'{path}: cannot read ({err})') from None
    if data.shape[0] < 2:
        raise RideVibrationError(f'{path}: fewer than two data rows after the header '
                                 f'(line {header_line})')
    x = np.ascontiguousarray(data[:, 0])
    if layout.chainage_scale != 1.0:
        with np.errstate(over='ignore'):  # beyond the float range: refused as absurd below
            x *= layout.chainage_scale
    if len(layout.levels) == 1:
        eta = data[:, 1] * layout.level_scales[0]
    else:
        eta = (data[:, 1] * layout.level_scales[0] + data[:, 2] * layout.level_scales[1]) / 2
    del data
    _check_values(path, x, eta, layout)
    keep = np.isfinite(eta)
    missing = int(keep.size - np.count_nonzero(keep))
    if missing:
        x, eta = x[keep], eta[keep]
    if x.size < 2:
        raise RideVibrationError(f'{path}: fewer than two samples with a level')
    return Survey(str(path), x, eta, missing, layout.form, band)


def _read_rows(f: io.TextIOBase, path: pathlib.Path, header_line: int,
               columns: list[int]) -> np.ndarray:
    """
    Return the data rows' columns as floats (n, len(columns)); empty cells are NaN.

    Fast path: numpy's C reader over the whole file (no empty cells). If it fails (an empty
    cell, or a real error), the rows are read again in chunks with empty cells filled with
    NaN, and a chunk that still fails is searched for the bad line.
    """
    try:
        with _open(path) as whole:
            return _loadtxt(whole, skiprows=header_line, usecols=columns)
    except LimitError:
        raise  # the file grew past the limit while read
    except ValueError:
        pass
    chunks = []
    while True:
        lines = f.readlines(_CHUNK_BYTES)
        if not lines:
            break
        chunks.append(_parse_chunk(''.join(lines), columns, path))
    return np.concatenate(chunks) if chunks else np.zeros((0, len(columns)))


def _loadtxt(source: io.TextIOBase, **options) -> np.ndarray:
    """Return ``np.loadtxt`` of comma-separated rows (n, columns); no rows is (0, columns)."""
    with warnings.catch_warnings():
        # No data rows is no warning: the caller says so, in its words.
        warnings.filterwarnings('ignore', 'loadtxt: input contained no data')
        return np.loadtxt(source, delimiter=',', comments='#', ndmin=2, dtype=float, **options)


def _header(f: io.TextIOBase, path: pathlib.Path) -> tuple[int, list[str], tuple | None]:
    """Return (line number, lower-case column names, declared band) of the header."""
    band = None
    for number, line in enumerate(f, start=1):
        text = line.strip()
        if not text:
            continue
        if text.startswith('#'):
            match = _BAND_DIRECTIVE.match(text)
            if match:
                band = parse_band(match.group(1), f'{path}:{number}')
            continue
        return number, [cell.strip().lower() for cell in text.split(',')], band
    raise RideVibrationError(f'{path}: no header line (e.g. chainage_m,eta_mm)')


def _unit(name: str, path: pathlib.Path, line: int) -> float:
    unit = name.rsplit('_', 1)[-1] if '_' in name else ''
    if unit not in LEVEL_UNITS:
        raise RideVibrationError(f'{path}:{line}: unknown unit {unit!r} of column {name!r}: a '
                                 'level column ends in _m or _mm')
    return LEVEL_UNITS[unit]


def _layout(header: list[str], path: pathlib.Path, line: int) -> _Layout:
    """Find the chainage and level columns of a header, or raise naming what is wrong."""
    if len(header) == 1 and ';' in header[0]:
        raise RideVibrationError(f'{path}:{line}: the columns are separated by ";": the reader '
                                 'expects commas (and decimal points)')
    if len(set(header)) != len(header):
        raise RideVibrationError(f'{path}:{line}: duplicated column name in the header')
    chainage = [name for name in header if name.startswith('chainage')]
    if len(chainage) != 1:
        raise RideVibrationError(f'{path}:{line}: the header needs one chainage_m or '
                                 f'chainage_km column, got {",".join(header)}')
    if chainage[0] not in CHAINAGE_COLUMNS:
        raise RideVibrationError(f'{path}:{line}: unknown unit of column {chainage[0]!r}: use '
                                 'chainage_m or chainage_km')
    eta = [name for name in header if name.startswith('eta')]
    left = [name for name in header if name.startswith('left')]
    right = [name for name in header if name.startswith('right')]
    if len(eta) > 1 or len(left) > 1 or len(right) > 1:
        raise RideVibrationError(f'{path}:{line}: more than one eta, left or right column')
    if eta:
        names = eta
        form = eta[0]
    elif left and right:
        names = [left[0], right[0]]
        form = f'mean of {left[0]} and {right[0]} (centre-line level; cross level ignored)'
    else:
        raise RideVibrationError(f'{path}:{line}: the header needs eta_m or eta_mm, or a left_* '
                                 f'and a right_* level column, got {",".join(header)}')
    return _Layout(header.index(chainage[0]), CHAINAGE_COLUMNS[chainage[0]],
                   tuple(header.index(name) for name in names),
                   tuple(_unit(name, path, line) for name in names), form, len(header))


def _parse_chunk(text: str, columns: list[int], path: pathlib.Path) -> np.ndarray:
    """Parse the rows of one chunk (empty cells as NaN); on any error find the bad line."""
    for attempt in (text, None):
        if attempt is None:
            attempt = _EMPTY_CELL.sub('nan', text)
        try:
            return _loadtxt(io.StringIO(attempt), usecols=columns)
        except ValueError:
            continue
    raise _locate_bad_cell(path, columns)


def _data_rows(path: pathlib.Path):
    """Yield (line number, cells) of every data row after the header (the slow path)."""
    with _open(path) as f:
        header_seen = False
        for number, line in enumerate(f, start=1):
            text = line.strip()
            if not text or text.startswith('#'):
                continue
            if not header_seen:
                header_seen = True
                continue
            yield number, [cell.strip() for cell in text.split(',')]


def _locate_bad_cell(path: pathlib.Path, columns: list[int]) -> RideVibrationError:
    """Return the error naming the first row that numpy could not parse."""
    need = max(columns) + 1
    for number, cells in _data_rows(path):
        if len(cells) < need:
            return RideVibrationError(f'{path}:{number}: {len(cells)} cells, the header needs '
                                      f'at least {need}')
        for index in columns:
            cell = cells[index]
            if cell == '':
                continue
            try:  # numpy reads plain ASCII numbers: no '1_000', no other scripts' digits
                if not cell.isascii() or '_' in cell:
                    raise ValueError(cell)
                float(cell)
            except ValueError:
                return RideVibrationError(f'{path}:{number}: not a number in column '
                                          f'{index + 1}: {cell!r}')
    return RideVibrationError(f'{path}: cannot parse the data rows')


def _line_of_row(path: pathlib.Path, row: int) -> int:
    """Return the file line number of data row ``row`` (0-based; the slow path)."""
    for i, (number, _) in enumerate(_data_rows(path)):
        if i == row:
            return number
    return -1


def _check_values(path: pathlib.Path, x: np.ndarray, eta: np.ndarray, layout: _Layout) -> None:
    """Refuse missing, absurd or non-increasing chainage, absurd levels, naming the line."""
    with np.errstate(invalid='ignore'):
        bad = np.flatnonzero(~(np.abs(x) <= MAX_ABS_CHAINAGE_M))  # NaN too
    if bad.size:
        i = int(bad[0])
        what = ('missing' if np.isnan(x[i]) else f'{x[i]:.6g} m is absurd (beyond '
                f'±{MAX_ABS_CHAINAGE_M:g} m): wrong unit?')
        raise RideVibrationError(f'{path}:{_line_of_row(path, i)}: chainage {what}')
    step = np.diff(x)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        what = 'duplicated' if step[i - 1] == 0 else 'decreasing'
        raise RideVibrationError(f'{path}:{_line_of_row(path, i)}: {what} chainage '
                                 f'{x[i]:.6g} m after {x[i - 1]:.6g} m (chainage must increase '
                                 'strictly)')
    with np.errstate(invalid='ignore'):
        bad = np.flatnonzero(np.abs(eta) > MAX_ABS_ETA_M)  # inf too; NaN (a gap) is not
    if bad.size:
        i = int(bad[0])
        raise RideVibrationError(f'{path}:{_line_of_row(path, i)}: level {eta[i]:.6g} m is '
                                 f'absurd (|eta| > {MAX_ABS_ETA_M:g} m): wrong unit in '
                                 f'{layout.form}?')


def _read_bag(path: pathlib.Path) -> Survey:
    from ride_vibration.bag import open_bag
    from ride_vibration.track.recorded_profile import read_profile

    with open_bag(path) as reader:
        try:
            x, z = read_profile(reader)
        except RideVibrationError:
            raise RideVibrationError(
                f'{path}: a bag track source needs profile messages, and it has no samples on '
                'track/vertical_profile or track/vertical_irregularity') from None
    good = np.isfinite(x) & np.isfinite(z) & (np.abs(z) <= MAX_ABS_ETA_M)
    x, z = x[good], z[good]
    order = np.argsort(x, kind='stable')
    x, z = x[order], z[order]
    # Of samples within SAME_CHAINAGE_M the last received wins (stable sort keeps log order).
    last = np.r_[np.diff(x) > SAME_CHAINAGE_M, True]
    return Survey(str(path), x[last], z[last], int(np.count_nonzero(~good)),
                  'bag track/vertical_profile')


def write_survey_csv(path: os.PathLike | str, chainage_m: np.ndarray, eta_m: np.ndarray,
                     comments: list[str], band_m: tuple[float, float] | None = None) -> None:
    """
    Write a survey CSV (``chainage_m,eta_mm``) that :func:`read_survey` reads back, atomically.

    ``comments`` become ``#`` lines on top, followed by the ``wavelength_band_m`` directive
    when ``band_m`` is given; the file appears complete or not at all.
    """
    head = ''.join(f'# {line}\n' for line in comments)
    if band_m is not None:
        head += f'# wavelength_band_m: {band_m[0]:g}, {band_m[1]:g}\n'
    with open_output(path, newline='') as f:
        f.write(head + 'chainage_m,eta_mm\n')
        # The bytes of '%.3f,%.5f\n' % row, built in numpy: savetxt takes 3 s for the
        # 800 000 rows of an hour at 200 km/h, one % over all rows 0.8 s, this 0.2 s.
        for text in fixed_rows((np.asarray(chainage_m, dtype=float),
                                1e3 * np.asarray(eta_m, dtype=float)), (3, 5)):
            f.write(text)
