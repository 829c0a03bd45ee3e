"""
What ``analyze`` found, as typed results, and :func:`to_summary`, their summary.json.

:func:`~ride_vibration.analysis.report.analyze_bag` builds one :class:`Analysis` from the
results of its stages; the fleet and the command line read its fields, and summary.json (and
``analyze --json``) is :func:`to_summary` of it: the keys, their order and the values a
reader of that file relies on (docs/command-line.md).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ride_vibration.analysis import psd as psdmod
from ride_vibration.analysis.session_bag import RecordedOutputs
from ride_vibration.analysis.track_file import Stretch
from ride_vibration.comfort import ComfortReport
from ride_vibration.params import POINTS


@dataclasses.dataclass(frozen=True)
class CoveredPart:
    """The samples analysed: the covered stretches (sample ranges) and what they cover, s."""

    stretches: tuple[tuple[int, int], ...]
    recorded: bool
    duration_s: float
    covered_s: float
    uncovered_s: float
    covered_fraction: float
    analysed_s: float
    stretches_s: tuple[tuple[float, float], ...]
    #: Covered stretches shorter than ``min_stretch_s`` left out (None: nothing was cut).
    skipped_stretches: int | None = None
    min_stretch_s: float | None = None

    def used(self, n: int) -> np.ndarray:
        """Return the mask of the ``n`` output samples that lie in the stretches."""
        used = np.zeros(n, bool)
        for start, stop in self.stretches:
            used[start:stop] = True
        return used

    def to_dict(self) -> dict:
        """Return summary.json's ``coverage``."""
        out = {'recorded': self.recorded, 'duration_s': self.duration_s,
               'covered_s': self.covered_s, 'uncovered_s': self.uncovered_s,
               'covered_fraction': self.covered_fraction, 'analysed_s': self.analysed_s,
               'stretches_s': [list(span) for span in self.stretches_s]}
        if self.skipped_stretches is not None:
            out.update(skipped_stretches=self.skipped_stretches,
                       min_stretch_s=self.min_stretch_s)
        return out


@dataclasses.dataclass(frozen=True)
class SpeedSummary:
    """Speed over the analysed samples (held as the node holds it): m/s, km/h, spread."""

    mean_mps: float
    mean_kmh: float
    min_kmh: float
    max_kmh: float
    #: (max − min) / mean.
    spread: float


@dataclasses.dataclass(frozen=True)
class ChainageSummary:
    """Where the carbody centre ran, m, and where that chainage came from."""

    source: str
    start_m: float
    end_m: float


@dataclasses.dataclass(frozen=True)
class TheorySummary:
    """What the eq-45 overlay assumes: track, vehicle, damping, speed, in words."""

    track: str
    track_source: str
    vehicle: str
    config: str | None
    zeta_b: float
    zeta_c: float
    damping_source: str
    speed_mps: float
    assumption: str


@dataclasses.dataclass(frozen=True, eq=False)
class SpectralComparison:
    """
    The Welch PSDs (recorded, theory, re-simulated) and their band powers, (m/s²)².

    ``powers`` and ``totals`` map 'measured', 'theory' (a moving train), 'resimulated' (a
    re-simulation) to the third-octave powers (points, bands) and the ``band_hz`` power per
    point.
    """

    welch: psdmod.WelchPSD
    theory_psd: np.ndarray | None
    resim_welch: psdmod.WelchPSD | None
    centre_hz: np.ndarray
    lower_hz: np.ndarray
    upper_hz: np.ndarray
    band_hz: tuple[float, float]
    powers: dict[str, np.ndarray]
    totals: dict[str, np.ndarray]

    def third_octave(self) -> dict:
        """Return summary.json's ``third_octave``: band edges, then the powers per point."""
        return {'centre_hz': self.centre_hz.tolist(), 'lower_hz': self.lower_hz.tolist(),
                'upper_hz': self.upper_hz.tolist(),
                **{point: {key: value[i].tolist() for key, value in self.powers.items()}
                   for i, point in enumerate(POINTS)}}


@dataclasses.dataclass(frozen=True)
class ComfortSummary:
    """A point's comfort indices (:class:`ComfortReport`) as summary.json gives them."""

    weighting: str
    weighted_rms_mps2: float
    #: Over the settled Cc_z windows (None: none settled).
    cc_z_max_mps2: float | None
    cc_z_mean_mps2: float | None
    n_mv_z: tuple[float, ...]
    n_mv_z_partial: float | None
    n_mv_z_partial_windows: int
    en12299_class: str | None
    class_source: str | None
    sperling_wz: float
    sperling_method: str
    sperling_class: str | None
    warmup_s: float

    @property
    def n_mv_z_last(self) -> float | None:
        """Return N_MV,z of the last complete 5-min block, else of the partial one."""
        return self.n_mv_z[-1] if self.n_mv_z else self.n_mv_z_partial

    def to_dict(self) -> dict:
        """Return the point's ``comfort`` entry."""
        return {**dataclasses.asdict(self), 'n_mv_z': list(self.n_mv_z)}


