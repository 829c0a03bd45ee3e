"""
The line's track quality, live: each section's D1/D2 level once the carbody centre has left it.

The measured inputs (:mod:`~ride_vibration.live.imu_stage`) hand over each output-grid sample
they pair for the health monitor: the accelerations of the working IMUs (gravity removed),
the speed and the carbody-centre chainage. :class:`LiveTrackQuality` keeps the current
**stretch**, cut as the offline ``track-estimate`` cuts a bag: consecutive grid samples at
≥ ``min_speed_mps`` with a chainage that increases and the same working points. When the
centre is :meth:`~LiveTrackQuality.margin` beyond the end of section k (multiples of
``section_m`` in line chainage) — the axles' reach, ``memory_s`` of carbody memory at the
current speed and ``FILTER_REACH`` times D2's longest wavelength, what the offline estimate
leaves clear of a stretch end before it reports D2 — the window from as far before the
section's start to now is copied and inverted in the worker process (:func:`invert_sections`:
the functions of :mod:`~ride_vibration.model.track_sections` that ``track-estimate`` runs,
on that window, the noise density read from it), never in the tick. D3 would need 300 m
more on each side and is left to the offline tool.

A stretch ends at an IMU gap (a grid stamp a working point has no sample for), below the
lowest speed, at a model restart (re-anchor, clock jump, bag loop: data before it lie where
the chainage then said), or when the working points change. The sections it ran over
completely and has not yet submitted are submitted then, with what it holds: a reason instead
of a value where too little lies clear of its ends, as offline. A section the break falls in
is left to the next stretch. Memory is bounded: a stretch keeps at most the window one
section needs at the lowest speed (``capacity`` samples, at most ``MAX_ROWS``), the oldest
going first, and at most ``MAX_IN_FLIGHT`` jobs wait for the worker (a section due beyond
them is dropped, counted).
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import Future
from typing import Callable

import numpy as np

from ride_vibration import topics as tp
from ride_vibration.live.pipeline_status import Health
from ride_vibration.model.track_inverse import FILTER_REACH, SpatialResponse
from ride_vibration.model.track_sections import (EstimateOptions, TrackInputs, invert_run,
                                                 noise_density, section_values)
from ride_vibration.params import VehicleParams
from ride_vibration.track.survey import EN13848_BANDS_M
from ride_vibration.units import NS

#: The bands published (D3 needs 300 m clear of each end of a window: the offline tool's).
LIVE_BANDS = ('d1', 'd2')
#: Beyond the ends the offline estimate leaves out, m: the chainage grid's rounding.
END_SLACK_M = 2.0
#: Most samples a stretch keeps, whatever the settings (6 columns: 48 MiB).
MAX_ROWS = 1 << 20
#: Jobs waiting for or running in the worker at once.
MAX_IN_FLIGHT = 4
#: Status name of a section: ``track_quality 1200-1400 m`` (after the node's name).
STATUS_PREFIX = 'track_quality'


@dataclasses.dataclass(frozen=True)
class TrackJob:
    """What the worker inverts: a window of one stretch on the output grid, sections wanted."""

    params: VehicleParams
    points: tuple[str, ...]
    rate_hz: float
    accel: np.ndarray
    speed: np.ndarray
    chainage: np.ndarray
    sections: tuple[int, ...]
    options: EstimateOptions


def invert_sections(job: TrackJob) -> list[dict]:
    """Return the wanted sections of the job's window, as ``track-estimate`` gives them."""
    n = job.speed.size
    stamps = np.round(np.arange(n) * (NS / job.rate_hz)).astype(np.int64)
    inputs = TrackInputs(stamps, job.accel, job.points, job.rate_hz, job.speed, job.chainage,
                         np.zeros(0, np.int64), np.zeros(n, bool),
                         noise_density(job.accel, job.rate_hz), 'node', [])
    stretch = invert_run(inputs, 0, n, job.params, SpatialResponse(job.params, job.points),
                         job.options)
    length = job.options.section_m
    window = {'window_start_m': float(job.chainage[0]), 'window_end_m': float(job.chainage[-1])}
    found = {} if stretch is None else {
        round(sec['start_m'] / length): sec for sec in section_values([stretch], job.options)}
    why = ('not run over' if stretch is not None else
           f'the stretch around it ({window["window_end_m"] - window["window_start_m"]:.0f} m) '
           'is too short to invert: it must exceed the carbody reach and memory at both ends')
    out = []
    for k in job.sections:
        sec = found.get(k, {'start_m': k * length, 'end_m': (k + 1) * length,
                            'coverage': 0.0, 'speed_kmh': 3.6 * float(np.mean(job.speed)),
                            **{f'{b}_{key}': None for b in LIVE_BANDS
                               for key in ('std_mm', 'uncertainty_mm')},
                            **{f'{b}_reason': why for b in LIVE_BANDS}})
        out.append({**{key: value for key, value in sec.items() if not key.startswith('d3')},
                    **window})
    return out


