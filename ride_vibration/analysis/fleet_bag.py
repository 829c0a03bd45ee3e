"""
One bag of a fleet: the ``analyze`` core (no plots), its coach and its chainage sections.

:func:`analyze_fleet_bag` is what a Dask worker runs per bag, and what a plain loop runs: it
knows nothing of Dask or ROS, takes a path (the worker reads the bag itself: bags are never
shipped through the scheduler) and returns a small, picklable :class:`BagResult`. A bag that
cannot be analysed (corrupt, foreign, empty, too short) is a result with its one-line error,
never an exception, so one bad bag cannot stop a fleet.

Chainage per sample: the recorded ``chainage`` topic (``geometry_msgs/PointStamped``,
``point.x`` = carbody-centre chainage in m, docs/node.md) at the acceleration stamps, read
as ``analyze`` reads it (linear, but for the jumps where the node re-anchored; none outside
its span); a bag without it gets the chainage integrated from its speed (held between
messages, as the node does) from the simulated session's origin or 0, and is flagged
``chainage_source: integrated from speed``.

A bag with measured accelerations (``carbody/imu/*``) also gets the damping ``identify``
finds in it (ζ_c, ζ_b, per bogie where the data tell them apart, with 95 % intervals): the
coaches' damping over time, and the line's longitudinal level ``track-estimate`` finds in
them per section (:mod:`.fleet_track`); a bag without IMUs says so in its row.
"""

from __future__ import annotations

import dataclasses
import datetime
import os
import pathlib
import resource
import socket
import time

import numpy as np

from ride_vibration import topics as tp
from ride_vibration.analysis import line_map
from ride_vibration.analysis.fleet_track import NO_IMUS, TRACK_BANDS, bag_track
from ride_vibration.analysis.identify import identify
from ride_vibration.analysis.report import Analysis, AnalysisOptions, analyze_bag
from ride_vibration.analysis.session_bag import simulated_settings
from ride_vibration.analysis.session_chainage import held_speed, read_chainage
from ride_vibration.bag import BagReader, bag_topics, open_bag
from ride_vibration.comfort.weighting import weighting_filter
from ride_vibration.errors import RideVibrationError
from ride_vibration.model.points import point_positions
from ride_vibration.params import POINTS, load_params

#: metadata.yaml custom_data key that names a bag's coach, unless --group-by says another.
COACH_KEY = 'coach'
CHAINAGE_RECORDED = 'recorded'
CHAINAGE_INTEGRATED = 'integrated from speed'


@dataclasses.dataclass(frozen=True)
class FleetOptions:
    """What each bag is analysed with: analyze's options, the sections, the grouping."""

    analysis: AnalysisOptions = AnalysisOptions()
    section_m: float = 100.0
    group_by: str = COACH_KEY
    track_section_m: float = 200.0


@dataclasses.dataclass
class BagResult:
    """One bag's row of the fleet report; ``sections`` per point (line_map.RUN_COLUMNS)."""

    index: int
    path: str
    ok: bool
    error: str | None = None
    coach: str = ''
    coach_source: str = ''
    row: dict = dataclasses.field(default_factory=dict)
    sections: dict[str, dict[str, np.ndarray]] = dataclasses.field(default_factory=dict)
    measured_topics: list[str] = dataclasses.field(default_factory=list)
    damping: dict | None = None
    track: dict | None = None
    host: str = ''
    pid: int = 0
    task_s: float = 0.0
    task_cpu_s: float = 0.0
    peak_rss_mb: float = 0.0


def analyze_fleet_bag(index: int, path: str, options: FleetOptions) -> BagResult:
    """Analyse one bag for the fleet report; any failure is the result's one-line error."""
    start, cpu = time.perf_counter(), time.process_time()
    result = BagResult(index, path, ok=False, coach=bag_directory_name(path),
                       coach_source='directory', host=socket.gethostname(), pid=os.getpid())
    try:
        _analyze_into(result, options)
        result.ok = True
    except RideVibrationError as err:
        result.error = _one_line(str(err))
    except Exception as err:  # noqa: BLE001 (a fleet run must survive any bag)
        result.error = _one_line(f'{type(err).__name__}: {err}')
    result.task_s = time.perf_counter() - start
    result.task_cpu_s = time.process_time() - cpu     # the worker runs one bag at a time
    result.peak_rss_mb = peak_rss_mb()
    return result


