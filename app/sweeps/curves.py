"""A configuration's return curve over its seeds, as the report's Figure 1 draws it: the mean
over trials of each trial's rolling mean (``stats.ROLLING_WINDOW`` episodes), with a 95%
Student-t band.

While a sweep runs its trials have different lengths, so each episode is averaged over the
trials that have reached it; ``seeds`` says how many that is.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from app import stats


@dataclass(frozen=True, eq=False)
class SeedBand:
    """Per episode 1..n: the mean, the interval's bounds (nan where fewer than two trials
    reached the episode) and the number of trials averaged."""

    episode: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    seeds: np.ndarray

    def __len__(self) -> int:
        return len(self.episode)


def seed_band(curves: Sequence[Sequence[float]], window: int = stats.ROLLING_WINDOW) -> SeedBand:
    """The band of the trials' episode-return curves (empty curves are trials not started)."""
    ordered = sorted((np.asarray(c, dtype=float) for c in curves if len(c)), key=len, reverse=True)
    n = len(ordered[0]) if ordered else 0
    mean, low, high = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    seeds = np.zeros(n, dtype=int)
    smooth = [stats.rolling_mean(c, window) for c in ordered]
    start = 0
    # The k longest trials reach episodes start..len(k-th longest): one t_interval per stretch.
    for k in range(len(ordered), 0, -1):
        end = len(ordered[k - 1])
        if end > start:
            block = np.stack([s[start:end] for s in smooth[:k]], axis=-1)  # episodes x trials
            mean[start:end], low[start:end], high[start:end] = stats.t_interval(block)
            seeds[start:end] = k
            start = end
    return SeedBand(np.arange(1, n + 1), mean, low, high, seeds)
