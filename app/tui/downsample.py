"""Reduce a series to about one point per terminal column before plotting.

textual-plotext rebuilds the whole plot on every redraw, so a long run drawn point by point
would get slower with every episode. ``envelope`` keeps each column's minimum and maximum
(spikes stay visible), ``means`` each column's mean (for series that are smooth already).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def _edges(n: int, buckets: int) -> np.ndarray:
    return np.linspace(0, n, buckets + 1).astype(np.int64)[:-1]


def envelope(xs: Sequence[float], ys: Sequence[float], buckets: int) -> tuple[list[float], list[float]]:
    """At most ``2 * buckets`` points: per bucket its min and its max, at the bucket's middle x."""
    n = len(xs)
    buckets = max(1, int(buckets))
    if n <= 2 * buckets:
        return list(xs), list(ys)
    x, y = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    starts = _edges(n, buckets)
    lo, hi = np.minimum.reduceat(y, starts), np.maximum.reduceat(y, starts)
    ends = np.append(starts[1:], n) - 1
    mid = (x[starts] + x[ends]) / 2
    out_x = np.repeat(mid, 2)
    out_y = np.column_stack([lo, hi]).ravel()
    return out_x.tolist(), out_y.tolist()


def means(xs: Sequence[float], ys: Sequence[float], buckets: int) -> tuple[list[float], list[float]]:
    """At most ``buckets`` points: per bucket the mean of x and of y."""
    n = len(xs)
    buckets = max(1, int(buckets))
    if n <= buckets:
        return list(xs), list(ys)
    x, y = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    starts = _edges(n, buckets)
    counts = np.diff(np.append(starts, n))
    return (np.add.reduceat(x, starts) / counts).tolist(), (np.add.reduceat(y, starts) / counts).tolist()