def peak_rss_mb() -> float:
    """
    Return this process's peak resident memory, MB.

    VmHWM of /proc/self/status where there is one: it belongs to this process image, whereas
    ``ru_maxrss`` carries the parent's peak across the exec that started a spawned worker.
    """
    try:
        with open('/proc/self/status', encoding='ascii') as f:
            for line in f:
                if line.startswith('VmHWM:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def bag_directory_name(path: str) -> str:
    """Return the name of the folder that holds the bag (a bag directory or a bare .mcap)."""
    return pathlib.Path(path).resolve().parent.name or '/'


def _one_line(text: str) -> str:
    return ' '.join(text.split()) or 'failed without a message'


def _analyze_into(result: BagResult, options: FleetOptions) -> None:
    analysis = analyze_bag(result.path, options.analysis)
    if not analysis.comfort:
        reason = next((w for w in analysis.warnings if w.startswith('no comfort')),
                      'no comfort indices')
        raise RideVibrationError(f'{result.path}: {reason}')
    with open_bag(result.path) as reader:
        custom = (reader.metadata.custom_data if reader.metadata else None) or {}
        if options.group_by in custom:
            result.coach, result.coach_source = custom[options.group_by], \
                f'metadata {options.group_by}'
        chainage, source = sample_chainage(reader, analysis)
        names = bag_topics(reader)
        result.measured_topics = [name for name in (tp.find_topic(names, topic)
                                                    for topic in tp.IMU.values()) if name]
        params = load_params(options.analysis.config)
        if result.measured_topics:
            result.damping = identified_damping(reader, params, analysis)
            config = options.analysis.config
            result.track = bag_track(reader, params, f'vehicle file {config}' if config
                                     else 'the nominal reference vehicle (no --config)',
                                     options.track_section_m)
    lever = params.L / 2 - point_positions(params)      # centre 0, front +a_c, rear -a_c
    outputs, fs = analysis.outputs, analysis.outputs.rate_hz
    speed = held_speed(*analysis.speed_samples, outputs.stamps_ns)
    for i, point in enumerate(POINTS):
        rep = analysis.comfort[point]
        weighted = np.zeros(outputs.accel.shape[0])
        settled = np.zeros(outputs.accel.shape[0], bool)
        # Each covered stretch filtered from rest, as analyze does; samples predicted over a
        # profile gap (zero excitation) belong to no section: they count in no comfort figure.
        for lo, hi in analysis.coverage.stretches:
            weighted[lo:hi] = weighting_filter(options.analysis.weighting, fs).process(
                outputs.accel[lo:hi, i])
            settled[lo:hi] = np.arange(hi - lo) >= rep.warmup_s * fs
        # Cc_z times are sample-index times from the first sample (analyze's convention).
        centre = (rep.cc_z_t[~rep.cc_z_warmup] - rep.window_s / 2) * fs
        centre_s = np.interp(centre, np.arange(chainage.size), chainage) + lever[i]
        result.sections[point] = line_map.run_sections(
            chainage + lever[i], weighted, settled, speed, rep.cc_z[~rep.cc_z_warmup],
            centre_s, options.section_m)
    finite = chainage[np.isfinite(chainage)]
    result.row = _row(analysis, source, finite)
    result.row['track'] = track_row(result.track)


def track_row(track: dict | None) -> str:
    """Return what the bag gave the track map, in words (no IMUs, an error, its sections)."""
    if track is None:
        return NO_IMUS
    if 'error' in track:
        return f'no track estimate: {track["error"]}'
    reported = sum(any(sec[f'{b}_std_mm'] is not None for b in TRACK_BANDS)
                   for sec in track['sections'])
    return f'{reported} sections with D1, D2 or D3 estimated'


def identified_damping(reader: BagReader, params, analysis: Analysis) -> dict:
    """
    Return the damping ``identify`` finds from the bag's measured accelerations.

    {'start_utc', 'estimates': name -> {value, low, high, determined}, 'notes'}; a bag
    that cannot be identified (too short, too noisy) keeps its comfort row and says why
    under 'error'.
    """
    start = datetime.datetime.fromtimestamp(int(analysis.outputs.stamps_ns[0]) / 1e9,
                                            datetime.timezone.utc).isoformat()
    try:
        found = identify(reader, params).summary()
    except RideVibrationError as err:
        return {'start_utc': start, 'error': _one_line(str(err))}
    return {'start_utc': start, 'estimates': found['estimates'], 'notes': found['notes']}


def sample_chainage(reader: BagReader, analysis: Analysis) -> tuple[np.ndarray, str]:
    """
    Return the carbody-centre chainage (m) at each acceleration sample, and its source.

    The recorded chainage as ``analyze`` found it (linear, but for the jumps where the node
    re-anchored: ``session_chainage.chainage_at``), none outside its span; else the held
    speed integrated.
    """
    stamps = analysis.outputs.stamps_ns
    recorded = read_chainage(reader)
    if recorded is not None and recorded[0].size >= 2:
        at = recorded[0]
        inside = (stamps >= at[0]) & (stamps <= at[-1])
        return np.where(inside, analysis.chainage_m, np.nan), CHAINAGE_RECORDED
    origin = float(simulated_settings(reader).get('chainage_origin_m', 0.0))
    held = held_speed(*analysis.speed_samples, stamps)
    return origin + np.concatenate(([0.0], np.cumsum(held[:-1] * np.diff(stamps) / 1e9))), \
        CHAINAGE_INTEGRATED


def _row(analysis: Analysis, source: str, chainage: np.ndarray) -> dict:
    """Return the bag's summary row: duration, distance, speed, comfort per point."""
    speed, theory = analysis.speed, analysis.theory
    row = {'duration_s': analysis.duration_s, 'output_rate_hz': analysis.outputs.rate_hz,
           'speed_mean_kmh': speed.mean_kmh, 'speed_min_kmh': speed.min_kmh,
           'speed_max_kmh': speed.max_kmh, 'chainage_source': source,
           'chainage_start_m': float(chainage[0]) if chainage.size else None,
           'chainage_end_m': float(chainage[-1]) if chainage.size else None,
           'zeta_b': theory.zeta_b, 'zeta_c': theory.zeta_c,
           'damping_source': theory.damping_source,
           'warnings': list(analysis.warnings), 'points': {}}
    for point in POINTS:
        p = analysis.points[point]
        c = p.comfort
        row['points'][point] = {
            'weighted_rms_mps2': c.weighted_rms_mps2, 'cc_z_max_mps2': c.cc_z_max_mps2,
            'n_mv_z': c.n_mv_z_last, 'en12299_class': c.en12299_class,
            'sperling_wz': c.sperling_wz, 'band_rms_db_vs_theory': p.band_rms_db}
    return row