@dataclasses.dataclass(frozen=True)
class PointResult:
    """One point's r.m.s. and band r.m.s. (m/s²) against the theory (dB), and its comfort."""

    rms_mps2: float
    band_rms_measured_mps2: float
    #: None (and absent from summary.json): no theory, the train did not move.
    band_rms_theory_mps2: float | None
    band_rms_db: float | None
    third_octave_max_abs_db: float | None
    comfort: ComfortSummary | None

    def to_dict(self) -> dict:
        """Return the point's entry of summary.json's ``points``."""
        out = {'rms_mps2': self.rms_mps2, 'band_rms_measured_mps2': self.band_rms_measured_mps2}
        if self.band_rms_theory_mps2 is not None:
            out.update(band_rms_theory_mps2=self.band_rms_theory_mps2,
                       band_rms_db=self.band_rms_db,
                       third_octave_max_abs_db=self.third_octave_max_abs_db)
        out['comfort'] = self.comfort.to_dict() if self.comfort else None
        return out


@dataclasses.dataclass(frozen=True)
class ComfortBlock:
    """One 5-min block (the last one may be partial): its span, s, N_MV,z and Wz per point."""

    block: int
    start_s: float
    end_s: float
    complete: bool
    n_mv_z: dict[str, float | None]
    sperling_wz: dict[str, float]

    def to_dict(self) -> dict:
        """Return the block's row (summary.json's ``comfort_blocks``, comfort_blocks.csv)."""
        row = {'block': self.block, 'start_s': self.start_s, 'end_s': self.end_s,
               'complete': self.complete}
        for point in self.n_mv_z:
            row[f'{point}_n_mv_z'] = self.n_mv_z[point]
            row[f'{point}_sperling_wz'] = self.sperling_wz[point]
        return row


@dataclasses.dataclass(frozen=True)
class ResimulatedPoint:
    """One point of the re-simulation against the recorded: r.m.s., band dB, comfort."""

    rms_mps2: float
    band_rms_mps2: float
    band_rms_db_vs_recorded: float
    #: None: the recorded signal is all zero.
    rms_difference_to_recorded_pct: float | None
    comfort: ComfortSummary | None

    def to_dict(self) -> dict:
        """Return the point's entry of summary.json's ``resimulation.points``."""
        return {**dataclasses.asdict(self),
                'comfort': self.comfort.to_dict() if self.comfort else None}


@dataclasses.dataclass(frozen=True)
class ResimulationResult:
    """The what-if: the model re-run on the recorded inputs with this damping."""

    zeta_b: float
    zeta_c: float
    model_rate_hz: int
    chainage_origin_m: float
    points: dict[str, ResimulatedPoint]

    def to_dict(self) -> dict:
        """Return summary.json's ``resimulation``."""
        return {'zeta_b': self.zeta_b, 'zeta_c': self.zeta_c,
                'model_rate_hz': self.model_rate_hz,
                'chainage_origin_m': self.chainage_origin_m,
                'points': {point: r.to_dict() for point, r in self.points.items()}}


@dataclasses.dataclass(frozen=True, eq=False)
class Analysis:
    """Everything ``analyze`` computed: the stages' results and the arrays behind the files."""

    bag: str
    #: The recorded accelerations and the speed (stamps ns, m/s) the figures came from.
    outputs: RecordedOutputs
    speed_samples: tuple[np.ndarray, np.ndarray]
    #: The carbody-centre chainage of each output sample, m (:func:`session_chainage`).
    chainage_m: np.ndarray
    chainage: ChainageSummary
    coverage: CoveredPart
    speed: SpeedSummary
    theory: TheorySummary
    #: The surveyed stretch the overlay's spectrum came from (None without --track-file).
    line: Stretch | None
    spectra: SpectralComparison
    points: dict[str, PointResult]
    comfort: dict[str, ComfortReport]
    blocks: tuple[ComfortBlock, ...]
    resimulation: ResimulationResult | None
    warnings: tuple[str, ...]

    @property
    def duration_s(self) -> float:
        """Return the time from the first to the last output sample, s."""
        return (self.outputs.stamps_ns[-1] - self.outputs.stamps_ns[0]) / 1e9

    @property
    def samples(self) -> int:
        """Return the number of output samples per point."""
        return int(self.outputs.accel.shape[0])

    @property
    def summary(self) -> dict:
        """Return :func:`to_summary` of this analysis (no ``files``)."""
        return to_summary(self)


def to_summary(analysis: Analysis, files: dict[str, str] | None = None) -> dict:
    """Return the summary.json of ``analysis``; ``files`` (name -> path) when written."""
    a, spectra = analysis, analysis.spectra
    summary = {
        'bag': a.bag, 'duration_s': a.duration_s, 'samples': a.samples,
        'output_rate_hz': a.outputs.rate_hz,
        'coverage': a.coverage.to_dict(),
        'speed': dataclasses.asdict(a.speed),
        'theory': dataclasses.asdict(a.theory),
        'chainage': dataclasses.asdict(a.chainage),
        'track_file': a.line.summary(a.speed.mean_mps) if a.line is not None else None,
        'psd': spectra.welch.settings(),
        'band_hz': list(spectra.band_hz),
        'points': {point: result.to_dict() for point, result in a.points.items()},
        'comfort_blocks': [block.to_dict() for block in a.blocks],
        'third_octave': spectra.third_octave(),
        'resimulation': a.resimulation.to_dict() if a.resimulation else None,
        'warnings': list(a.warnings),
    }
    if files is not None:
        summary['files'] = dict(files)
    return summary
