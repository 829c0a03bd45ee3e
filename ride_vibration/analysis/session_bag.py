"""
Sessions in bags: write a simulated session, read a recorded one's inputs and outputs.

Writing uses the bag writer's vectorized CDR rows for the fixed-layout messages (speed,
accelerations, single profile samples) and its serializer for the rest (profile segments,
ride_comfort, /diagnostics), in time slices so that chunks stay local in time. Reading uses
the columnar path (``BagReader.read_arrays``) for everything but PointCloud2 and
DiagnosticArray. Sample times are the header stamps (the model time of an output, the
source's time of an input), not the log (receive) times of a recording.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from typing import Callable

import numpy as np

from ride_vibration import topics as tp
from ride_vibration.analysis.session import Session
from ride_vibration.bag import BagReader, BagWriter, bag_topics, encode_rows
from ride_vibration.bag.msgdefs import jazzy_typestore
from ride_vibration.errors import RideVibrationError
from ride_vibration.params import POINTS
from ride_vibration.units import NS

#: metadata.yaml custom_data key of a simulated session's settings (JSON).
SESSION_KEY = 'ride_vibration.simulate'
#: custom_data key of the true vehicle and sensors behind simulated IMU topics (JSON).
MEASURED_KEY = 'ride_vibration.measured'
#: custom_data key naming the line a bag ran on (``simulate --line``; fleet groups by it).
LINE_KEY = 'line'
#: Rate of the chainage topic of a simulated session (the node's chainage_rate default), Hz.
CHAINAGE_RATE_HZ = 20
#: Seconds of session written per slice.
_SLICE_S = 10.0


def session_description(session: Session) -> dict:
    """Return the settings that made a session (stored in the bag's custom_data)."""
    opt, params = session.options, session.params
    return {'track': opt.track if opt.survey is None else 'survey', 'seed': opt.seed,
            'duration_s': opt.duration_s,
            'speed_profile': {'t_s': opt.speed.t_s.tolist(),
                              'speed_mps': opt.speed.speed_mps.tolist()},
            'vehicle': params.name, 'zeta_b': params.zeta_b, 'zeta_c': params.zeta_c,
            'model_rate_hz': opt.model_rate, 'output_rate_hz': opt.output_rate,
            'speed_rate_hz': opt.speed_rate, 'profile_form': opt.profile_form,
            'profile_spacing_m': opt.profile_spacing_m, 'chainage_origin_m': opt.chainage_origin_m,
            'weighting': opt.weighting,
            'track_file': opt.survey.source if opt.survey is not None else None}


def write_session(session: Session, path: os.PathLike | str,
                  compression: str | None = 'zstd', measured=None,
                  line: str | None = None) -> dict[str, int]:
    """
    Write a session as the rosbag2 bag that recording telemetry_sim and the node would give.

    ``measured`` (an ``analysis.measured.MeasuredImu``) adds its ``carbody/imu/*`` topics;
    ``line`` names the line in the metadata (custom_data ``LINE_KEY``).
    Return the message count per topic.
    """
    opt = session.options
    profile_topic = tp.PROFILE_SEGMENTS if opt.profile_form == 'segments' else tp.PROFILE_SAMPLES
    names = [tp.SPEED, profile_topic, *tp.ACCEL.values(), tp.UNCOVERED, tp.CHAINAGE,
             tp.RIDE_COMFORT, tp.DIAGNOSTICS]
    custom = {SESSION_KEY: json.dumps(session_description(session))}
    if measured is not None:
        custom[MEASURED_KEY] = json.dumps(measured.description())
    if line is not None:
        custom[LINE_KEY] = line
    with BagWriter(path, compression=compression, custom_data=custom) as bag:
        for name in names:
            qos = tp.INPUT_QOS if name in (tp.SPEED, profile_topic) else (
                tp.ACCEL_QOS if name in (*tp.ACCEL.values(), tp.UNCOVERED) else
                tp.PUBLISHER_QOS[tp.CHAINAGE] if name == tp.CHAINAGE else tp.STATUS_QOS)
            bag.add_topic(name, tp.TYPES[name], qos)
        if measured is not None:
            measured.add_topics(bag)
        first = int(session.profile_ns[0]) if session.profile_ns.size else int(
            session.speed_ns[0])
        last = max(int(session.accel_ns[-1]), int(session.speed_ns[-1]),
                   int(measured.stamps_ns[-1]) if measured is not None else 0)
        edges = np.arange(first, last + 1, int(_SLICE_S * NS), dtype=np.int64)
        edges = np.append(edges, last + 1)
        for lo, hi in zip(edges[:-1].tolist(), edges[1:].tolist()):
            _write_slice(bag, session, profile_topic, lo, hi)
            if measured is not None:
                measured.write_slice(bag, lo, hi)
        return bag.counts()


def _span(stamps: np.ndarray, lo: int, hi: int) -> slice:
    return slice(int(np.searchsorted(stamps, lo, 'left')),
                 int(np.searchsorted(stamps, hi, 'left')))


def _write_slice(bag: BagWriter, session: Session, profile_topic: str, lo: int, hi: int) -> None:
    """Write every message stamped in [lo, hi)."""
    part = _span(session.profile_ns, lo, hi)
    x, z, stamps = (session.profile_x[part], session.profile_z[part],
                    session.profile_ns[part])
    if profile_topic == tp.PROFILE_SAMPLES and stamps.size:
        bag.write_rows(profile_topic, stamps, encode_rows(
            tp.POINT_TYPE, stamps, {'point.x': x, 'point.z': z}, tp.TRACK_FRAME))
    elif stamps.size:
        bounds = np.flatnonzero(np.diff(stamps)) + 1
        for seg_x, seg_z, seg_t in zip(np.split(x, bounds), np.split(z, bounds),
                                       np.split(stamps, bounds)):
            bag.write(profile_topic, int(seg_t[0]), cloud_bytes(int(seg_t[0]), seg_x, seg_z))
    part = _span(session.speed_ns, lo, hi)
    if part.stop > part.start:
        stamps = session.speed_ns[part]
        bag.write_rows(tp.SPEED, stamps, encode_rows(
            tp.TWIST_TYPE, stamps, {'twist.linear.x': session.speed_mps[part]}, tp.SPEED_FRAME))
    part = _span(session.accel_ns, lo, hi)
    if part.stop > part.start:
        stamps = session.accel_ns[part]
        for i, point in enumerate(POINTS):
            bag.write_rows(tp.ACCEL[point], stamps, encode_rows(
                tp.ACCEL_TYPE, stamps, {'accel.linear.z': session.accel[part, i]},
                tp.FRAMES[point]))
        if session.covered is not None and not session.covered[part].all():
            gap = ~session.covered[part]
            stamps = stamps[gap]
            bag.write_rows(tp.UNCOVERED, stamps, encode_rows(
                tp.POINT_TYPE, stamps, {'point.x': session.accel_chainage_m[part][gap]},
                tp.TRACK_FRAME))
        # The node's chainage estimate at CHAINAGE_RATE_HZ, on output samples (model time).
        pick = np.flatnonzero((session.accel_ns[part] - session.accel_ns[0])
                              % (NS // CHAINAGE_RATE_HZ) == 0)
        if pick.size and session.accel_chainage_m is not None:
            stamps = session.accel_ns[part][pick]
            bag.write_rows(tp.CHAINAGE, stamps, encode_rows(
                tp.POINT_TYPE, stamps, {'point.x': session.accel_chainage_m[part][pick]},
                tp.TRACK_FRAME))
    part = _span(session.comfort_ns, lo, hi)
    for j in range(part.start, part.stop):
        stamp = int(session.comfort_ns[j])
        statuses = [tp.comfort_status(point, session.comfort[j][point]) for point in POINTS]
        bag.write(tp.RIDE_COMFORT, stamp, diagnostic_bytes(stamp, statuses))
        bag.write(tp.DIAGNOSTICS, stamp, diagnostic_bytes(stamp, [_model_status(session, j)]))


def _model_status(session: Session, j: int) -> dict:
    """Return the node's 'model and clock' status at the j-th status time."""
    opt, params = session.options, session.params
    steps = int(session.steps_at_comfort[j])
    values = {'model_rate_hz': opt.model_rate, 'output_rate_hz': opt.output_rate,
              'zeta_b': params.zeta_b, 'zeta_c': params.zeta_c, 'steps': steps,
              'outputs': int(np.searchsorted(session.accel_ns, session.comfort_ns[j], 'right')),
              'chainage_m': float(session.chainage_at_comfort[j]), 'lag_ms': 0.0,
              'lag_max_ms': 0.0, 'clock_jumps_back': 0, 'clock_jumps_forward': 0,
              'last_reset': 'none'}
    return tp.status(tp.MODEL_STATUS, tp.OK, 'running, lag 0.0 ms (simulated session)', values,
                     tp.MODEL_HARDWARE)


def _header(stamp_ns: int, frame_id: str = '') -> object:
    types = jazzy_typestore().types
    sec, nanosec = divmod(int(stamp_ns), NS)
    return types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id=frame_id)


def diagnostic_bytes(stamp_ns: int, statuses: list[dict]) -> bytes:
    """Return the CDR bytes of a DiagnosticArray of statuses given as ``topics.status`` dicts."""
    store = jazzy_typestore()
    status, key_value = (store.types['diagnostic_msgs/msg/DiagnosticStatus'],
                         store.types['diagnostic_msgs/msg/KeyValue'])
    msg = store.types[tp.DIAGNOSTIC_TYPE](header=_header(stamp_ns), status=[
        status(level=st['level'], name=st['name'], message=st['message'],
               hardware_id=st['hardware_id'],
               values=[key_value(key=kv['key'], value=kv['value']) for kv in st['values']])
        for st in statuses])
    return bytes(store.serialize_cdr(msg, tp.DIAGNOSTIC_TYPE))


def cloud_bytes(stamp_ns: int, x: np.ndarray, z: np.ndarray) -> bytes:
    """Return the CDR bytes of a track/vertical_profile PointCloud2 (FLOAT64 x and z)."""
    store = jazzy_typestore()
    field = store.types['sensor_msgs/msg/PointField']
    points = np.empty(x.size, dtype=[('x', '<f8'), ('z', '<f8')])
    points['x'], points['z'] = x, z
    msg = store.types[tp.CLOUD_TYPE](
        header=_header(stamp_ns, tp.TRACK_FRAME), height=1, width=int(x.size),
        fields=[field(name=name, offset=8 * i, datatype=tp.FLOAT64, count=1)
                for i, name in enumerate(('x', 'z'))],
        is_bigendian=False, point_step=16, row_step=16 * int(x.size),
        data=points.view(np.uint8),
        is_dense=bool(np.isfinite(points['x']).all() and np.isfinite(points['z']).all()))
    return bytes(store.serialize_cdr(msg, tp.CLOUD_TYPE))


@dataclasses.dataclass
class RecordedOutputs:
    """The carbody accelerations of a bag: stamps (ns), accel (n, 3) m/s², and notes."""

    stamps_ns: np.ndarray
    accel: np.ndarray
    rate_hz: float
    notes: list[str]


def read_outputs(reader: BagReader, progress: Callable[[float], None] | None = None
                 ) -> RecordedOutputs:
    """Read carbody/accel/{center,front,rear} by header stamp, on their common stamps."""
    found = tp.require_topics(bag_topics(reader), {**{tp.ACCEL[p]: tp.ACCEL_TYPE for p in POINTS},
                                                   tp.SPEED: tp.TWIST_TYPE}, reader.path)
    series, notes = [], []
    fields = ['header.stamp', 'accel.linear.z']
    read = reader.read_arrays_many({found[tp.ACCEL[p]]: fields for p in POINTS}, progress)
    for point in POINTS:
        cols = read[found[tp.ACCEL[point]]]
        stamps, values = cols['header.stamp'], cols['accel.linear.z']
        if stamps.size > 1 and np.any(np.diff(stamps) <= 0):
            order = np.argsort(stamps, kind='stable')
            stamps, values = stamps[order], values[order]
            keep = np.r_[True, np.diff(stamps) > 0]
            if not keep.all():
                notes.append(f'{point}: {int(np.count_nonzero(~keep))} duplicate stamps dropped')
            stamps, values = stamps[keep], values[keep]
        series.append((stamps, values))
    stamps = series[0][0]
    if any(s.size != stamps.size or not np.array_equal(s, stamps) for s, _ in series[1:]):
        common = series[0][0]
        for s, _ in series[1:]:
            common = np.intersect1d(common, s, assume_unique=True)
        notes.append(f'the points hold {[s.size for s, _ in series]} samples: using the '
                     f'{common.size} stamps they share')
        accel = np.column_stack([v[np.searchsorted(s, common)] for s, v in series])
        stamps = common
    else:
        accel = np.column_stack([v for _, v in series])
    if stamps.size < 2:
        raise RideVibrationError(f'{reader.path}: fewer than two carbody acceleration samples')
    steps = np.diff(stamps)
    step = float(np.median(steps))
    irregular = int(np.count_nonzero(np.abs(steps - step) > 0.01 * step))
    if irregular:
        notes.append(f'{irregular} of {steps.size} sample intervals differ from the median '
                     f'{step / 1e6:.3f} ms by > 1 % (gaps or jitter): PSD and comfort assume '
                     'uniform sampling')
    return RecordedOutputs(stamps, accel, NS / step, notes)


#: The fields ``read_speed`` reads.
SPEED_FIELDS = ('header.stamp', 'twist.linear.x')


def speed_request(reader: BagReader) -> dict[str, tuple[str, ...]]:
    """Return what ``read_speed`` reads (topic -> fields); empty where the bag lacks it."""
    topics = bag_topics(reader)
    name = tp.find_topic(topics, tp.SPEED)
    return {name: SPEED_FIELDS} if name and topics[name] == tp.TWIST_TYPE else {}


def read_speed(reader: BagReader) -> tuple[np.ndarray, np.ndarray]:
    """Return the speed messages: header stamps (ns) and twist.linear.x (m/s), by stamp."""
    name = tp.require_topics(bag_topics(reader), {tp.SPEED: tp.TWIST_TYPE}, reader.path)[tp.SPEED]
    cols = reader.read_arrays(name, SPEED_FIELDS)
    stamps, speed = cols['header.stamp'], cols['twist.linear.x']
    order = np.argsort(stamps, kind='stable')
    stamps, speed = stamps[order], speed[order]
    good = np.isfinite(speed) & (speed >= 0)
    return stamps[good], speed[good]


@dataclasses.dataclass(frozen=True)
class Coverage:
    """
    Which output samples of a session were predicted with track profile under every axle.

    ``recorded`` is False for a bag without ``carbody/accel/uncovered`` (its node did not
    publish it): then every sample counts as covered. ``stretches`` are the maximal runs of
    covered samples as [start, stop) indices into the output samples.
    """

    recorded: bool
    covered: np.ndarray
    stretches: tuple[tuple[int, int], ...]
    rate_hz: float

    @property
    def covered_s(self) -> float:
        """Return the covered time, s (samples / rate)."""
        return float(np.count_nonzero(self.covered)) / self.rate_hz

    @property
    def uncovered_s(self) -> float:
        """Return the time predicted without profile under an axle, s."""
        return float(np.count_nonzero(~self.covered)) / self.rate_hz

    def stretches_of(self, min_s: float) -> list[tuple[int, int]]:
        """Return the stretches of at least ``min_s`` seconds."""
        n = min_s * self.rate_hz
        return [(a, b) for a, b in self.stretches if b - a >= n]


def covered_stretches(covered: np.ndarray) -> tuple[tuple[int, int], ...]:
    """Return the [start, stop) index runs where ``covered`` (bool per sample) is True."""
    flags = np.r_[False, np.asarray(covered, dtype=bool), False]
    edges = np.flatnonzero(np.diff(flags.astype(np.int8)))
    return tuple((int(a), int(b)) for a, b in zip(edges[0::2], edges[1::2]))


def session_coverage(stamps_ns: np.ndarray, uncovered_ns: np.ndarray | None,
                     rate_hz: float) -> Coverage:
    """
    Return the coverage of output samples ``stamps_ns`` given the uncovered samples' stamps.

    ``uncovered_ns`` is None when the session does not record it. Stamps match exactly (the
    node stamps both topics with the sample's model time).
    """
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    if uncovered_ns is None:
        covered = np.ones(stamps.size, bool)
    else:
        covered = ~np.isin(stamps, np.asarray(uncovered_ns, dtype=np.int64))
    return Coverage(uncovered_ns is not None, covered, covered_stretches(covered),
                    float(rate_hz))


def read_coverage(reader: BagReader, outputs: RecordedOutputs) -> Coverage:
    """Return which of ``outputs``' samples were predicted with profile under every axle."""
    names = bag_topics(reader)
    name = tp.find_topic(names, tp.UNCOVERED)
    if name is None or names[name] != tp.POINT_TYPE:
        return session_coverage(outputs.stamps_ns, None, outputs.rate_hz)
    stamps = reader.read_arrays(name, ['header.stamp'])['header.stamp']
    return session_coverage(outputs.stamps_ns, stamps, outputs.rate_hz)


def model_settings(reader: BagReader) -> dict[str, float]:
    """
    Return the node's last reported model_rate_hz, zeta_b, zeta_c ({} if not recorded).

    From the ``model and clock`` status on /diagnostics (the live node and simulate both
    publish it); else from a simulated bag's custom_data.
    """
    names = bag_topics(reader)
    diag = tp.find_topic(names, tp.DIAGNOSTICS)
    found: dict[str, float] = {}
    if diag is not None and names[diag] == tp.DIAGNOSTIC_TYPE \
            and diag not in reader.report.skipped_topics:
        for _, _, msg in reader.messages([diag]):
            for st in msg.status:
                if st.name.endswith(': model and clock'):
                    values = {kv.key: kv.value for kv in st.values}
                    for key in ('model_rate_hz', 'zeta_b', 'zeta_c'):
                        try:
                            value = float(values[key])
                        except (KeyError, ValueError):
                            continue
                        if math.isfinite(value):
                            found[key] = value
    if not found:
        described = simulated_settings(reader)
        found = {key: float(described[key]) for key in ('model_rate_hz', 'zeta_b', 'zeta_c')
                 if key in described}
    return found


def simulated_settings(reader: BagReader) -> dict:
    """Return the settings of a bag written by ``simulate`` ({} for other bags)."""
    custom = (reader.metadata.custom_data if reader.metadata else None) or {}
    try:
        return json.loads(custom.get(SESSION_KEY, '{}'))
    except ValueError:
        return {}
