"""
``bench --only demo-900``: the demo run for 900 s and analysed against eq 45.

Not part of the default bench run: it takes the real time it runs (900 s) plus start, stop
and analysis, so it is named explicitly. The demo's telemetry_sim synthesises 20-km
realisations of the ORE high-quality spectrum; at 200 km/h the train passes the end of the
first one after about 360 s, where a simulator that does not extend its track goes silent
(zero excitation for the remaining 540 s: band r.m.s. −3.98 dB, "very comfortable"). The
figures, from the demo's own ``analysis/summary.json``:

- ``demo_<point>_band_db``: band r.m.s. (0.5-20 Hz) of the recorded acceleration against
  eq 45 at the mean speed, dB; ``demo_<point>_third_octave_max_db``: the largest |dB| of the
  third-octave bands;
- ``demo_covered_fraction``: the share of output samples predicted with profile under every
  axle; ``demo_duration_s``: the analysed duration;
- ``demo_within_1db``: whether every point's band r.m.s. is within ±1 dB.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

from ride_vibration.errors import RideVibrationError
from ride_vibration.params import POINTS

DURATION_S = 900.0
TOLERANCE_DB = 1.0


def bench_demo_long(duration_s: float = DURATION_S) -> dict:
    """Run ``ride-vibration demo --duration`` and return its analysis against eq 45."""
    with tempfile.TemporaryDirectory(prefix='ride_vibration_demo_bench_') as out:
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', MPLBACKEND='Agg')
        env.setdefault('ROS_LOG_DIR', out)
        run = subprocess.run([sys.executable, '-m', 'ride_vibration', 'demo', '--duration',
                              f'{duration_s:g}', '--out', out], env=env, capture_output=True,
                             text=True, timeout=duration_s + 600.0)
        if run.returncode != 0:
            tail = (run.stderr or run.stdout).strip().splitlines()[-1:] or ['no output']
            raise RideVibrationError(f'demo --duration {duration_s:g} exited with '
                                     f'{run.returncode}: {tail[0]}')
        with open(os.path.join(out, 'analysis', 'summary.json'), encoding='utf-8') as f:
            summary = json.load(f)
    figures = {'demo_duration_s': summary['duration_s'],
               'demo_covered_fraction': summary['coverage']['covered_fraction']}
    for point in POINTS:
        p = summary['points'][point]
        figures[f'demo_{point}_band_db'] = p.get('band_rms_db')
        figures[f'demo_{point}_third_octave_max_db'] = p.get('third_octave_max_abs_db')
    figures['demo_within_1db'] = all(
        figures[f'demo_{point}_band_db'] is not None
        and abs(figures[f'demo_{point}_band_db']) <= TOLERANCE_DB for point in POINTS)
    return figures
