"""
Streaming ride comfort of one vertical acceleration signal (EN 12299, Sperling).

Estimators, all fed by :meth:`ComfortMonitor.update` in blocks of any length:

- weighted r.m.s. (ISO 2631-1 eq. 1) of the Wb-weighted acceleration since the start;
- continuous comfort Cc_z (EN 12299): the r.m.s. of a_z^Wb over the last τ = ``window_s``
  (default 5 s), evaluated every ``step_s`` (default 1 s; the standard's step is unverified,
  so it is a parameter). Values are stamped with the end of their window;
- N_MV,z = 6·a_ZP95^Wb per complete 5-minute block: the 95th percentile (numpy 'linear') of
  the block's 60 consecutive, non-overlapping 5-s r.m.s. values (EN 12299 simplified method,
  vertical part only: this model has no lateral or longitudinal signal, so this is *not*
  N_MV). Blocks and their 5-s windows are fixed by the standard, not by ``window_s``, and
  start at the first sample. Over the current incomplete block a running N_MV,z (the same
  formula over its 5-s values so far) is reported as *partial*, with its window count;
- Sperling Wz in the form ``sperling_method`` (see :mod:`ride_vibration.comfort.sperling`);
- the EN 12299 class of the latest complete N_MV,z, or of the partial one before the first
  block completes (``class_source`` says which), and the Sperling class of Wz.

Warm-up: the weighting filter starts from rest and its 0.4 Hz high-pass rings; ``warmup_s``
is the time its slowest pole needs to decay to ``warmup_tolerance`` (default 1e-3, about
3.9 s for Wb). Cc_z values whose window starts before it, and the first N_MV,z block, are
flagged; :attr:`ComfortSnapshot.warming_up` is true while the latest Cc_z window (or the
data so far, before it) still holds the start-up. The running r.m.s. and Wz keep the start-up
samples (their share falls as 1/duration); nothing is silently dropped.

Windows are whole samples (lengths rounded to the nearest sample at ``fs``). Memory is
bounded: one block of squares, one window of block sums, one 5-minute block of 5-s values
and one Sperling segment at most. Splitting a record into blocks of any sizes gives
bit-for-bit the values of one call on the whole record.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ride_vibration.comfort.classes import en12299_class, sperling_class
from ride_vibration.comfort.sperling import SPERLING_METHODS, sperling_estimator
from ride_vibration.comfort.weighting import weighting_filter
from ride_vibration.comfort.windows import BlockSums, WindowSums
from ride_vibration.errors import RideVibrationError

#: Weightings allowed for vertical comfort (EN 12299 Wb; ISO 8041 / ISO 2631-4 Wb).
VERTICAL_WEIGHTINGS = ('wb-en12299', 'wb-iso')
#: EN 12299 mean comfort: 5-s r.m.s. values, 60 of them per 5-minute block, 95th percentile.
NMV_WINDOW_S = 5.0
NMV_WINDOWS_PER_BLOCK = 60
NMV_PERCENTILE = 95.0
_QUEUE_S = 0.25  # update() queues this much before filtering (sosfilt costs ~0.2 ms a call)
#: The most samples in a window or step: sample and block counts are numpy int64.
MAX_SAMPLES = int(np.iinfo(np.int64).max)
#: The most blocks one Cc_z window sums (the window, the step and the 5-s N_MV window share a
#: block of their greatest common number of samples): each costs ~2 µs per update, 10 000 are
#: ~20 ms per second of data. 600 s windows in steps of 0.1 s at 10 kHz are 6000 blocks.
MAX_WINDOW_BLOCKS = 10_000


@dataclass(frozen=True)
class ComfortSnapshot:
    """The comfort estimates after the samples so far (m/s² unless said otherwise)."""

    duration_s: float
    weighted_rms: float
    cc_z: float
    cc_z_t: float
    n_mv_z: float | None
    n_mv_z_blocks: int
    n_mv_z_partial: float | None
    n_mv_z_partial_windows: int
    sperling_wz: float
    sperling_method: str
    en12299_class: str | None
    class_source: str | None
    sperling_class: str | None
    warming_up: bool
    warmup_s: float
    covered_fraction: float = 1.0
    uncovered_s: float = 0.0
    window_s: float = math.nan


@dataclass(frozen=True)
class ComfortUpdate:
    """The values completed by one :meth:`ComfortMonitor.process` call."""

    cc_z_t: np.ndarray
    cc_z: np.ndarray
    n_mv_z: tuple[float, ...]


class ComfortMonitor:
    """Streaming comfort estimator for one carbody point (see the module docstring)."""

    def __init__(self, fs: float, weighting: str = 'wb-en12299', window_s: float = 5.0,
                 step_s: float = 1.0, sperling_method: str = SPERLING_METHODS[0],
                 sperling_segment_s: float = 5.0, warmup_tolerance: float = 1e-3,
                 sperling_rule: str = 'ceil') -> None:
        if weighting not in VERTICAL_WEIGHTINGS:
            raise RideVibrationError(f'vertical comfort needs a Wb weighting '
                                     f'({", ".join(VERTICAL_WEIGHTINGS)}), got {weighting!r}')
        self.fs = float(fs)
        self.weighting = weighting
        self._filter = weighting_filter(weighting, self.fs)
        self._sperling = sperling_estimator(sperling_method, self.fs, sperling_segment_s)
        self._sperling_rule = sperling_rule
        sperling_class(1.0, sperling_rule)  # reject an unknown rule now, not at a snapshot
        window_n = _samples('window_s', window_s, self.fs)
        step_n = _samples('step_s', step_s, self.fs)
        nmv_n = _samples('N_MV window', NMV_WINDOW_S, self.fs)
        block = math.gcd(window_n, step_n, nmv_n)
        if window_n // block > MAX_WINDOW_BLOCKS:
            raise RideVibrationError(
                f'window_s {window_s:g} s would sum {window_n // block} blocks of {block} '
                f'samples at {self.fs:g} Hz (the longest block shared with step_s {step_s:g} s '
                f'and the {NMV_WINDOW_S:g}-s N_MV window), at most {MAX_WINDOW_BLOCKS} are '
                f'summed: use a window of at most {MAX_WINDOW_BLOCKS} steps, a whole multiple '
                'of step_s')
        self.window_s = window_n / self.fs
        self.step_s = step_n / self.fs
        self.warmup_s = max(self._filter.design.warmup_s(warmup_tolerance),
                            self._sperling.warmup_s(warmup_tolerance))
        self._block_s = block / self.fs
        self._squares = BlockSums(block)
        self._cc_windows = WindowSums(window_n // block, step_n // block)
        self._nmv_windows = WindowSums(nmv_n // block, nmv_n // block)
        self._nmv_n = nmv_n
        self._window_n = window_n
        self._cc = (math.nan, math.nan)
        self._block_values: list[float] = []
        #: N_MV,z of the 5-s values of the block so far: a percentile (150 µs) that only a
        #: new 5-s value changes, kept here rather than taken at every snapshot (1 Hz).
        self._partial: float | None = None
        self._nmv_last: float | None = None
        self._nmv_blocks = 0
        self._queue: list[np.ndarray] = []
        self._queued = 0
        self._queue_n = max(1, round(_QUEUE_S * self.fs))

    def update(self, samples: np.ndarray) -> None:
        """
        Add vertical acceleration samples (m/s², any block length, including 1).

        Small blocks are queued and processed together once ``_QUEUE_S`` of samples is
        waiting (or at the next :meth:`snapshot` / :meth:`process`): the values are those of
        processing every block at once, and the per-call cost of the filters is shared.
        """
        self._queue.append(_checked(samples))
        self._queued += len(self._queue[-1])
        if self._queued >= self._queue_n:
            self._advance(self._flush())

    def process(self, samples: np.ndarray) -> ComfortUpdate:
        """
        Add samples; return the Cc_z and N_MV,z values completed by them.

        Values completed inside earlier :meth:`update` calls are not returned again (they
        are in :meth:`snapshot`); a caller that wants every value uses process only.
        """
        self._queue.append(_checked(samples))
        return self._advance(self._flush())

    def _flush(self) -> np.ndarray:
        a = np.concatenate(self._queue) if len(self._queue) != 1 else self._queue[0]
        self._queue, self._queued = [], 0
        return a

    def _advance(self, a: np.ndarray) -> ComfortUpdate:
        weighted = self._filter.process(a)
        self._sperling.push(a)
        sums = self._squares.push(weighted)
        ends, cc_sums = self._cc_windows.push(sums)
        cc_t = ends * self._block_s
        cc = np.sqrt(cc_sums / self._window_n)
        if len(cc):
            self._cc = (float(cc_t[-1]), float(cc[-1]))
        _, nmv_sums = self._nmv_windows.push(sums)
        completed = []
        values = np.sqrt(nmv_sums / self._nmv_n)
        for value in values:
            self._block_values.append(float(value))
            if len(self._block_values) == NMV_WINDOWS_PER_BLOCK:
                completed.append(_n_mv_z(self._block_values))
                self._block_values = []
        if len(values):
            self._partial = _n_mv_z(self._block_values) if self._block_values else None
        if completed:
            self._nmv_last = completed[-1]
            self._nmv_blocks += len(completed)
        return ComfortUpdate(cc_z_t=cc_t, cc_z=cc, n_mv_z=tuple(completed))

    def snapshot(self) -> ComfortSnapshot:
        """Return the current estimates (after processing any queued samples)."""
        if self._queue:
            self._advance(self._flush())
        duration = self._squares.samples / self.fs
        partial = self._partial
        if self._nmv_last is not None:
            source, n_value = 'n_mv_z', self._nmv_last
        elif partial is not None:
            source, n_value = 'n_mv_z_partial', partial
        else:
            source, n_value = None, None
        wz = self._sperling.wz()
        return ComfortSnapshot(
            duration_s=duration,
            weighted_rms=math.sqrt(self._squares.mean_square()),
            cc_z=self._cc[1],
            cc_z_t=self._cc[0],
            n_mv_z=self._nmv_last,
            n_mv_z_blocks=self._nmv_blocks,
            n_mv_z_partial=partial,
            n_mv_z_partial_windows=len(self._block_values),
            sperling_wz=wz,
            sperling_method=self._sperling.method,
            en12299_class=en12299_class(n_value),
            class_source=source,
            sperling_class=sperling_class(wz, self._sperling_rule),
            warming_up=bool(duration < self.warmup_s + self.window_s),
            warmup_s=self.warmup_s,
            window_s=self.window_s,
        )

    def nmv_block_s(self) -> float:
        """Return the length of one N_MV,z block in seconds (300 s, in whole samples)."""
        return NMV_WINDOWS_PER_BLOCK * self._nmv_n / self.fs


class CoveredComfortMonitor:
    """
    Comfort of the samples predicted with track profile under every axle.

    A sample the model computed over a profile gap (zero excitation, ``covered`` False) is no
    measurement of the ride, so it is **excluded**: the indices are those of a
    :class:`ComfortMonitor` fed only the current covered stretch. An uncovered sample ends
    the stretch; the next covered one starts a fresh monitor (its weighting filter warms up
    again, ``warming_up`` says so), so after a gap Cc_z, N_MV,z and Wz describe the ride since
    the profile came back, and during a gap they are withheld (nan, none). ``duration_s`` of a
    snapshot is the current stretch's length. Beside them the snapshot gives
    ``covered_fraction``, the share of the last ``window_s`` of samples (covered or not) that
    were covered, and ``uncovered_s``, all uncovered time so far: the ride_comfort status is
    not OK while the window holds an uncovered sample (``topics.comfort_content``).
    """

    def __init__(self, fs: float, weighting: str = 'wb-en12299', window_s: float = 5.0,
                 step_s: float = 1.0, **options) -> None:
        """Take the arguments of :class:`ComfortMonitor` (checked now)."""
        self._args = (fs, weighting, window_s, step_s)
        self._options = options
        self._monitor: ComfortMonitor | None = self._fresh()
        self._idle = self._fresh()  # never gets a sample: its snapshot is the withheld values
        self._window_n = round(self._monitor.window_s * self._monitor.fs)
        self._runs: collections.deque = collections.deque()  # (samples, covered) runs
        self._recent = 0
        self._recent_covered = 0
        self._uncovered = 0

    def _fresh(self) -> ComfortMonitor:
        return ComfortMonitor(*self._args, **self._options)

    @property
    def fs(self) -> float:
        """Return the sample rate, Hz."""
        return self._idle.fs

    def update(self, samples: np.ndarray, covered: np.ndarray | None = None) -> None:
        """Add samples (m/s²) with their coverage flags (None: all covered)."""
        a = _checked(samples)
        flags = (np.ones(a.size, bool) if covered is None
                 else np.asarray(covered, dtype=bool).reshape(-1))
        if flags.size != a.size:
            raise RideVibrationError(f'{a.size} samples but {flags.size} coverage flags')
        if not a.size:
            return
        edges = (np.flatnonzero(np.diff(flags)) + 1).tolist()
        for start, stop in zip([0, *edges], [*edges, a.size]):
            covered_run = bool(flags[start])
            self._note(stop - start, covered_run)
            if covered_run:
                if self._monitor is None:
                    self._monitor = self._fresh()
                self._monitor.update(a[start:stop])
            else:
                self._monitor = None
                self._uncovered += stop - start

    def _note(self, n: int, covered: bool) -> None:
        """Keep the runs of the last window of samples."""
        self._runs.append([n, covered])
        self._recent += n
        self._recent_covered += n if covered else 0
        while self._recent - self._runs[0][0] >= self._window_n:
            old_n, old_covered = self._runs.popleft()
            self._recent -= old_n
            self._recent_covered -= old_n if old_covered else 0
        excess = self._recent - self._window_n
        if excess > 0:
            self._runs[0][0] -= excess
            self._recent -= excess
            self._recent_covered -= excess if self._runs[0][1] else 0

    def snapshot(self) -> ComfortSnapshot:
        """Return the current stretch's estimates with the window coverage."""
        monitor = self._monitor if self._monitor is not None else self._idle
        fraction = self._recent_covered / self._recent if self._recent else 1.0
        return dataclasses.replace(monitor.snapshot(), covered_fraction=fraction,
                                   uncovered_s=self._uncovered / monitor.fs)


def _samples(name: str, seconds: float, fs: float) -> int:
    """Return ``seconds`` at ``fs`` in whole samples: at least one, at most MAX_SAMPLES."""
    product = seconds * fs
    if product >= MAX_SAMPLES:  # 1e300 s (or inf): a count that int64 cannot hold
        raise RideVibrationError(f'{name} {seconds:g} s at {fs:g} Hz is {product:.3g} samples:'
                                 f' more than an int64 sample count holds ({MAX_SAMPLES})')
    n = round(product) if math.isfinite(product) else 0
    if n < 1:
        raise RideVibrationError(f'{name} must be at least one sample at {fs:g} Hz, '
                                 f'got {seconds} s')
    return n


def _checked(samples: np.ndarray) -> np.ndarray:
    a = np.array(samples, dtype=float).reshape(-1)
    if not np.all(np.isfinite(a)):
        raise RideVibrationError('acceleration samples must be finite (NaN or inf given)')
    return a


def _n_mv_z(rms_values: list[float]) -> float:
    return 6.0 * float(np.percentile(rms_values, NMV_PERCENTILE, method='linear'))
