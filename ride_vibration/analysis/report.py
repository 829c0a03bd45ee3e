"""
Offline analysis of a session bag: PSD against the model, comfort over time, a summary.

Reads the carbody accelerations and the speed (columnar fast path), computes per point the
Welch PSD, its third-octave band powers against eq 45 at the session's mean speed on an
assumed track spectrum, the comfort indices of :func:`comfort_report` (Cc_z over time, N_MV,z
per complete 5-min block and the partial one, Sperling Wz per block and overall) and, with a
re-simulation, the same for the model re-run on the recorded inputs with other damping.
The theory overlay assumes the chosen spectrum and vehicle: it is a reference, not a fit.

:func:`analyze_bag` runs named stages, each returning a typed part of the
:class:`~.report_summary.Analysis`: :func:`read_recording`, :func:`covered_part`,
:func:`speed_summary`, :func:`overlay_stretch`, :func:`compare_spectra`,
:func:`session_comfort`, :func:`point_result` and :func:`resimulation_result`.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
from typing import Callable

import numpy as np

from ride_vibration.analysis import psd as psdmod
from ride_vibration.analysis.report_summary import (Analysis, ChainageSummary, ComfortBlock,
                                                    ComfortSummary, CoveredPart, PointResult,
                                                    ResimulatedPoint, ResimulationResult,
                                                    SpectralComparison, SpeedSummary,
                                                    TheorySummary)
from ride_vibration.analysis.resimulate import Resimulation, resimulate
from ride_vibration.analysis.session_bag import (Coverage, RecordedOutputs, model_settings,
                                                 read_coverage, read_outputs,
                                                 read_speed, simulated_settings)
from ride_vibration.analysis.session_chainage import held_speed, session_chainage
from ride_vibration.analysis.track_file import Stretch, traversed_stretch
from ride_vibration.bag import open_bag
from ride_vibration.comfort import ComfortReport, comfort_report
from ride_vibration.comfort.report import merge_reports
from ride_vibration.comfort.sperling import sperling_estimator
from ride_vibration.errors import RideVibrationError
from ride_vibration.model.response import acceleration_psd
from ride_vibration.params import POINTS, VehicleParams, load_params
from ride_vibration.track.profile import axle_offsets
from ride_vibration.track.spectra import TRACK_NAMES, track_spectrum
from ride_vibration.track.survey import read_survey

DEFAULT_TRACK = 'ore-good'
#: A covered stretch shorter than this is left out: it holds no settled Cc_z window (the Wb
#: filter's warm-up, about 4 s, plus one 5-s window), s.
MIN_STRETCH_S = 10.0
#: Less covered time than this in such stretches: refused, no PSD or comfort, s.
MIN_COVERED_S = 30.0
#: Relative speed spread ((max − min)/mean) above which the overlay is flagged approximate.
SPEED_SPREAD_WARN = 0.10

Progress = Callable[[float, str], None]


@dataclasses.dataclass(frozen=True)
class AnalysisOptions:
    """What ``analyze`` was asked for (None: from the bag, else the defaults)."""

    track: str | None = None
    weighting: str = 'wb-en12299'
    segment_s: float = 20.0
    config: str | None = None
    resimulate: bool = False
    zeta_b: float | None = None
    zeta_c: float | None = None
    #: A survey of the line (track/survey.py): the overlay then uses the spectrum of the
    #: stretch traversed, located by the recorded chainage (analysis/track_file.py).
    track_file: str | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class Recording:
    """What the analysis reads from the bag, and the what-if re-simulation run on it."""

    outputs: RecordedOutputs
    coverage: Coverage
    speed_ns: np.ndarray
    speed_mps: np.ndarray
    #: The recorded model settings (/diagnostics) and the simulated session's description.
    settings: dict
    described: dict
    chainage_m: np.ndarray
    chainage_source: str
    #: The vehicle with the recorded damping: the overlay's.
    params: VehicleParams
    resim: Resimulation | None


def analyze_bag(path: str, options: AnalysisOptions = AnalysisOptions(),
                progress: Progress | None = None) -> Analysis:
    """Analyse the session bag at ``path`` (see the module docstring)."""
    report = progress or _no_progress
    warnings: list[str] = []
    rec = read_recording(path, options, report, warnings)
    a, fs = rec.outputs.accel, rec.outputs.rate_hz
    covered = covered_part(rec.coverage, path, warnings)
    used = covered.used(a.shape[0])
    track = _track_name(options, rec.described)
    held = held_speed(rec.speed_ns, rec.speed_mps, rec.outputs.stamps_ns, first_held_back=True)
    speed = speed_summary(held[used], warnings)
    report(0.6, 'PSD')
    line = overlay_stretch(options, rec, used, track, speed.mean_mps, warnings)
    spectra = compare_spectra(rec, list(covered.stretches), options.segment_s, speed.mean_mps,
                              line, track, warnings)
    report(0.75, 'comfort')
    comfort, blocks = session_comfort(a, fs, options.weighting, warnings,
                                      list(covered.stretches))
    resim = (resimulation_result(rec.resim, a, fs, spectra, options.weighting, covered, used)
             if rec.resim is not None else None)
    analysed = a[used]
    report(0.85, 'writing')
    return Analysis(
        bag=str(path), outputs=rec.outputs, speed_samples=(rec.speed_ns, rec.speed_mps),
        chainage_m=rec.chainage_m,
        chainage=ChainageSummary(rec.chainage_source, float(rec.chainage_m[0]),
                                 float(rec.chainage_m[-1])),
        coverage=covered, speed=speed,
        theory=theory_summary(rec, options, track, speed.mean_mps, line), line=line,
        spectra=spectra,
        points={point: point_result(i, analysed, spectra, comfort.get(point))
                for i, point in enumerate(POINTS)},
        comfort=comfort, blocks=tuple(blocks), resimulation=resim, warnings=tuple(warnings))


def _no_progress(fraction: float, stage: str) -> None:
    """Report nothing: no ``progress`` was given."""


def read_recording(path: str, options: AnalysisOptions, report: Progress,
                   warnings: list[str]) -> Recording:
    """Read the outputs, coverage, speed, settings and chainage; re-simulate if asked."""
    with open_bag(path) as reader:
        report(0.0, 'reading accelerations')
        outputs = read_outputs(reader, lambda f: report(0.45 * f, 'reading accelerations'))
        coverage = read_coverage(reader, outputs)
        speed_ns, speed = read_speed(reader)
        settings = model_settings(reader)
        described = simulated_settings(reader)
        chainage, chainage_source = session_chainage(reader, outputs.stamps_ns, speed_ns,
                                                     speed, described)
        warnings += outputs.notes
        params = load_params(options.config).with_damping(
            zeta_b=settings.get('zeta_b'), zeta_c=settings.get('zeta_c'))
        resim = None
        if options.resimulate:
            report(0.5, 're-simulating')
            what_if = params.with_damping(zeta_b=options.zeta_b, zeta_c=options.zeta_c)
            rate = settings.get('model_rate_hz')
            resim = resimulate(reader, outputs, what_if, int(rate) if rate else None)
            warnings += resim.notes
    return Recording(outputs, coverage, speed_ns, speed, settings, described, chainage,
                     chainage_source, params, resim)


def _track_name(options: AnalysisOptions, described: dict) -> str:
    """Return the spectrum the overlay assumes: --track, else the simulated one's, else ORE."""
    track = options.track or described.get('track') or DEFAULT_TRACK
    return track if track in TRACK_NAMES else DEFAULT_TRACK


