"""The intervals of app.inference cover what they estimate, in simulated paired studies.

2,000 studies at each n in NS, with normal and with skewed (log-normal, sigma = 0.5)
differences shifted by 1.5 standard errors, so that tests reject in some studies and not in
others. Each study's interval is computed by the module, one study at a time, as compare
computes it. Asserted: the coverage of the true mean (paired t, Welch) or the true
pseudo-median (Hodges-Lehmann), and in every study that the interval excludes 0 exactly when
the test's p < 0.05. Beside them, the method compare used before, a percentile bootstrap of
the mean, undercovers at n = 3, so this file can fail on it.

``python tests/test_interval_coverage.py`` prints the coverage table, and BCa's coverage of the
population IQM (not a test: 500 studies of 2,000 resamples take most of a minute).
"""

import functools
import math

import numpy as np
import pytest

from app import inference
from app import stats as app_stats

STUDIES = 2000
NS = (3, 5, 10, 20)
SIGMA = 0.5  # of the log-normal's log
DISTRIBUTIONS = ("normal", "lognormal")
CONFIDENCE = 0.95
SHIFT_IN_SE = 1.5  # the true centre, in standard errors of the mean: both outcomes of a test occur
# Coverage at least: nominal 95%, less a margin for the simulation's error (sd of a coverage
# estimate from 2,000 studies: 0.5 points) and, for skewed data, the t interval's known deficit.
AT_LEAST = {"normal": 0.93, "lognormal": 0.90}


@functools.cache
def lognormal_pseudo_median() -> float:
    """The pseudo-median of D = exp(SIGMA Z): the median of (D1 + D2)/2 for two independent draws,
    the theta with P(D1 + D2 <= 2 theta) = 1/2, P computed as E[Phi(log(s - D1)/SIGMA)] by
    quadrature (1.05937 for SIGMA = 0.5; a simulation of 2 x 10^7 pairs gives 1.05948 +- 0.00006).
    The mean is exp(SIGMA^2/2) = 1.13315, the median 1."""
    from scipy import integrate, optimize, special

    def p_sum_below(s: float) -> float:
        def integrand(z: float) -> float:
            rest = s - math.exp(SIGMA * z)
            return special.ndtr(math.log(rest) / SIGMA) * math.exp(-z * z / 2) / math.sqrt(2 * math.pi) if rest > 0 else 0.0

        return integrate.quad(integrand, -12, math.log(s) / SIGMA, limit=400, epsabs=1e-14, epsrel=1e-13)[0]

    return float(optimize.brentq(lambda theta: p_sum_below(2 * theta) - 0.5, 0.5, 2.0, xtol=1e-14))


def lognormal_mean() -> float:
    return math.exp(SIGMA**2 / 2)


def lognormal_sd() -> float:
    return math.sqrt((math.exp(SIGMA**2) - 1) * math.exp(SIGMA**2))


def paired_studies(distribution: str, n: int, rng: np.random.Generator, studies: int = STUDIES):
    """(d of shape (studies, n), the true mean, the true pseudo-median) of the differences."""
    if distribution == "normal":
        shift = SHIFT_IN_SE / math.sqrt(n)
        return rng.normal(shift, 1.0, (studies, n)), shift, shift
    shift = SHIFT_IN_SE * lognormal_sd() / math.sqrt(n)
    d = np.exp(rng.normal(0.0, SIGMA, (studies, n))) - lognormal_mean() + shift
    return d, shift, lognormal_pseudo_median() - lognormal_mean() + shift


def _covers(low: float, high: float, value: float) -> bool:
    return low <= value <= high


def _agrees(result) -> bool:
    rejects = result.p < 1 - CONFIDENCE
    return (result.low > 0 or result.high < 0) == rejects


@functools.cache
def simulate() -> dict:
    """coverage[(method, distribution, n)], and per method and n how many studies rejected and
    how many had interval and test disagree."""
    coverage, rejected, disagreements = {}, {}, {}
    for index, (distribution, n) in enumerate((dist, n) for dist in DISTRIBUTIONS for n in NS):
        d, mean, pseudo_median = paired_studies(distribution, n, np.random.default_rng(1000 + index))
        for method, test, truth in (("paired t", inference.paired_t, mean),
                                    ("Hodges-Lehmann", inference.wilcoxon_signed_rank, pseudo_median)):
            results = [test(row, CONFIDENCE) for row in d]
            key = (method, distribution, n)
            coverage[key] = np.mean([_covers(r.low, r.high, truth) for r in results])
            rejected[key] = sum(r.p < 1 - CONFIDENCE for r in results)
            disagreements[key] = sum(not _agrees(r) for r in results)
    for index, n in enumerate(NS):  # Welch: two independent normal samples of n, sds 1 and 2
        rng = np.random.default_rng(2000 + index)
        shift = SHIFT_IN_SE * math.sqrt(1 / n + 4 / n)
        x, y = rng.normal(shift, 1.0, (STUDIES, n)), rng.normal(0.0, 2.0, (STUDIES, n))
        results = [inference.welch(a, b, CONFIDENCE) for a, b in zip(x, y)]
        key = ("Welch", "normal", n)
        coverage[key] = np.mean([_covers(r.low, r.high, shift) for r in results])
        rejected[key] = sum(r.p < 1 - CONFIDENCE for r in results)
        disagreements[key] = sum(not _agrees(r) for r in results)
    return {"coverage": coverage, "rejected": rejected, "disagreements": disagreements}


