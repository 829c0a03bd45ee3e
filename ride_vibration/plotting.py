"""Small PNG plotting helpers (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from ride_vibration.output_file import atomic_output


def figure(**kwargs):
    """Return a new matplotlib figure drawn with the Agg backend."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure
    return Figure(**kwargs)


def save_figure(fig, path: str, dpi: int) -> None:
    """Write ``fig`` as a PNG to ``path``, atomically (:mod:`ride_vibration.output_file`)."""
    with atomic_output(path, '--plot') as tmp:
        fig.savefig(tmp, dpi=dpi)


def plot_curves(path: str, x: np.ndarray, curves: Mapping[str, np.ndarray], xlabel: str,
                ylabel: str, title: str, logy: bool = False) -> None:
    """Write one axes with a labelled line per curve to ``path`` (PNG)."""
    fig = figure(figsize=(8, 4.8), layout='constrained')
    ax = fig.add_subplot()
    for label, y in curves.items():
        ax.plot(x, y, label=label)
    if logy:
        ax.set_yscale('log')
    ax.set(xlabel=xlabel, ylabel=ylabel, title=title)
    ax.grid(True, which='both', alpha=0.3)
    ax.legend()
    save_figure(fig, path, dpi=110)