def covered_part(coverage: Coverage, path: str, warnings: list[str]) -> CoveredPart:
    """
    Return the stretches to analyse and what they cover (summary.json's ``coverage``).

    Samples predicted without track profile under an axle (zero excitation) are no
    measurement: only covered stretches of at least MIN_STRETCH_S count, and less than
    MIN_COVERED_S of them is refused with one line. A bag that does not record coverage is
    analysed whole, with a warning that says so.
    """
    n, rate = coverage.covered.size, coverage.rate_hz
    seen = dict(recorded=coverage.recorded, duration_s=n / rate, covered_s=coverage.covered_s,
                uncovered_s=coverage.uncovered_s,
                covered_fraction=coverage.covered_s * rate / n if n else 1.0)
    whole = CoveredPart(stretches=((0, n),), **seen, analysed_s=n / rate,
                        stretches_s=((0.0, n / rate),))
    if not coverage.recorded:
        warnings.append('the bag does not record which samples were predicted over a profile '
                        'gap (no carbody/accel/uncovered topic: recorded before it existed?): '
                        'analysed as if the track profile covered every sample')
        return whole
    if coverage.uncovered_s == 0:
        return whole
    stretches = coverage.stretches_of(MIN_STRETCH_S)
    analysed = sum(b - a for a, b in stretches) / rate
    skipped = len(coverage.stretches) - len(stretches)
    what = (f'{coverage.uncovered_s:.1f} s of the {n / rate:.1f} s '
            f'({100 * coverage.uncovered_s * rate / n:.0f} %) were predicted without track '
            'profile under an axle (zero excitation, carbody/accel/uncovered)')
    if analysed < MIN_COVERED_S:
        raise RideVibrationError(
            f'{path}: {what}; only {analysed:.1f} s lie in covered stretches of at least '
            f'{MIN_STRETCH_S:g} s: too little for an honest PSD and comfort (need '
            f'{MIN_COVERED_S:g} s)')
    warnings.append(f'{what}: PSD and comfort are over the {len(stretches)} covered '
                    f'stretch(es) only, {analysed:.1f} s'
                    + (f' ({skipped} shorter than {MIN_STRETCH_S:g} s left out)'
                       if skipped else ''))
    return CoveredPart(stretches=tuple(stretches), **seen, analysed_s=analysed,
                       stretches_s=tuple((a / rate, b / rate) for a, b in stretches),
                       skipped_stretches=skipped, min_stretch_s=MIN_STRETCH_S)


