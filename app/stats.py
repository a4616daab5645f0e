"""Statistics for comparing configurations over their runs, independent or paired by seed.

Per-run metrics reduce an episode-return curve to one number; aggregates summarise those
numbers over a configuration's runs (mean, interquartile mean, Student t interval, and the
percentile bootstrap whose undercoverage at small n tests/test_interval_coverage.py shows);
the probability of improvement; Holm's adjustment over a family of tests. The tests against a
baseline and their intervals are app.inference's. The aggregate choices follow rliable
(Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice"). Functions taking
``values`` work along the last axis.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

# scipy is imported where a test needs it: scipy.stats alone takes about a second to import,
# and every process that records a run imports this module (for ROLLING_WINDOW).

DEFAULT_RESAMPLES = 10_000
CONFIDENCE = 0.95
ROLLING_WINDOW = 10  # episodes in a curve's rolling mean, as the report's Figure 1 smooths them


# -- per-run metrics ---------------------------------------------------------------------------
def rolling_mean(x, window: int = ROLLING_WINDOW) -> np.ndarray:
    """Trailing rolling mean along the last axis: ``out[i] = mean(x[max(0, i-window+1) : i+1])``.

    The first ``window - 1`` points average the points that exist so far (1, 2, ...,
    ``window - 1`` of them), so the output is as long as the input.
    """
    x = np.asarray(x, dtype=float)
    if window < 1:
        raise ValueError("window must be at least 1")
    n = x.shape[-1]
    cumsum = np.concatenate([np.zeros(x.shape[:-1] + (1,)), np.cumsum(x, axis=-1)], axis=-1)
    end = np.arange(1, n + 1)
    start = np.maximum(0, end - window)
    return (cumsum[..., end] - cumsum[..., start]) / (end - start)


def final_return(curve, last: int = 10) -> np.ndarray | float:
    """Mean of the last ``last`` episode returns of the curve (of each curve, for a 2-D array)."""
    curve = np.asarray(curve, dtype=float)
    if curve.shape[-1] < last:
        raise ValueError(f"the final return needs {last} episodes, the curve has {curve.shape[-1]}")
    return curve[..., -last:].mean(axis=-1)


def auc_return(curve) -> np.ndarray | float:
    """Area under the return curve normalised per episode: the mean of all episode returns."""
    curve = np.asarray(curve, dtype=float)
    if curve.shape[-1] == 0:
        raise ValueError("the area under an empty curve is undefined")
    return curve.mean(axis=-1)


# -- aggregates over runs ------------------------------------------------------------------------
def mean(values) -> np.ndarray | float:
    return np.asarray(values, dtype=float).mean(axis=-1)


def iqm(values) -> np.ndarray | float:
    """Interquartile mean: drop the floor(n/4) smallest and the floor(n/4) largest of the n
    values and average the rest.

    This is ``scipy.stats.trim_mean(values, 0.25)``, which rliable uses: whole values are
    trimmed, never fractions of one. So for n = 3 nothing is dropped (IQM = mean), for
    n = 4..7 one value from each end, for n = 8 two ([1..8] -> mean of 3, 4, 5, 6 = 4.5).
    """
    values = np.sort(np.asarray(values, dtype=float), axis=-1)
    n = values.shape[-1]
    cut = n // 4
    return values[..., cut:n - cut].mean(axis=-1)


def bootstrap_ci(
    values,
    statistic: Callable = mean,
    *,
    resamples: int = DEFAULT_RESAMPLES,
    seed: int = 0,
    confidence: float = CONFIDENCE,
) -> tuple[float, float]:
    """Percentile-bootstrap interval of ``statistic`` over the runs' values.

    ``resamples`` times, draw n values with replacement (indices from
    ``numpy.random.default_rng(seed).integers(0, n, (resamples, n))``) and apply
    ``statistic``; the interval is the (1-confidence)/2 and (1+confidence)/2 percentiles of
    those statistics (numpy's default linear interpolation). A fresh generator per call,
    so a configuration's interval does not depend on what else is compared. With fewer than
    two values there is no spread to resample: (nan, nan).
    """
    values = np.asarray(values, dtype=float)
    n = values.shape[-1]
    if n < 2:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    resampled = statistic(values[rng.integers(0, n, size=(resamples, n))])
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(resampled, [tail, 100 - tail])
    return float(low), float(high)


def t_interval(values, confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and Student-t interval mean -+ t_{(1+confidence)/2, n-1} s / sqrt(n) along the last
    axis (s with ddof=1): the plot's band. Bounds are nan with fewer than two values."""
    from scipy.special import stdtrit

    values = np.asarray(values, dtype=float)
    n = values.shape[-1]
    centre = values.mean(axis=-1)
    if n < 2:
        nan = np.full_like(centre, np.nan)
        return centre, nan, nan
    half = stdtrit(n - 1, (1 + confidence) / 2) * values.std(axis=-1, ddof=1) / math.sqrt(n)
    return centre, centre - half, centre + half


# -- against a baseline --------------------------------------------------------------------------
def _pair_scores(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """scores[i, j] = 1 if x_i > y_j, 0.5 if equal, 0 if less."""
    return (x[:, None] > y[None, :]) + 0.5 * (x[:, None] == y[None, :])


def probability_of_improvement(x, y) -> float:
    """P(X > Y) + 0.5 P(X = Y) for X a run of ``x`` and Y a run of ``y``, over all n*m pairs.

    Equal to the Mann-Whitney U statistic of ``x`` divided by n*m: 0.5 means neither tends
    to beat the other, 1 that every run of ``x`` beats every run of ``y``.
    """
    return float(_pair_scores(np.asarray(x, float), np.asarray(y, float)).mean())


# -- paired runs: a configuration's seeds set against the same seeds of the baseline --------------
def paired_improvement(x, y) -> np.ndarray:
    """Per pair, 1 if x_i > y_i, 0.5 if equal, 0 if less: their mean is P(improvement) over the pairs."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    return (x > y) + 0.5 * (x == y)


# -- many configurations against one baseline ------------------------------------------------------
def holm(p_values) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values, in the order given; nan stays nan and is not counted.

    With the m defined p-values sorted ascending, p_(1) <= ... <= p_(m), the adjusted value of
    the k-th is max over j <= k of min(1, (m - j + 1) p_(j)): the step-down multipliers made
    monotone, so a hypothesis is never adjusted below one with a smaller raw p. Rejecting
    where the adjusted p <= alpha controls the family-wise error rate at alpha.
    """
    p = np.asarray(p_values, dtype=float)
    out = np.full(p.shape, math.nan)
    defined = np.flatnonzero(~np.isnan(p))
    m = len(defined)
    if m == 0:
        return out
    order = defined[np.argsort(p[defined], kind="stable")]
    stepped = np.minimum(1.0, (m - np.arange(m)) * p[order])
    out[order] = np.maximum.accumulate(stepped)
    return out
