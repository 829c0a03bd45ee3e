"""
Bench of the survey tools: track-psd on 100 km, loading 1000 km (time and resident memory).

Each figure beside its peer, measured in the same run:

- ``track_psd_100km_s``: read a 100-km survey CSV (0.25 m, 400 001 rows) and estimate, fit
  and detect its band, as ``track-psd`` does (target ≤ 1 s); peers ``loadtxt_100km_s`` (numpy
  reading the same file, no checks) and ``welch_100km_s`` (one scipy Welch over the samples);
- ``survey_load_1000km_s`` and ``survey_load_1000km_rss_mb``: a fresh interpreter reading a
  1000-km file (4 M rows, 80 MB) with :func:`read_survey` (targets ≤ 5 s, ≤ 200 MB of peak
  resident memory, VmHWM, the interpreter included); peers ``python_baseline_rss_mb``, the
  same interpreter's peak after its imports, and ``loadtxt_100km_s`` × 10.
"""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np
import scipy.signal

from ride_vibration.track.profile import synthesize_profile
from ride_vibration.track.spatial_psd import survey_fit
from ride_vibration.track.spectra import track_spectrum
from ride_vibration.track.survey import read_survey

SPACING = 0.25
TARGETS = {'track_psd_100km_s': 1.0, 'survey_load_1000km_s': 5.0,
           'survey_load_1000km_rss_mb': 200.0}
_LOAD = """
import json, sys, time
from ride_vibration.track.survey import read_survey


def hwm_mb():
    with open('/proc/self/status') as status:
        line = next(row for row in status if row.startswith('VmHWM:'))
    return int(line.split()[1]) / 1024


base = hwm_mb()
t = time.perf_counter()
survey = read_survey(sys.argv[1])
elapsed = time.perf_counter() - t
print(json.dumps({'s': elapsed, 'rss': hwm_mb(), 'base': base,
                  'n': int(survey.chainage_m.size)}))
"""


def write_survey(path: pathlib.Path, length_m: float, seed: int = 1) -> None:
    """Write an ORE-poor survey of ``length_m`` at 0.25 m as chainage_m,eta_mm (1 µm)."""
    x, z = synthesize_profile(track_spectrum('ore-poor'), length_m, SPACING, seed)
    with open(path, 'w') as f:
        f.write('# synthetic survey for the bench\nchainage_m,eta_mm\n')
        step = 1_000_000
        for i in range(0, x.size, step):
            block = np.column_stack((x[i:i + step], 1e3 * z[i:i + step]))
            np.savetxt(f, block, delimiter=',', fmt=('%.2f', '%.4f'))


def bench_track() -> dict:
    """Return the figures (see the module docstring)."""
    with tempfile.TemporaryDirectory(prefix='ride_vibration_track_bench_') as tmp:
        small, big = pathlib.Path(tmp) / '100km.csv', pathlib.Path(tmp) / '1000km.csv'
        write_survey(small, 100_000.0)
        t = time.perf_counter()
        fit = survey_fit(read_survey(small))
        psd_s = time.perf_counter() - t
        t = time.perf_counter()
        data = np.loadtxt(small, delimiter=',', comments='#', skiprows=2)
        loadtxt_s = time.perf_counter() - t
        t = time.perf_counter()
        scipy.signal.welch(data[:, 1], fs=1 / SPACING, nperseg=4096)
        welch_s = time.perf_counter() - t
        del data
        write_survey(big, 1_000_000.0, seed=2)
        run = subprocess.run([sys.executable, '-c', _LOAD, str(big)], capture_output=True,
                             text=True, check=True)
        load = json.loads(run.stdout.strip().splitlines()[-1])
    result = {'track_psd_100km_s': round(psd_s, 3), 'loadtxt_100km_s': round(loadtxt_s, 3),
              'welch_100km_s': round(welch_s, 3),
              'track_psd_100km_ore_A_vs_true': round(
                  fit.ore_A / track_spectrum('ore-poor').A, 3),
              'survey_load_1000km_s': round(load['s'], 2),
              'survey_load_1000km_rss_mb': round(load['rss'], 1),
              'python_baseline_rss_mb': round(load['base'], 1),
              'survey_load_1000km_samples': load['n']}
    result['track_meets_targets'] = all(result[k] <= v for k, v in TARGETS.items())
    return result


if __name__ == '__main__':
    print(json.dumps(bench_track()))