def speed_summary(held: np.ndarray, warnings: list[str]) -> SpeedSummary:
    """Return mean/min/max speed over the output samples (speed held as the node holds it)."""
    if held.size == 0:
        return SpeedSummary(mean_mps=0.0, mean_kmh=0.0, min_kmh=0.0, max_kmh=0.0, spread=0.0)
    mean = float(held.mean())
    spread = float((held.max() - held.min()) / mean) if mean > 0 else 0.0
    if spread > SPEED_SPREAD_WARN:
        warnings.append(f'speed varies by {100 * spread:.0f} % of its mean '
                        f'({3.6 * held.min():.0f}-{3.6 * held.max():.0f} km/h): the theory '
                        f'overlay at the mean speed ({3.6 * mean:.0f} km/h) is approximate')
    return SpeedSummary(mean_mps=mean, mean_kmh=3.6 * mean, min_kmh=3.6 * float(held.min()),
                        max_kmh=3.6 * float(held.max()), spread=spread)


def overlay_stretch(options: AnalysisOptions, rec: Recording, used: np.ndarray, track: str,
                    mean_speed: float, warnings: list[str]) -> Stretch | None:
    """Return the surveyed stretch the overlay's spectrum comes from (None: ``track``'s)."""
    line = _line_stretch(options, rec.params,
                         rec.chainage_m[used] if used.any() else rec.chainage_m,
                         rec.chainage_source)
    if line is not None and line.note(mean_speed):
        warnings.append(line.note(mean_speed))
    survey = rec.described.get('track_file')
    if line is None and survey:
        warnings.append(f'the session was simulated on the survey {survey}, but the overlay '
                        f'assumes the {track} spectrum: add --track-file {survey} to compare '
                        'with the line\'s own')
    return line


def _line_stretch(options: AnalysisOptions, params: VehicleParams, chainage: np.ndarray,
                  source: str) -> Stretch | None:
    """Return the surveyed stretch the axles ran over (None without --track-file)."""
    if not options.track_file:
        return None
    offsets = axle_offsets(params.a_c, params.a_b)
    return traversed_stretch(read_survey(options.track_file),
                             float(chainage.min() + offsets[-1]),
                             float(chainage.max() + offsets[0]), source)