def section_status(section: dict) -> Health:
    """Return a section's status: OK with D1 and D2, WARN naming why one is missing."""
    parts, level = [], tp.OK
    for band in LIVE_BANDS:
        std, spread = section[f'{band}_std_mm'], section[f'{band}_uncertainty_mm']
        if std is None:
            parts.append(f'{band.upper()} none ({section[f"{band}_reason"]})')
            level = tp.WARN
        else:
            parts.append(f'{band.upper()} {std:.2f} ± {spread:.2f} mm')
    values = {key: (math.nan if value is None and not key.endswith('reason') else
                    '' if value is None else value) for key, value in section.items()}
    name = f'{STATUS_PREFIX} {section["start_m"]:g}-{section["end_m"]:g} m'
    message = ', '.join(parts) + f' at {section["speed_kmh"]:.0f} km/h'
    return Health(name, level, message, values)


class LiveTrackQuality:
    """
    The current stretch of grid samples and the sections it submitted (module docstring).

    Call :meth:`add` with each run of paired grid samples, :meth:`end_stretch` at a model
    restart, :meth:`take` for the sections the worker finished.
    """

    def __init__(self, params: VehicleParams, rate_hz: float, section_m: float,
                 submit: Callable[..., Future],
                 options: EstimateOptions = EstimateOptions()) -> None:
        """Size the stretch for ``section_m`` (m); ``submit(fn, job)`` runs in the worker."""
        self.params, self.rate_hz, self._submit = params, float(rate_hz), submit
        self.options = dataclasses.replace(options, section_m=float(section_m))
        self._reach = params.a_c + params.a_b
        self._band_reach = FILTER_REACH * EN13848_BANDS_M['D2'][1]
        v = self.options.min_speed_mps
        # A window spans a section and a margin each side: longest in time at the lowest speed.
        need = (2.0 * self.margin(v) + self.options.section_m) / v * self.rate_hz
        self.capacity = min(MAX_ROWS, int(math.ceil(need)) + 1)
        self.counts = {'submitted': 0, 'published': 0, 'dropped': 0, 'failed': 0}
        self._in_flight: list[Future] = []
        self._finished: list[dict] = []
        self._points: tuple[str, ...] = ()
        self._rows = np.zeros((0, 3))
        self._n = 0
        self._last_j = -1
        self._next: int | None = None

    def margin(self, speed_mps: float) -> float:
        """Return how far (m) the centre must be beyond a section before D2 is reportable."""
        return self._reach + self.options.memory_s * speed_mps + self._band_reach + END_SLACK_M

    @property
    def held(self) -> int:
        """Return the samples the stretch holds now."""
        return self._n

    @property
    def in_flight(self) -> int:
        """Return the jobs submitted and not yet taken back."""
        return len(self._in_flight)

    # -- input ------------------------------------------------------------------------------
    def add(self, j: np.ndarray, accel: np.ndarray, speed: np.ndarray, chainage: np.ndarray,
            points: tuple[str, ...]) -> None:
        """Take grid samples: indices j (increasing), accel (n, points), speed, chainage."""
        self._poll()
        if j.size == 0:
            return
        if points != self._points:
            self.end_stretch()
            self._points = points
            self._rows = np.empty((self.capacity, 2 + len(points)))
        usable = (speed >= self.options.min_speed_mps) & np.isfinite(chainage) & \
            np.isfinite(accel).all(axis=1)
        follows = np.ones(j.size, bool)   # each row continues the row before it
        follows[1:] = (np.diff(j) == 1) & (np.diff(chainage) > 0)
        follows[0] = self._n > 0 and j[0] == self._last_j + 1 and \
            chainage[0] > self._rows[self._n - 1, 0]
        cuts = np.flatnonzero(np.r_[True, (~follows | ~usable)[1:] | ~usable[:-1]])
        for a, b in zip(cuts.tolist(), [*cuts[1:].tolist(), j.size]):
            if not follows[a] or not usable[a]:
                self.end_stretch()
            if usable[a]:
                self._append(np.column_stack([chainage[a:b], speed[a:b], accel[a:b]]))
                self._last_j = int(j[b - 1])

    def _append(self, rows: np.ndarray) -> None:
        """Add rows to the stretch (room made first), then submit the sections now due."""
        if self._next is None:
            self._next = math.floor(rows[0, 0] / self.options.section_m)
        if self._n + rows.shape[0] > self.capacity:
            self._drop_before(self._n + rows.shape[0] - self.capacity)
        rows = rows[-self.capacity:]
        self._rows[self._n:self._n + rows.shape[0]] = rows
        self._n += rows.shape[0]
        self._submit_due(final=False)

    def _drop_before(self, index: int) -> None:
        """Forget the stretch's rows before ``index``."""
        index = min(max(index, 0), self._n)
        if index:
            self._rows[:self._n - index] = self._rows[index:self._n]
            self._n -= index

    def end_stretch(self) -> None:
        """End the stretch: submit the sections it ran over completely, then forget it."""
        if self._n:
            self._submit_due(final=True)
        self._n, self._next = 0, None

    def _submit_due(self, final: bool) -> None:
        """Submit the sections the centre has left (by the margin unless ``final``)."""
        rows, length = self._rows[:self._n], self.options.section_m
        s_now = rows[-1, 0]
        ahead = 0.0 if final else self.margin(rows[-1, 1])
        due = []
        while s_now >= (self._next + 1) * length + ahead:
            due.append(self._next)
            self._next += 1
        if not due:
            return
        if len(self._in_flight) >= MAX_IN_FLIGHT and not final:
            self._next = due[0]   # due again at the next sample, the window then longer
            return
        before = self.margin(float(rows[:, 1].max()))
        start = max(int(np.searchsorted(rows[:, 0], due[0] * length - before, 'right')) - 1, 0)
        self._submit_job(rows[start:], tuple(due))
        # Keep what the next section's window needs.
        self._drop_before(int(np.searchsorted(rows[:, 0], self._next * length - before,
                                              'right')) - 1)

    def _submit_job(self, rows: np.ndarray, sections: tuple[int, ...]) -> None:
        if len(self._in_flight) >= MAX_IN_FLIGHT:
            self.counts['dropped'] += len(sections)
            return
        job = TrackJob(self.params, self._points, self.rate_hz, rows[:, 2:].copy(),
                       rows[:, 1].copy(), rows[:, 0].copy(), sections, self.options)
        self._in_flight.append(self._submit(invert_sections, job))
        self.counts['submitted'] += len(sections)

    # -- output -----------------------------------------------------------------------------
    def _poll(self) -> None:
        """Collect the worker's finished jobs (never waits)."""
        for future in [f for f in self._in_flight if f.done()]:
            self._in_flight.remove(future)
            if future.cancelled() or future.exception() is not None:
                self.counts['failed'] += 1
            else:
                self._finished.extend(future.result())

    def take(self) -> list[dict]:
        """Return the sections finished since the last call, in the order submitted."""
        self._poll()
        out, self._finished = self._finished, []
        self.counts['published'] += len(out)
        return out
