"""
The track profile a bag recorded, in both forms the node accepts.

``track/vertical_irregularity`` samples and ``track/vertical_profile`` clouds. Read by a
survey from a bag (``track.survey``) and by the offline tools that resimulate, identify or
estimate from a recording (``analysis``).
"""

from __future__ import annotations

import numpy as np

from ride_vibration import topics as tp
from ride_vibration.bag import BagReader, bag_topics
from ride_vibration.errors import RideVibrationError


def read_profile(reader: BagReader) -> tuple[np.ndarray, np.ndarray]:
    """Return every recorded profile sample (chainage, η) in log-time order, both forms."""
    names = bag_topics(reader)
    xs, zs, times = [], [], []
    point = tp.find_topic(names, tp.PROFILE_SAMPLES)
    if point is not None and names[point] == tp.POINT_TYPE:
        cols = reader.read_arrays(point, ['point.x', 'point.z'])
        xs.append(cols['point.x'])
        zs.append(cols['point.z'])
        times.append(cols['timestamp'])
    cloud = tp.find_topic(names, tp.PROFILE_SEGMENTS)
    if cloud is not None and names[cloud] == tp.CLOUD_TYPE:
        for _, t, msg in reader.messages([cloud]):
            x, z = tp.profile_from_cloud(msg)
            xs.append(x)
            zs.append(z)
            times.append(np.full(x.size, t, np.int64))
    if not xs or not sum(x.size for x in xs):
        raise RideVibrationError(f'{reader.path}: --resimulate needs the track profile: no '
                                 f'samples on {tp.PROFILE_SEGMENTS} or {tp.PROFILE_SAMPLES}')
    order = np.argsort(np.concatenate(times), kind='stable')
    return np.concatenate(xs)[order], np.concatenate(zs)[order]
