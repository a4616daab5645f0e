"""Inference for comparing a configuration with a baseline: one primary test per comparison,
and an interval from that same test's model.

Each test here returns its estimate with the interval that inverts the test, so that at
``confidence`` c the interval excludes 0 exactly when the test's two-sided p < 1 - c (up to
floating point at the boundary): the paired t interval with the paired t-test, the
Hodges-Lehmann interval with the Wilcoxon signed-rank test, Welch's interval with Welch's
test. Beside them: equivalence within a margin (TOST, the same test's two one-sided p values),
power (the minimum detectable effect of a design) and planning (the pairs a paired t-test
needs), Clopper-Pearson intervals for rates, and a BCa bootstrap for robust aggregates such as
the IQM, given only from ``min_n`` values on (at small n a bootstrap interval is not honest).

Where a quantity is undefined (too few values, no spread) it is nan; where a test can never
reject at the level asked (the signed-rank test with 5 pairs or fewer at 95%), its interval is
(-inf, +inf). Only numpy and scipy are used; scipy is imported where a function needs it, as
in app/stats.py (scipy.stats alone takes about a second to import), and as
``from scipy import special``: ``from scipy.special import f`` costs some 40 us a call, most
of a test's time where the coverage tests call one per simulated study.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable, NamedTuple

import numpy as np

PRIMARY_TESTS = ("paired-t", "wilcoxon")  # paired designs; an unpaired design always uses "welch"
TESTS = PRIMARY_TESTS + ("welch",)
ALPHA = 0.05
POWER = 0.80
CONFIDENCE = 0.95
# Up to this many nonzero differences without ties, the signed-rank test uses its exact null
# distribution (as scipy.stats.wilcoxon's method="auto" does); beyond it the normal approximation.
WILCOXON_EXACT_MAX_N = 50

INTERVAL_PAIRED_T = "paired t"
INTERVAL_HL_EXACT = "Hodges-Lehmann exact"
INTERVAL_HL_NORMAL = "Hodges-Lehmann normal approx."
INTERVAL_WELCH = "Welch t"

nan = math.nan


@dataclass(frozen=True)
class TestResult:
    """One primary test of a comparison, its estimate, and the interval from the same model.

    test: "paired-t" | "wilcoxon" | "welch".
    n: pairs (paired designs, all of them, zero differences included) or n + m runs (welch).
    estimate: paired-t: mean of d; wilcoxon: the Hodges-Lehmann pseudo-median of d (of its
        nonzero values, which are the ones the test ranks); welch: mean(x) - mean(y).
    low, high: the interval of ``estimate`` at the confidence asked, from the same test's model;
        (-inf, +inf) where the test can never reject at that level, nan where undefined.
    interval: the method's name: "paired t", "Hodges-Lehmann exact",
        "Hodges-Lehmann normal approx.", "Welch t".
    p: two-sided p of H0: estimand = 0.
    statistic: t, or for wilcoxon W = min(W+, W-) as scipy.stats.wilcoxon reports it.
    df: degrees of freedom (t tests); nan for wilcoxon.
    sd: sd of d (paired designs, ddof=1); nan for welch (see ``se``).
    se: standard error of the estimate (t tests); nan for wilcoxon.
    """

    __test__ = False  # not a pytest test class, though its name starts with "Test"

    test: str
    n: int
    estimate: float
    low: float
    high: float
    interval: str
    p: float
    statistic: float
    df: float
    sd: float
    se: float


def _check_confidence(confidence: float) -> None:
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must lie strictly between 0 and 1, not {confidence!r}")


def _check_level(alpha: float, power: float | None = None) -> None:
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must lie strictly between 0 and 1, not {alpha!r}")
    if power is not None and not alpha < power < 1:
        raise ValueError(f"power must lie strictly between alpha ({alpha}) and 1, not {power!r}")


def _vector(values, name: str = "values") -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if values.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, not of shape {values.shape}")
    return values


# -- the paired t-test -------------------------------------------------------------------------
def paired_t(d, confidence: float = CONFIDENCE) -> TestResult:
    """Student's one-sample t-test of the paired differences d = x - y against 0, and its interval.

    With n differences, mean m, sd s (ddof=1), se = s / sqrt(n) and df = n - 1:
    t = m / se, p = 2 P(T_df > |t|), interval m -+ t_{(1+c)/2, df} se. 0 lies outside the
    interval exactly when |t| > t_{(1+c)/2, df}, i.e. when p < 1 - c. As
    ``scipy.stats.ttest_1samp(d, 0)`` and its ``confidence_interval(c)``. The estimate alone
    with one difference; everything else nan with fewer than two differences, with no spread
    (s = 0), or with a non-finite difference.
    """
    from scipy import special

    _check_confidence(confidence)
    d = _vector(d, "d")
    n = len(d)
    estimate = float(d.mean()) if n else nan
    if n < 2 or not np.isfinite(d).all():
        return TestResult("paired-t", n, estimate, nan, nan, INTERVAL_PAIRED_T, nan, nan, nan, nan, nan)
    df = n - 1
    sd = float(d.std(ddof=1))
    se = sd / math.sqrt(n)
    if se == 0:
        return TestResult("paired-t", n, estimate, nan, nan, INTERVAL_PAIRED_T, nan, nan, float(df), sd, se)
    t = estimate / se
    p = float(2 * special.stdtr(df, -abs(t)))
    half = float(special.stdtrit(df, (1 + confidence) / 2)) * se
    return TestResult("paired-t", n, estimate, estimate - half, estimate + half, INTERVAL_PAIRED_T,
                      p, float(t), float(df), sd, se)


# -- the Wilcoxon signed-rank test and the Hodges-Lehmann interval ------------------------------
@lru_cache(maxsize=None)
def signed_rank_null_cdf(n: int) -> np.ndarray:
    """P(W+ <= w) for w = 0 .. n(n+1)/2, W+ the signed-rank statistic of n untied nonzero values
    under H0 (each sign + or - with probability 1/2, independently).

    W+ is the rank sum of a uniformly random subset of {1..n}, so 2^n P(W+ = w) is the number
    of subsets of {1..n} summing to w: counted by the dynamic program
    c_r(w) = c_{r-1}(w) + c_{r-1}(w - r) over r = 1..n. The counts are exact integers (n <= 62),
    and for n <= 50 so is every cumulative count in float64, so the cdf is exact up to one rounding.
    Read-only (it is cached).
    """
    if not 0 <= n <= 62:
        raise ValueError(f"the exact null distribution is counted for 0 <= n <= 62, not {n}")
    total = n * (n + 1) // 2
    counts = np.zeros(total + 1, dtype=np.int64)
    counts[0] = 1
    for r in range(1, n + 1):
        counts[r:] = counts[r:] + counts[:-r]  # right side evaluated first: c_{r-1} on both terms
    cdf = np.cumsum(counts) / float(2**n)
    cdf.setflags(write=False)
    return cdf


class _SignedRank(NamedTuple):
    nonzero: np.ndarray  # the differences the test ranks (zeros dropped: zero_method="wilcox")
    w_plus: float  # the rank sum of the positive ones (midranks for ties)
    total: int  # N = n'(n'+1)/2, n' = len(nonzero): W+ + W- = N
    exact: bool  # the exact null distribution (no ties, n' <= WILCOXON_EXACT_MAX_N)
    sigma: float  # the null sd of W+, tie-corrected (the normal approximation's)


def _signed_rank(d: np.ndarray) -> _SignedRank:
    """The signed-rank statistic of d as ``scipy.stats.wilcoxon(d, zero_method="wilcox")``
    computes it: zeros dropped, |d| ranked with midranks for ties (as scipy.stats.rankdata's
    "average", by hand: it is called per study in the coverage tests, and rankdata's overhead is
    most of a call)."""
    nonzero = d[d != 0]
    m = len(nonzero)
    magnitude = np.abs(nonzero)
    order = np.argsort(magnitude, kind="stable")
    ordered = magnitude[order]
    ties = bool((ordered[1:] == ordered[:-1]).any())
    if ties:
        _, group, tied = np.unique(magnitude, return_inverse=True, return_counts=True)
        ranks = (np.cumsum(tied) - (tied - 1) / 2)[group]  # t tied values ending at rank e: e - (t-1)/2
    else:
        tied = np.ones(m)
        ranks = np.empty(m)
        ranks[order] = np.arange(1, m + 1)
    w_plus = float(ranks[nonzero > 0].sum())
    variance = (m * (m + 1) * (2 * m + 1) - float((tied**3 - tied).sum()) / 2) / 24
    return _SignedRank(nonzero, w_plus, m * (m + 1) // 2, not ties and m <= WILCOXON_EXACT_MAX_N,
                       math.sqrt(variance))


def _signed_rank_p(s: _SignedRank, alternative: str = "two-sided") -> float:
    """p of the signed-rank test: with the exact distribution, as scipy.stats.wilcoxon's
    method="exact" (W+ is an integer there); else its method="asymptotic" with correction=False:
    z = (W+ - N/2) / sigma, normal tails."""
    from scipy import special

    if s.exact:
        cdf = signed_rank_null_cdf(len(s.nonzero))
        w = int(round(s.w_plus))
        lower, upper = cdf[w], cdf[s.total - w]  # P(W+ <= w), P(W+ >= w) by symmetry
        p = {"less": lower, "greater": upper, "two-sided": min(1.0, 2 * min(lower, upper))}[alternative]
        return float(p)
    z = (s.w_plus - s.total / 2) / s.sigma
    p = {"less": special.ndtr(z), "greater": special.ndtr(-z), "two-sided": 2 * special.ndtr(-abs(z))}[alternative]
    return float(p)


@lru_cache(maxsize=256)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.triu_indices(n)


def walsh_averages(d) -> np.ndarray:
    """The n(n+1)/2 Walsh averages (d_i + d_j) / 2, i <= j, sorted."""
    d = _vector(d, "d")
    i, j = _pairs(len(d))
    return np.sort((d[i] + d[j]) / 2)


def wilcoxon_signed_rank(d, confidence: float = CONFIDENCE) -> TestResult:
    """The Wilcoxon signed-rank test of the paired differences d against 0, with the
    Hodges-Lehmann estimate and interval that invert it.

    Zero differences are dropped (Wilcoxon's zero_method="wilcox"), from the test and from the
    estimate alike; n' nonzero values remain. The estimate is the median of their
    N = n'(n'+1)/2 Walsh averages (d_i + d_j)/2, i <= j, and the interval is
    [A_(k), A_(N+1-k)] of the sorted Walsh averages A. Since W+ (the positive ranks' sum) equals
    the number of positive Walsh averages, the interval excludes 0 exactly when W+ <= k - 1 or
    W+ >= N + 1 - k, and k is chosen so that this is exactly when the test's p < 1 - c:

    - exact ("Hodges-Lehmann exact"; n' <= 50 and no tied |d|): k is the number of w with
      2 P(W+ <= w) < 1 - c under the exact null distribution (:func:`signed_rank_null_cdf`),
      and p = min(1, 2 P(W+ <= min(W+, W-))), as ``scipy.stats.wilcoxon(d, method="exact")``;
    - otherwise ("Hodges-Lehmann normal approx."): k = ceil(N/2 - z_{(1+c)/2} sigma) with the
      tie-corrected null sd sigma = sqrt((n'(n'+1)(2n'+1) - sum(t^3 - t)/2) / 24), and
      p = 2 Phi(-|W+ - N/2| / sigma), as ``scipy.stats.wilcoxon(d, method="asymptotic",
      correction=False)``.

    The p values are computed here from the same distribution as k (and checked against scipy's
    in the tests), so the agreement does not rest on two codes summing alike. Where k < 1 the
    test cannot reject at that level whatever the data, and the interval is (-inf, +inf): with
    n' <= 5 at 95% (the smallest attainable p is 2/2^n' = 0.0625 at n' = 5).

    The one corner where interval and p can disagree: two differences of opposite sign and
    equal size (d_i = -d_j, i != j), where a Walsh average is exactly 0 and counts half in W+
    but not in the order statistics. Ties of |d| otherwise (equal values, same sign) keep the
    agreement, as do zeros. Continuous-valued returns meet neither.

    Nan with fewer than two differences, a non-finite one, or all differences zero (estimate
    0 there); sd is of all of d (ddof=1), statistic is min(W+, W-) as scipy reports it.
    """
    from scipy import special

    _check_confidence(confidence)
    d = _vector(d, "d")
    n = len(d)
    if n < 2 or not np.isfinite(d).all():
        estimate = float(d[0]) if n == 1 else nan
        return TestResult("wilcoxon", n, estimate, nan, nan, INTERVAL_HL_EXACT, nan, nan, nan, nan, nan)
    sd = float(d.std(ddof=1))
    s = _signed_rank(d)
    if len(s.nonzero) == 0:
        return TestResult("wilcoxon", n, 0.0, nan, nan, INTERVAL_HL_EXACT, nan, nan, nan, sd, nan)
    walsh = walsh_averages(s.nonzero)
    estimate = float((walsh[(s.total - 1) // 2] + walsh[s.total // 2]) / 2)  # the median of the sorted
    alpha = 1 - confidence
    if s.exact:
        cdf = signed_rank_null_cdf(len(s.nonzero))
        k = int(np.count_nonzero(2 * cdf < alpha))
        interval = INTERVAL_HL_EXACT
    else:
        k = math.ceil(s.total / 2 - float(special.ndtri((1 + confidence) / 2)) * s.sigma)
        interval = INTERVAL_HL_NORMAL
    if k < 1:
        low, high = -math.inf, math.inf
    else:
        low, high = float(walsh[k - 1]), float(walsh[s.total - k])
    statistic = min(s.w_plus, s.total - s.w_plus)
    return TestResult("wilcoxon", n, estimate, low, high, interval, _signed_rank_p(s), float(statistic),
                      nan, sd, nan)


# -- Welch's test ---------------------------------------------------------------------------------
class _Welch(NamedTuple):
    estimate: float
    se: float
    df: float


def _welch_parts(x: np.ndarray, y: np.ndarray) -> _Welch:
    n, m = len(x), len(y)
    vx, vy = x.var(ddof=1) / n, y.var(ddof=1) / m
    se2 = vx + vy
    df = se2**2 / (vx**2 / (n - 1) + vy**2 / (m - 1)) if se2 > 0 else nan
    return _Welch(float(x.mean() - y.mean()), math.sqrt(se2), float(df))


def welch(x, y, confidence: float = CONFIDENCE) -> TestResult:
    """Welch's two-sample t-test of mean(x) - mean(y) = 0 (unequal variances), and its interval.

    se = sqrt(s_x^2/n + s_y^2/m) (ddof=1), the Welch-Satterthwaite
    df = se^4 / ((s_x^2/n)^2/(n-1) + (s_y^2/m)^2/(m-1)), t = (mean x - mean y) / se,
    p = 2 P(T_df > |t|), interval (mean x - mean y) -+ t_{(1+c)/2, df} se: it excludes 0 exactly
    when p < 1 - c. As ``scipy.stats.ttest_ind(x, y, equal_var=False)`` and its
    ``confidence_interval(c)``. n is n + m; sd is nan (``se`` is the difference's). Nan (but
    the estimate) when either side has fewer than two runs or both have no spread.
    """
    from scipy import special

    _check_confidence(confidence)
    x, y = _vector(x, "x"), _vector(y, "y")
    n, m = len(x), len(y)
    estimate = float(x.mean() - y.mean()) if n and m else nan
    if n < 2 or m < 2 or not (np.isfinite(x).all() and np.isfinite(y).all()):
        return TestResult("welch", n + m, estimate, nan, nan, INTERVAL_WELCH, nan, nan, nan, nan, nan)
    w = _welch_parts(x, y)
    if w.se == 0:
        return TestResult("welch", n + m, estimate, nan, nan, INTERVAL_WELCH, nan, nan, nan, nan, 0.0)
    t = w.estimate / w.se
    p = float(2 * special.stdtr(w.df, -abs(t)))
    half = float(special.stdtrit(w.df, (1 + confidence) / 2)) * w.se
    return TestResult("welch", n + m, w.estimate, w.estimate - half, w.estimate + half, INTERVAL_WELCH,
                      p, float(t), w.df, nan, w.se)


# -- by name ----------------------------------------------------------------------------------------
def _paired_differences(test: str, x, y) -> np.ndarray:
    x, y = _vector(x, "x"), _vector(y, "y")
    if len(x) != len(y):
        raise ValueError(f"a paired test ({test}) needs as many runs on each side, not {len(x)} and {len(y)}")
    return x - y


def _check_test(test: str) -> None:
    if test not in TESTS:
        raise ValueError(f"unknown test {test!r}: one of {', '.join(TESTS)}")


def primary(test: str, x, y, confidence: float = CONFIDENCE) -> TestResult:
    """The primary test by name: "paired-t" or "wilcoxon" on the differences d = x - y of runs
    paired by position (same length), "welch" on the independent samples x and y."""
    _check_test(test)
    if test == "welch":
        return welch(x, y, confidence)
    d = _paired_differences(test, x, y)
    return paired_t(d, confidence) if test == "paired-t" else wilcoxon_signed_rank(d, confidence)


def tost(test: str, x, y, margin: float) -> float:
    """Equivalence p of |estimand| < margin (two one-sided tests, TOST): the larger of the two
    one-sided p values of the same test against -margin and +margin. Rejecting (p < alpha)
    means "equivalent within -+margin" at level alpha.

    - paired-t on d = x - y: t_1 = (mean d + margin)/se against T_df's upper tail, t_2 =
      (mean d - margin)/se against its lower tail (as
      ``statsmodels.stats.weightstats.ttost_paired(x, y, -margin, margin)``);
    - wilcoxon: the one-sided signed-rank test of d + margin ("greater") and of d - margin
      ("less"), each as :func:`wilcoxon_signed_rank` computes its p (exact or normal);
    - welch: one-sided Welch tests of mean x - mean y against -margin ("greater") and +margin
      ("less") with the Welch-Satterthwaite df.

    margin must be > 0. Nan where the test is undefined (fewer than two values per side, no
    spread for the t tests, all shifted differences zero for wilcoxon).
    """
    from scipy import special

    _check_test(test)
    if not margin > 0:
        raise ValueError(f"the equivalence margin must be positive, not {margin!r}")
    if test == "welch":
        x, y = _vector(x, "x"), _vector(y, "y")
        if len(x) < 2 or len(y) < 2 or not (np.isfinite(x).all() and np.isfinite(y).all()):
            return nan
        w = _welch_parts(x, y)
        if w.se == 0:
            return nan
        return float(max(special.stdtr(w.df, -(w.estimate + margin) / w.se), special.stdtr(w.df, (w.estimate - margin) / w.se)))
    d = _paired_differences(test, x, y)
    if len(d) < 2 or not np.isfinite(d).all():
        return nan
    if test == "paired-t":
        se = d.std(ddof=1) / math.sqrt(len(d))
        if se == 0:
            return nan
        df, mean = len(d) - 1, d.mean()
        return float(max(special.stdtr(df, -(mean + margin) / se), special.stdtr(df, (mean - margin) / se)))
    above, below = _signed_rank(d + margin), _signed_rank(d - margin)
    if len(above.nonzero) == 0 or len(below.nonzero) == 0:
        return nan
    return max(_signed_rank_p(above, "greater"), _signed_rank_p(below, "less"))


# -- power and planning ------------------------------------------------------------------------------
def _t_power(noncentrality: float, df: float, alpha: float) -> float:
    """Power of a two-sided t test at level alpha: P(|T'| > t_{1-alpha/2, df}), T' noncentral t
    with df degrees of freedom and the given noncentrality (as statsmodels' ttest_power)."""
    from scipy.stats import nct, t

    critical = t.isf(alpha / 2, df)
    # The lower tail P(T' < -critical) as P(T'(-noncentrality) > critical), the same by symmetry:
    # scipy's nct.cdf gives nan far out in that tail (e.g. df = 4172, noncentrality 32.3).
    return float(nct.sf(critical, df, noncentrality) + nct.sf(critical, df, -noncentrality))


def _noncentrality_for_power(df: float, alpha: float, power: float) -> float:
    """The noncentrality at which the two-sided t test has the given power (brentq)."""
    from scipy.optimize import brentq

    high = 1.0
    while _t_power(high, df, alpha) < power:
        high *= 2
        if high > 1e12:
            raise ArithmeticError(f"no noncentrality gives power {power} with df = {df}")
    return float(brentq(lambda nc: _t_power(nc, df, alpha) - power, 0.0, high, xtol=1e-12))


def power_paired_t(effect: float, sd: float, n: float, *, alpha: float = ALPHA) -> float:
    """Power of the two-sided paired t-test at level alpha with n pairs when the true mean
    difference is ``effect`` and the differences' sd is ``sd``: P(|T'| > t_{1-alpha/2, n-1}) with
    T' noncentral t, df = n - 1, noncentrality |effect|/sd * sqrt(n) (as
    ``statsmodels.stats.power.TTestPower().power``). Nan with n < 2 or a nan input; with sd = 0,
    1 for a nonzero effect and nan for none.
    """
    _check_level(alpha)
    if sd < 0:
        raise ValueError(f"sd must not be negative, not {sd!r}")
    if not n >= 2 or math.isnan(effect) or math.isnan(sd):
        return nan
    if sd == 0:
        return 1.0 if effect != 0 else nan
    return _t_power(abs(effect) / sd * math.sqrt(n), n - 1, alpha)


def minimum_detectable_effect(
    test: str,
    n: int,
    sd: float,
    *,
    alpha: float = ALPHA,
    power: float = POWER,
    m: int = 0,
    sd_y: float = nan,
) -> float:
    """The smallest |true difference| the test detects with probability ``power`` at two-sided
    level ``alpha``: the design's minimum detectable effect.

    - paired-t, n pairs of differences with sd ``sd``: the noncentrality delta at which the
      noncentral t with df = n - 1 gives the power (:func:`power_paired_t`, root found by
      brentq), returned as delta / sqrt(n) * sd;
    - wilcoxon: inf when the smallest two-sided p it can reach, 2/2^n, is not below alpha (it can
      never reject: n <= 5 at 0.05); else the paired-t MDE times sqrt(pi/3). That factor is an
      approximation: the signed-rank test's asymptotic relative efficiency to the t-test is 3/pi
      under normality (it is higher for heavier tails, and the small-n discreteness is ignored:
      simulated on normal differences, the power at this MDE is about 0.65 at n = 6, where only
      six of one sign reject, 0.75-0.78 at n = 7..9 and 0.80 from n = 10);
    - welch, n and m runs with sds ``sd`` and ``sd_y``: se = sqrt(sd^2/n + sd_y^2/m), the
      Welch-Satterthwaite df = se^4 / ((sd^2/n)^2/(n-1) + (sd_y^2/m)^2/(m-1)), and the
      noncentrality at which the noncentral t with that df gives the power, times se.

    Nan when n < 2 (or m < 2 for welch) or an sd is nan; 0 when there is no spread.
    """
    _check_test(test)
    _check_level(alpha, power)
    if not n >= 2 or math.isnan(sd):
        return nan
    if sd < 0 or sd_y < 0:
        raise ValueError("an sd must not be negative")
    if test == "welch":
        if not m >= 2 or math.isnan(sd_y):
            return nan
        vx, vy = sd**2 / n, sd_y**2 / m
        se = math.sqrt(vx + vy)
        if se == 0:
            return 0.0
        df = (vx + vy) ** 2 / (vx**2 / (n - 1) + vy**2 / (m - 1))
        return _noncentrality_for_power(df, alpha, power) * se
    if test == "wilcoxon" and 2 / 2**n >= alpha:
        return math.inf
    if sd == 0:
        return 0.0
    mde = _noncentrality_for_power(n - 1, alpha, power) / math.sqrt(n) * sd
    return mde * math.sqrt(math.pi / 3) if test == "wilcoxon" else mde


def seeds_needed(
    effect: float,
    sd: float,
    *,
    alpha: float = ALPHA,
    power: float = POWER,
    family_size: int = 1,
    max_n: int = 100_000,
) -> int:
    """The pairs (seeds) a two-sided paired t-test needs to detect a true mean difference of
    |effect|, differences of sd ``sd``, with probability ``power``, at level alpha / family_size:
    Holm's first step, the strictest level any member of a family of ``family_size``
    comparisons faces. The smallest integer n >= 2 with :func:`power_paired_t` >= power (found
    by bisection: the power grows with n). As
    ``ceil(statsmodels.stats.power.TTestPower().solve_power(effect/sd, alpha=..., power=...))``.

    ``max_n + 1`` when even ``max_n`` pairs fall short (so with no effect at all); 2 when
    sd = 0 and the effect is not. ValueError for a nan or negative input.
    """
    if family_size < 1 or int(family_size) != family_size:
        raise ValueError(f"family_size must be a positive integer, not {family_size!r}")
    _check_level(alpha / family_size, power)
    if math.isnan(effect) or math.isnan(sd) or sd < 0:
        raise ValueError(f"seeds_needed needs a defined effect and sd >= 0, not {effect!r} and {sd!r}")
    if max_n < 2:
        raise ValueError(f"max_n must be at least 2, not {max_n!r}")
    level = alpha / family_size
    if effect == 0:
        return max_n + 1
    if sd == 0:
        return 2

    def enough(n: int) -> bool:
        return power_paired_t(effect, sd, n, alpha=level) >= power

    if enough(2):
        return 2
    if not enough(max_n):
        return max_n + 1
    low, high = 2, max_n  # not enough(low), enough(high)
    while high - low > 1:
        middle = (low + high) // 2
        if enough(middle):
            high = middle
        else:
            low = middle
    return high


# -- rates -------------------------------------------------------------------------------------------
def clopper_pearson(k: int, n: int, confidence: float = CONFIDENCE, *, side: str = "two-sided") -> tuple[float, float]:
    """Exact (Clopper-Pearson) binomial interval of the rate behind k successes of n trials:
    ``scipy.stats.binomtest(k, n).proportion_ci(confidence, method="exact")``, i.e. the Beta
    quantiles [B(a/2; k, n-k+1), B(1-a/2; k+1, n-k)], a = 1 - confidence.

    side="upper": the one-sided bound [0, upper] at ``confidence`` (upper = B(c; k+1, n-k));
    side="lower": [lower, 1]. 0 of 3 gives an upper bound of 0.632 one-sided (1 - 0.05^(1/3)),
    0.708 two-sided. (nan, nan) with no trials.
    """
    from scipy.stats import binomtest

    _check_confidence(confidence)
    alternatives = {"two-sided": "two-sided", "upper": "less", "lower": "greater"}
    if side not in alternatives:
        raise ValueError(f"side must be one of {', '.join(alternatives)}, not {side!r}")
    if int(k) != k or int(n) != n or not 0 <= k <= n:
        raise ValueError(f"need integers 0 <= k <= n, not k={k!r}, n={n!r}")
    if n == 0:
        return nan, nan
    ci = binomtest(int(k), int(n), alternative=alternatives[side]).proportion_ci(confidence, method="exact")
    return float(ci.low), float(ci.high)


# -- robust aggregates ----------------------------------------------------------------------------------
def bca_interval(
    values,
    statistic: Callable,
    *,
    confidence: float = CONFIDENCE,
    resamples: int = 10_000,
    seed: int = 0,
    min_n: int = 10,
) -> tuple[float, float]:
    """Bias-corrected and accelerated (BCa) bootstrap interval of ``statistic`` (a robust
    aggregate such as app.stats.iqm, applied along the last axis) over the values:
    ``scipy.stats.bootstrap((values,), statistic, method="BCa", vectorized=True, axis=-1,
    n_resamples=resamples, random_state=numpy.random.default_rng(seed))``.

    (nan, nan) with fewer than ``min_n`` values (at small n a bootstrap interval covers far less
    than it claims, so none is given), a non-finite value, or no spread.
    """
    from scipy.stats import bootstrap

    _check_confidence(confidence)
    values = _vector(values)
    if len(values) < max(min_n, 2) or not np.isfinite(values).all() or np.ptp(values) == 0:
        return nan, nan

    def along_axis(sample, axis=-1):
        return statistic(np.moveaxis(sample, axis, -1))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a degenerate resample: nan, as returned
        result = bootstrap((values,), along_axis, method="BCa", vectorized=True, axis=-1,
                           n_resamples=resamples, confidence_level=confidence,
                           random_state=np.random.default_rng(seed))
    return float(result.confidence_interval.low), float(result.confidence_interval.high)