def compare_spectra(rec: Recording, stretches: list[tuple[int, int]], segment_s: float,
                    mean_speed: float, line: Stretch | None, track: str,
                    warnings: list[str]) -> SpectralComparison:
    """Return the Welch PSDs and band powers: recorded, eq 45 at the mean speed, re-run."""
    fs, params = rec.outputs.rate_hz, rec.params
    welch = psdmod.welch_psd(rec.outputs.accel, fs, segment_s, stretches)
    centres, lo, hi = psdmod.third_octave_bands(*psdmod.COMPARISON_BAND_HZ)
    band_lo, band_hi = np.array([psdmod.COMPARISON_BAND_HZ[0]]), np.array(
        [min(psdmod.COMPARISON_BAND_HZ[1], fs / 2)])
    powers = {'measured': psdmod.measured_band_power(welch, lo, hi)}
    totals = {'measured': psdmod.measured_band_power(welch, band_lo, band_hi)[:, 0]}
    theory_psd = None
    if mean_speed > 0:
        spectrum = line.spectrum if line is not None else track_spectrum(track)
        positive = welch.f_hz > 0
        theory_psd = np.full_like(welch.psd, np.nan)
        theory_psd[:, positive] = acceleration_psd(params, mean_speed, welch.f_hz[positive],
                                                   spectrum)
        powers['theory'] = psdmod.theory_band_power(params, mean_speed, spectrum, lo, hi)
        totals['theory'] = psdmod.theory_band_power(params, mean_speed, spectrum, band_lo,
                                                    band_hi, per_band=4000)[:, 0]
    else:
        warnings.append('the train did not move: no theoretical PSD')
    resim_welch = None
    if rec.resim is not None:
        resim_welch = psdmod.welch_psd(rec.resim.accel, fs, segment_s, stretches)
        powers['resimulated'] = psdmod.measured_band_power(resim_welch, lo, hi)
        totals['resimulated'] = psdmod.measured_band_power(resim_welch, band_lo, band_hi)[:, 0]
    return SpectralComparison(welch, theory_psd, resim_welch, centres, lo, hi,
                              (float(band_lo[0]), float(band_hi[0])), powers, totals)


def theory_summary(rec: Recording, options: AnalysisOptions, track: str, mean_speed: float,
                   line: Stretch | None) -> TheorySummary:
    """Return what the overlay assumes: track and its source, vehicle, damping, speed."""
    params = rec.params
    common = dict(vehicle=params.name, config=options.config, zeta_b=params.zeta_b,
                  zeta_c=params.zeta_c,
                  damping_source=('recorded (/diagnostics model status)'
                                  if 'zeta_b' in rec.settings
                                  else 'the vehicle file (not recorded in the bag)'),
                  speed_mps=mean_speed)
    vehicle = options.config or 'the packaged reference vehicle'
    if line is not None:
        note = line.note(mean_speed)
        return TheorySummary(
            track=f'{options.track_file} {line.start_m:.0f}-{line.end_m:.0f} m',
            track_source=f'--track-file (chainage: {line.chainage_source})', **common,
            assumption=f'eq 45 at the mean speed on the spectrum estimated from the survey '
                       f'over the stretch traversed, for {vehicle}'
                       + (f'; {note}' if note else ''))
    track_source = ('--track' if options.track else
                    'the simulated session' if rec.described.get('track') == track
                    else 'default')
    return TheorySummary(
        track=track, track_source=track_source, **common,
        assumption=f'eq 45 at the mean speed on the {track} spectrum for {vehicle}; the '
                   'measured PSD matches it only if the track really has that spectrum')


def point_result(i: int, a: np.ndarray, spectra: SpectralComparison,
                 comfort: ComfortReport | None) -> PointResult:
    """Return point ``i``'s r.m.s. of ``a`` (the analysed samples), band figures, comfort."""
    powers, totals = spectra.powers, spectra.totals
    theory = db = worst = None
    if 'theory' in totals:
        theory = float(math.sqrt(totals['theory'][i]))
        db = float(psdmod.decibels(totals['measured'][i] / totals['theory'][i]))
        worst = float(np.max(np.abs(psdmod.decibels(powers['measured'][i]
                                                    / powers['theory'][i]))))
    return PointResult(
        rms_mps2=float(np.sqrt(np.mean((a[:, i] - a[:, i].mean()) ** 2))),
        band_rms_measured_mps2=float(math.sqrt(totals['measured'][i])),
        band_rms_theory_mps2=theory, band_rms_db=db, third_octave_max_abs_db=worst,
        comfort=comfort_summary(comfort) if comfort else None)