@pytest.mark.parametrize("distribution", DISTRIBUTIONS)
@pytest.mark.parametrize("n", NS)
def test_the_paired_t_interval_covers_the_mean(distribution, n):
    assert simulate()["coverage"]["paired t", distribution, n] >= AT_LEAST[distribution]


@pytest.mark.parametrize("distribution", DISTRIBUTIONS)
@pytest.mark.parametrize("n", NS)
def test_the_hodges_lehmann_interval_covers_the_pseudo_median(distribution, n):
    # At n <= 5 the interval is (-inf, +inf) (the signed-rank test cannot reject at 5%), which
    # covers trivially: coverage 1 there.
    coverage = simulate()["coverage"]["Hodges-Lehmann", distribution, n]
    assert coverage >= AT_LEAST[distribution]
    if n <= 5:
        assert coverage == 1.0


@pytest.mark.parametrize("n", NS)
def test_the_welch_interval_covers_the_difference_of_means(n):
    assert simulate()["coverage"]["Welch", "normal", n] >= AT_LEAST["normal"]


def test_every_interval_excludes_zero_exactly_when_its_test_rejects():
    result = simulate()
    assert all(count == 0 for count in result["disagreements"].values()), result["disagreements"]
    for (method, distribution, n), rejected in result["rejected"].items():
        if method == "Hodges-Lehmann" and n <= 5:
            assert rejected == 0  # smallest attainable p: 2/2^5 = 0.0625
        else:
            assert 0.05 * STUDIES < rejected < 0.95 * STUDIES, (method, distribution, n, rejected)  # both outcomes


def test_a_percentile_bootstrap_of_three_pairs_undercovers():
    """The interval compare printed before, a percentile bootstrap of the mean difference, at
    n = 3 pairs: the range of three numbers, so it covers the mean far less than 95%."""
    d, mean, _ = paired_studies("normal", 3, np.random.default_rng(3000))
    intervals = [app_stats.bootstrap_ci(row, resamples=1000, seed=i) for i, row in enumerate(d)]
    assert np.mean([_covers(low, high, mean) for low, high in intervals]) < 0.90


# -- measured, not asserted (python tests/test_interval_coverage.py) --------------------------------
def population_iqm(distribution: str) -> float:
    """The mean of the distribution between its quartiles: 0 for the standard normal; for
    exp(SIGMA Z), 2 exp(SIGMA^2/2) (Phi(z_.75 - SIGMA) - Phi(z_.25 - SIGMA))."""
    from scipy import special

    if distribution == "normal":
        return 0.0
    q = float(special.ndtri(0.75))
    return 2 * lognormal_mean() * float(special.ndtr(q - SIGMA) - special.ndtr(-q - SIGMA))


def bca_iqm_coverage(n: int, distribution: str, studies: int = 500, resamples: int = 2000) -> float:
    rng = np.random.default_rng(4000 + n + (distribution == "lognormal"))
    values = rng.normal(size=(studies, n)) if distribution == "normal" else np.exp(rng.normal(0, SIGMA, (studies, n)))
    truth = population_iqm(distribution)
    hits = [_covers(*inference.bca_interval(row, app_stats.iqm, resamples=resamples, seed=i), truth)
            for i, row in enumerate(values)]
    return float(np.mean(hits))


if __name__ == "__main__":
    result = simulate()
    print(f"coverage at {CONFIDENCE:.0%} of {STUDIES} studies (rejected / disagreements):")
    for (method, distribution, n), coverage in result["coverage"].items():
        key = (method, distribution, n)
        print(f"  {method:15} {distribution:10} n={n:3}  {coverage:.4f}  "
              f"({result['rejected'][key]} / {result['disagreements'][key]})")
    d, mean, _ = paired_studies("normal", 3, np.random.default_rng(3000))
    intervals = [app_stats.bootstrap_ci(row, resamples=1000, seed=i) for i, row in enumerate(d)]
    print(f"  percentile bootstrap of the mean, normal, n=3: {np.mean([_covers(lo, hi, mean) for lo, hi in intervals]):.4f}")
    print("BCa of the IQM, 500 studies x 2000 resamples, coverage of the population IQM "
          f"(normal {population_iqm('normal')}, lognormal {population_iqm('lognormal'):.5f}):")
    for distribution in DISTRIBUTIONS:
        for n in (10, 20):
            print(f"  {distribution:10} n={n:3}  {bca_iqm_coverage(n, distribution):.4f}")
