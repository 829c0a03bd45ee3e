"""
The project's benchmarks, one module per group of ``ride-vibration bench``.

A benchmark, not a timed test: these machines are shared and noisy, so each figure comes with
the peer it should be compared against, measured in the same run. The layer sits above
``ros`` (the benches that start processes use rclpy) and below ``cli``, which parses the
options and prints the figures.
"""

from __future__ import annotations

import importlib
from typing import Mapping, Sequence

#: name -> 'module:function' returning a dict of figures.
BENCHES = {
    'model': 'ride_vibration.bench.model:bench_model',
    'comfort': 'ride_vibration.bench.comfort:bench_comfort',
    'damping': 'ride_vibration.bench.damping:bench_damping',
    'bag': 'ride_vibration.bench.bag:bench_bag',
    'node': 'ride_vibration.bench.node:bench_node_variants',
    'analysis': 'ride_vibration.bench.analyze:bench_analysis',
    'track': 'ride_vibration.bench.track:bench_track',
    'track_server': 'ride_vibration.bench.track_server:bench_track_server',
    'fleet': 'ride_vibration.bench.fleet:bench_fleet',
    'identify': 'ride_vibration.bench.identify:bench_identify',
    'track_estimate': 'ride_vibration.bench.track_estimate:bench_track_estimate',
}
#: Groups run only when named: they take many minutes of real time.
LONG_BENCHES = {
    'demo-900': 'ride_vibration.bench.demo:bench_demo_long',
    'stops': 'ride_vibration.bench.stops:bench_stops',
    'floods': 'ride_vibration.bench.floods:bench_floods',
    'train': 'ride_vibration.bench.train:bench_train',
}


def run_benches(names: Sequence[str],
                options: Mapping[str, Mapping[str, object]]) -> dict[str, object]:
    """Run the groups ``names`` in order (``options``: a group's keyword arguments)."""
    figures: dict[str, object] = {}
    for name in names:
        module, function = {**BENCHES, **LONG_BENCHES}[name].split(':')
        figures.update(getattr(importlib.import_module(module), function)(**options.get(
            name, {})))
    return figures