def comfort_summary(rep: ComfortReport) -> ComfortSummary:
    """Return the comfort figures summary.json gives (Cc_z over its settled windows)."""
    settled = rep.cc_z[~rep.cc_z_warmup]
    return ComfortSummary(
        weighting=rep.weighting, weighted_rms_mps2=rep.weighted_rms,
        cc_z_max_mps2=float(settled.max()) if settled.size else None,
        cc_z_mean_mps2=float(settled.mean()) if settled.size else None,
        n_mv_z=tuple(rep.n_mv_z), n_mv_z_partial=rep.n_mv_z_partial,
        n_mv_z_partial_windows=rep.n_mv_z_partial_windows,
        en12299_class=rep.en12299_class, class_source=rep.class_source,
        sperling_wz=rep.sperling_wz, sperling_method=rep.sperling_method,
        sperling_class=rep.sperling_class, warmup_s=rep.warmup_s)


def session_comfort(a: np.ndarray, fs: float, weighting: str, warnings: list[str],
                    stretches: list[tuple[int, int]]
                    ) -> tuple[dict[str, ComfortReport], list[ComfortBlock]]:
    """
    Return the comfort report per point and the per-block table (N_MV,z, Wz).

    Each stretch is a record of its own (5-min blocks from its first sample); the per-point
    report merges them (:func:`merge_reports`).
    """
    def point_comfort(i: int) -> tuple[ComfortReport, list[tuple]]:
        parts = [comfort_report(a[lo:hi, i], fs, weighting) for lo, hi in stretches]
        rows = []
        for (lo, hi), rep in zip(stretches, parts):
            block_n = int(round(rep.n_mv_z_block_s * fs))
            for index, start in enumerate(range(lo, hi, block_n)):
                est = sperling_estimator(rep.sperling_method, fs)
                est.push(a[start:min(start + block_n, hi), i])
                complete = index < len(rep.n_mv_z)
                rows.append((start, min(start + block_n, hi), complete,
                             rep.n_mv_z[index] if complete else rep.n_mv_z_partial, est.wz()))
        return merge_reports(parts, stretches), rows

    try:
        # One thread per point: the weighting filters release the GIL.
        with concurrent.futures.ThreadPoolExecutor(len(POINTS)) as pool:
            results = dict(zip(POINTS, pool.map(point_comfort, range(len(POINTS)))))
    except ValueError as err:
        warnings.append(f'no comfort indices: {err}')
        return {}, []
    reports = {point: rep for point, (rep, _) in results.items()}
    blocks = [ComfortBlock(index, start / fs, stop / fs, complete,
                           {point: rows[index][3] for point, (_, rows) in results.items()},
                           {point: rows[index][4] for point, (_, rows) in results.items()})
              for index, (start, stop, complete, _, _) in enumerate(results[POINTS[0]][1])]
    return reports, blocks


def resimulation_result(resim: Resimulation, a: np.ndarray, fs: float,
                        spectra: SpectralComparison, weighting: str, covered: CoveredPart,
                        used: np.ndarray) -> ResimulationResult:
    """Return the re-simulation against the recorded ``a`` over the analysed samples."""
    comfort = session_comfort(resim.accel, fs, weighting, [], list(covered.stretches))[0]
    totals = spectra.totals
    a, resim_accel = a[used], resim.accel[used]
    points = {}
    for i, point in enumerate(POINTS):
        recorded = float(np.sqrt(np.mean(a[:, i] ** 2)))
        diff = float(np.sqrt(np.mean((resim_accel[:, i] - a[:, i]) ** 2)))
        points[point] = ResimulatedPoint(
            rms_mps2=float(np.sqrt(np.mean(resim_accel[:, i] ** 2))),
            band_rms_mps2=float(math.sqrt(totals['resimulated'][i])),
            band_rms_db_vs_recorded=float(psdmod.decibels(totals['resimulated'][i]
                                                          / totals['measured'][i])),
            rms_difference_to_recorded_pct=100.0 * diff / recorded if recorded else None,
            comfort=comfort_summary(comfort[point]) if point in comfort else None)
    return ResimulationResult(resim.zeta_b, resim.zeta_c, resim.model_rate_hz,
                              resim.chainage_origin_m, points)
