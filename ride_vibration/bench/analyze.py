"""
Bench of the offline session tools: simulate 10 minutes, analyse an hour at 1 kHz.

Wall-clock seconds in this process (imports and the comfort filter design already paid by
the first figure), with the CPU seconds beside them: the machines are shared, and CPU time is
what another load does not inflate.
"""

from __future__ import annotations

import math
import pathlib
import tempfile
import time

import numpy as np

from ride_vibration import topics as tp
from ride_vibration.analysis.report import analyze_bag
from ride_vibration.analysis.report_files import write_outputs
from ride_vibration.analysis.session import (START_NS, SessionOptions, SpeedProfile,
                                             generate_session, run_model, step_chainage,
                                             step_times)
from ride_vibration.analysis.session_bag import write_session
from ride_vibration.bag import BagWriter, encode_rows
from ride_vibration.bench.common import timed
from ride_vibration.live.pipeline import PipelineConfig
from ride_vibration.params import POINTS, load_params
from ride_vibration.track.profile import ProfileBuffer, synthesize_profile
from ride_vibration.track.spectra import track_spectrum
from ride_vibration.units import NS

SPEED = 200 / 3.6
HOUR_S = 3600.0


def write_hour_bag(path: pathlib.Path, duration_s: float = HOUR_S, rate: int = 1000,
                   compression: str | None = 'zstd') -> None:
    """Write a session of model output at ``rate`` Hz at three points, with its speed."""
    params = load_params()
    config = PipelineConfig(model_rate=rate, output_rate=rate)
    steps = step_times(START_NS, int(duration_s * rate), rate)
    speed_ns = START_NS + np.arange(int(duration_s * 50)) * (NS // 50)
    speed = np.full(speed_ns.size, SPEED)
    s = step_chainage(steps, speed_ns, speed, 0.0, rate)
    x, z = synthesize_profile(track_spectrum('ore-good'), float(s[-1]) + 100.0, 0.25, 1,
                              start_m=-30.0)
    buffer = ProfileBuffer()
    buffer.add(x, z)
    run = run_model(params, config, steps, s, buffer)
    with BagWriter(path, compression=compression) as bag:
        bag.add_topic(tp.SPEED, tp.TWIST_TYPE, tp.INPUT_QOS)
        for point in POINTS:
            bag.add_topic(tp.ACCEL[point], tp.ACCEL_TYPE, tp.ACCEL_QOS)
        bag.write_rows(tp.SPEED, speed_ns, encode_rows(tp.TWIST_TYPE, speed_ns,
                                                       {'twist.linear.x': speed},
                                                       tp.SPEED_FRAME))
        for start in range(0, run.stamps_ns.size, 60 * rate):     # a minute at a time
            part = slice(start, start + 60 * rate)
            for i, point in enumerate(POINTS):
                bag.write_rows(tp.ACCEL[point], run.stamps_ns[part], encode_rows(
                    tp.ACCEL_TYPE, run.stamps_ns[part], {'accel.linear.z': run.accel[part, i]},
                    tp.FRAMES[point]))


def bench_analysis() -> dict:
    """Return simulate_10min_s, analyze_hour_s and bench_bag_write_s (wall, with CPU)."""
    params = load_params()
    figures: dict[str, object] = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = pathlib.Path(tmp)
        generate_session(params, SessionOptions(duration_s=5.0,
                                                speed=SpeedProfile.constant(SPEED)))  # warm
        options = SessionOptions(duration_s=600.0, speed=SpeedProfile.constant(SPEED))
        wall, cpu = timed(lambda: write_session(generate_session(params, options),
                                                root / 'ten_minutes'))
        figures['simulate_10min_s'] = wall
        figures['simulate_10min_cpu_s'] = cpu
        wall, cpu = timed(lambda: write_hour_bag(root / 'hour'))
        figures['bench_bag_write_s'] = wall
        figures['bench_bag_mb'] = sum(f.stat().st_size for f in (root / 'hour').iterdir()) / 1e6
        stages: dict[str, float] = {}
        start = time.perf_counter()

        def note(fraction: float, stage: str) -> None:
            stages.setdefault(stage, time.perf_counter() - start)

        wall, cpu = timed(lambda: write_outputs(analyze_bag(str(root / 'hour'), progress=note),
                                                root / 'hour_analysis'))
        figures['analyze_hour_s'] = wall
        figures['analyze_hour_cpu_s'] = cpu
        figures['analyze_hour_read_s'] = stages.get('PSD', math.nan)
    figures['analysis_note'] = ('analyze_hour: 3 x 3.6 M AccelStamped (1 kHz, one hour, zstd) '
                                'read, Welch, comfort, CSV, plots (analyze_hour_read_s of it '
                                'in the bag reader); simulate_10min: 200 km/h, model 1 kHz, '
                                'output 200 Hz, bag written; targets 5 s and 10 s')
    return figures
