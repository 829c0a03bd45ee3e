"""
Block and window sums of squares whose values do not depend on how the data was split.

Streaming must equal batch exactly, so every sum is formed in a fixed order: squares are
summed per block of ``n`` consecutive samples (one row-wise reduction over a complete
block), windows add their blocks' sums sequentially, and running totals add block sums in
time order. Memory is one block plus one window of block sums.
"""

from __future__ import annotations

import numpy as np


class BlockSums:
    """Sums of squares of consecutive blocks of ``n`` samples, and the running total."""

    def __init__(self, n: int) -> None:
        if n < 1:
            raise ValueError(f'block length must be >= 1, got {n}')
        self.n = n
        self.samples = 0
        self._partial = np.empty(0)
        self._completed_total = 0.0

    def push(self, x: np.ndarray) -> np.ndarray:
        """Add samples ``x``; return the sums of squares of the blocks they completed."""
        self.samples += len(x)
        pending = np.concatenate([self._partial, x * x])
        complete = len(pending) // self.n * self.n
        sums = pending[:complete].reshape(-1, self.n).sum(axis=1)
        self._partial = pending[complete:]
        if len(sums):
            self._completed_total = float(np.cumsum(np.concatenate([[self._completed_total],
                                                                    sums]))[-1])
        return sums

    def total(self) -> float:
        """Return the sum of squares of every sample pushed so far."""
        return self._completed_total + float(self._partial.sum())

    def mean_square(self) -> float:
        """Return the mean square of every sample pushed so far (nan before any)."""
        return self.total() / self.samples if self.samples else float('nan')


class WindowSums:
    """
    Sums of ``k`` consecutive block sums, one window every ``step`` blocks.

    Windows end after blocks k, k + step, k + 2·step, … (counted from the first block).
    """

    def __init__(self, k: int, step: int) -> None:
        if k < 1 or step < 1:
            raise ValueError(f'window and step must be >= 1 block, got {k}, {step}')
        self.k = k
        self.step = step
        self.blocks = 0
        self._tail = np.empty(0)

    def push(self, sums: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Add block sums; return (end block counts, window sums) of the windows completed."""
        history = np.concatenate([self._tail, sums])
        first = self.blocks - len(self._tail)
        before, self.blocks = self.blocks, self.blocks + len(sums)
        start = self.k if before < self.k else before + 1 + (self.k - before - 1) % self.step
        ends = np.arange(start, self.blocks + 1, self.step)
        windows = np.zeros(len(ends))
        for j in range(self.k):
            windows = windows + history[ends - self.k + j - first]
        self._tail = history[max(0, len(history) - self.k + 1):] if self.k > 1 else np.empty(0)
        return ends, windows
