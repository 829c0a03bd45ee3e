"""
Where the train was in a recorded session: the speed the node held, and the chainage.

The recorded ``chainage`` (the node's estimate of the carbody centre, model-time stamps) says
where each sample was, linear between its samples except across a re-anchor, where the node
jumped to a fix and restarted its model (:func:`chainage_at`); without it (an older bag, or
rosbag2 without that topic) the chainage is dead-reckoned from origin 0 (the node's default),
which the summaries say. ``analyze``, ``fleet``, ``track-estimate`` and the resimulation all
read it here. :func:`held_speed` is the speed the node held at a stamp, as the model steps,
the speed figures and the fleet's sections take it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ride_vibration import topics as tp
from ride_vibration.bag import BagReader
from ride_vibration.track.chainage import FixPolicy


def held_speed(speed_ns: np.ndarray, speed_mps: np.ndarray, at_ns: np.ndarray,
               first_held_back: bool = False) -> np.ndarray:
    """
    Return the speed the node held at each stamp: the last one stamped at or before it, m/s.

    Before the first speed it is 0, as in the node (it does not step before a speed); with
    ``first_held_back`` it is the first speed, for a recording that began after the node did
    (the speed its first outputs ran on was not recorded). 0 throughout without any speed.
    """
    at_ns = np.asarray(at_ns)
    if np.size(speed_mps) == 0:
        return np.zeros(at_ns.shape)
    index = np.searchsorted(speed_ns, at_ns, 'right') - 1
    held = speed_mps[np.maximum(index, 0)]
    return held if first_held_back else np.where(index >= 0, held, 0.0)


def chainage_request(reader: BagReader) -> dict[str, tuple[str, ...]]:
    """Return what ``read_chainage`` reads (topic -> fields); empty where the bag lacks it."""
    names = {name: info.msgtype for name, info in reader.topics.items()}
    name = tp.find_topic(names, tp.CHAINAGE)
    if name is None or names[name] != tp.POINT_TYPE:
        return {}
    return {name: ('header.stamp', 'point.x')}


def read_chainage(reader: BagReader) -> tuple[np.ndarray, np.ndarray] | None:
    """Return the recorded chainage (header stamps ns, point.x m) by stamp, or None if absent."""
    request = chainage_request(reader)
    if not request:
        return None
    cols = reader.read_arrays_many(request)[next(iter(request))]
    stamps, x = cols['header.stamp'], cols['point.x']
    good = np.isfinite(x)
    stamps, x = stamps[good], x[good]
    if stamps.size == 0:
        return None
    order = np.argsort(stamps, kind='stable')
    stamps, x = stamps[order], x[order]
    keep = np.r_[True, np.diff(stamps) > 0]
    return stamps[keep], x[keep]


#: A recorded chainage step that departs from the dead-reckoned one by more than
#: REANCHOR_FRACTION of the distance run plus REANCHOR_MIN_M is a re-anchor: the node jumped
#: to a fix and restarted its model from rest. Its own corrections stay far inside this:
#: slewing moves at most ``slew_fraction`` of the distance run and the odometer scale stays
#: within ``scale_limits`` (track/chainage.py), twice that is the margin; a re-anchor moves
#: more than ``fix_slew_max`` (20 m by default). A node run with ``fix_slew_max`` under
#: REANCHOR_MIN_M, or a recording that lost its chainage for long, hides its smaller jumps.
REANCHOR_FRACTION = 2.0 * (FixPolicy().slew_fraction
                           + max(abs(1.0 - limit) for limit in FixPolicy().scale_limits))
REANCHOR_MIN_M = 1.0


@dataclasses.dataclass(frozen=True)
class StepChainage:
    """The carbody-centre chainage of each step (m) and the steps where the node re-anchored."""

    chainage_m: np.ndarray
    #: Indices of the first step after each re-anchor (the node's model restarted there).
    restarts: np.ndarray


def chainage_at(steps_ns: np.ndarray, dead_reckoned: np.ndarray,
                recorded: tuple[np.ndarray, np.ndarray]) -> StepChainage:
    """
    Return the chainage of each step from the recorded one, and where it was re-anchored.

    Linear between recorded samples, except across a re-anchor (a jump, see
    REANCHOR_FRACTION), which the node applies from the step after the last sample before it
    (the node publishes that sample when it re-anchors): from there to the next sample the
    chainage is dead-reckoned back from that next sample, and the model restarts there.
    Outside the recorded span, the dead-reckoned chainage (same steps) is shifted to join it:
    fixes and slews the node applied are reproduced, the ends continue at the held speed.
    Times are taken relative to the first step, so that float64 keeps them to the ns.
    """
    steps_ns = np.asarray(steps_ns, dtype=np.int64)
    if steps_ns.size == 0:
        return StepChainage(np.zeros(0), np.zeros(0, dtype=np.int64))
    t_ns, x = recorded
    origin = int(steps_ns[0])
    ts = (steps_ns - origin).astype(float)
    t = (np.asarray(t_ns, dtype=np.int64) - origin).astype(float)
    s = np.interp(ts, t, x)
    run_at_t = np.interp(t, ts, dead_reckoned)
    run = np.diff(run_at_t)
    jumps = np.flatnonzero(np.abs(np.diff(x) - run) > REANCHOR_FRACTION * np.abs(run)
                           + REANCHOR_MIN_M)
    restarts = []
    for i in jumps.tolist():
        lo, hi = np.searchsorted(ts, [t[i], t[i + 1]], 'right')
        if lo < hi:
            s[lo:hi] = x[i + 1] - (run_at_t[i + 1] - dead_reckoned[lo:hi])
            restarts.append(int(lo))
    before, after = ts < t[0], ts > t[-1]
    if before.any():
        s[before] = dead_reckoned[before] + (x[0] - run_at_t[0])
    if after.any():
        s[after] = dead_reckoned[after] + (x[-1] - run_at_t[-1])
    return StepChainage(s, np.array(restarts, dtype=np.int64))


def session_chainage(reader: BagReader, stamps_ns: np.ndarray, speed_ns: np.ndarray,
                     speed_mps: np.ndarray, described: dict) -> tuple[np.ndarray, str]:
    """Return the carbody-centre chainage at each output stamp (m) and where it came from."""
    stepped, source = session_step_chainage(reader, stamps_ns, speed_ns, speed_mps, described)
    return stepped.chainage_m, source


def session_step_chainage(reader: BagReader, stamps_ns: np.ndarray, speed_ns: np.ndarray,
                          speed_mps: np.ndarray, described: dict) -> tuple[StepChainage, str]:
    """
    Return the chainage at each stamp with the re-anchors in it, and where it came from.

    The recorded ``chainage`` if the bag has it (:func:`chainage_at`); else dead reckoning
    from the origin a simulated bag records, or from 0 m (the node's default), said in the
    source (no re-anchors then).
    """
    origin = float(described.get('chainage_origin_m', 0.0))
    held = np.interp(stamps_ns, speed_ns, speed_mps) if speed_ns.size else np.zeros(
        stamps_ns.size)
    dt = np.diff(stamps_ns, prepend=stamps_ns[:1]) / 1e9
    dead_reckoned = origin + np.cumsum(held * dt)
    recorded = read_chainage(reader)
    if recorded is not None:
        return chainage_at(stamps_ns, dead_reckoned, recorded), 'recorded chainage topic'
    none = np.zeros(0, dtype=np.int64)
    if 'chainage_origin_m' in described:
        return StepChainage(dead_reckoned, none), (
            f'not recorded: dead reckoning from the simulated origin {origin:g} m')
    return StepChainage(dead_reckoned, none), (
        'not recorded: dead reckoning from origin 0 m (the node\'s default)')
