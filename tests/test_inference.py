"""app.inference against scipy (the tests, their intervals) and statsmodels (power, planning,
TOST), and each interval against its own test: 0 outside the interval exactly when p < 1 - c."""

import ast
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as scipy_stats
from statsmodels.stats.power import TTestPower
from statsmodels.stats.proportion import proportion_confint
from statsmodels.stats.weightstats import ttost_ind, ttost_paired

from app import inference
from app import stats as app_stats

RTOL = 1e-10


def _excludes_zero(result) -> bool:
    return result.low > 0 or result.high < 0


def _far_from_the_boundary(p: float, alpha: float) -> bool:
    """Floating point may decide either way within a hair of p = alpha: such cases are skipped."""
    return abs(p - alpha) > 1e-9


# -- the module's imports ----------------------------------------------------------------------
def test_the_module_imports_only_numpy_and_scipy():
    tree = ast.parse(Path(inference.__file__).read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add((node.module or "").split(".")[0])
    assert imported <= {"__future__", "math", "warnings", "dataclasses", "functools", "typing", "numpy", "scipy"}


def test_the_result_is_frozen_and_not_collected_as_a_test_class():
    result = inference.paired_t([1.0, 2.0, 4.0])
    with pytest.raises(AttributeError):
        result.p = 0.0  # type: ignore[misc]
    assert inference.TestResult.__test__ is False
    assert inference.PRIMARY_TESTS == ("paired-t", "wilcoxon")
    assert (inference.ALPHA, inference.POWER) == (0.05, 0.80)


# -- paired t ------------------------------------------------------------------------------------
@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
def test_paired_t_is_scipys_one_sample_t_and_its_interval(confidence):
    rng = np.random.default_rng(1)
    for _ in range(200):
        n = int(rng.integers(2, 31))
        x = rng.normal(size=n)
        y = x - rng.normal(rng.normal(), rng.uniform(0.1, 3), size=n)
        result = inference.primary("paired-t", x, y, confidence)
        reference = scipy_stats.ttest_rel(x, y)
        ci = reference.confidence_interval(confidence)
        assert result.test == "paired-t" and result.interval == "paired t" and result.n == n
        np.testing.assert_allclose(
            [result.estimate, result.low, result.high, result.p, result.statistic, result.df],
            [np.mean(x - y), ci.low, ci.high, reference.pvalue, reference.statistic, reference.df], rtol=RTOL)
        np.testing.assert_allclose([result.sd, result.se], [np.std(x - y, ddof=1), np.std(x - y, ddof=1) / math.sqrt(n)])
        one_sample = scipy_stats.ttest_1samp(x - y, 0).confidence_interval(confidence)
        np.testing.assert_allclose([result.low, result.high], [one_sample.low, one_sample.high], rtol=RTOL)


def test_paired_t_is_undefined_with_fewer_than_two_pairs_or_no_spread():
    one = inference.paired_t([2.0])
    assert one.estimate == 2.0 and all(math.isnan(v) for v in (one.low, one.high, one.p, one.statistic, one.sd))
    flat = inference.paired_t([1.5, 1.5, 1.5])
    assert flat.estimate == 1.5 and flat.sd == 0 and math.isnan(flat.p) and math.isnan(flat.low)
    assert math.isnan(inference.paired_t([]).estimate)
    assert math.isnan(inference.paired_t([1.0, np.nan, 2.0]).p)


# -- Welch -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("confidence", [0.9, 0.95])
def test_welch_is_scipys_unequal_variance_t_and_its_interval(confidence):
    rng = np.random.default_rng(2)
    for _ in range(200):
        n, m = rng.integers(2, 21, size=2)
        x = rng.normal(rng.normal(), rng.uniform(0.1, 3), size=n)
        y = rng.normal(0, rng.uniform(0.1, 3), size=m)
        result = inference.primary("welch", x, y, confidence)
        reference = scipy_stats.ttest_ind(x, y, equal_var=False)
        ci = reference.confidence_interval(confidence)
        assert result.test == "welch" and result.interval == "Welch t" and result.n == n + m
        np.testing.assert_allclose(
            [result.estimate, result.low, result.high, result.p, result.statistic, result.df],
            [x.mean() - y.mean(), ci.low, ci.high, reference.pvalue, reference.statistic, reference.df], rtol=RTOL)
        assert result.se == pytest.approx(math.sqrt(x.var(ddof=1) / n + y.var(ddof=1) / m))
        assert math.isnan(result.sd)


def test_welch_is_undefined_without_two_runs_a_side_or_without_spread():
    assert math.isnan(inference.welch([1.0], [1.0, 2.0]).p)
    assert math.isnan(inference.welch([1.0, 1.0], [2.0, 2.0]).low)


# -- the t intervals against their tests -----------------------------------------------------------------
def test_t_intervals_exclude_zero_exactly_when_p_is_below_one_minus_confidence():
    rng = np.random.default_rng(3)
    checked = {True: 0, False: 0}
    for _ in range(3000):
        n = int(rng.integers(2, 25))
        confidence = float(rng.choice([0.8, 0.9, 0.95, 0.99]))
        shift = rng.normal(0, 2 / math.sqrt(n))
        for result in (inference.paired_t(rng.normal(shift, 1, n), confidence),
                       inference.welch(rng.normal(shift, 1, n), rng.normal(0, 2, int(rng.integers(2, 25))), confidence)):
            if _far_from_the_boundary(result.p, 1 - confidence):
                assert _excludes_zero(result) == (result.p < 1 - confidence), result
                checked[result.p < 1 - confidence] += 1
    assert min(checked.values()) > 1000  # both outcomes, often


# -- the signed-rank test's exact null distribution -------------------------------------------------------
@pytest.mark.parametrize("n", range(0, 11))
def test_the_signed_rank_null_distribution_counts_subsets_by_rank_sum(n):
    counts = np.zeros(n * (n + 1) // 2 + 1)
    for size in range(n + 1):
        for subset in itertools.combinations(range(1, n + 1), size):
            counts[sum(subset)] += 1
    np.testing.assert_allclose(inference.signed_rank_null_cdf(n), np.cumsum(counts) / 2**n, rtol=0, atol=1e-15)


def test_the_exact_p_is_scipys_exact_p_on_random_data():
    rng = np.random.default_rng(4)
    for n in list(range(1, 51)) * 4:
        d = rng.normal(rng.normal(0, 1 / math.sqrt(n)), 1, n)
        result = inference.wilcoxon_signed_rank(d) if n >= 2 else None
        p = inference._signed_rank_p(inference._signed_rank(d))
        reference = scipy_stats.wilcoxon(d, method="exact")
        assert p == pytest.approx(reference.pvalue, rel=1e-9, abs=1e-15)
        if result is not None:
            assert result.interval == "Hodges-Lehmann exact"
            assert (result.p, result.statistic) == (p, reference.statistic)
        for alternative in ("less", "greater"):
            one_sided = inference._signed_rank_p(inference._signed_rank(d), alternative)
            assert one_sided == pytest.approx(scipy_stats.wilcoxon(d, method="exact", alternative=alternative).pvalue,
                                              rel=1e-9, abs=1e-15)


def test_zeros_are_dropped_and_the_rest_tested_exactly_as_scipy_does():
    rng = np.random.default_rng(5)
    for case in range(100):
        n = int(rng.integers(4, 10)) if case < 5 else int(rng.integers(4, 40))
        d = rng.normal(0.5, 1, n)
        d[rng.choice(n, int(rng.integers(1, 3)), replace=False)] = 0.0
        result = inference.wilcoxon_signed_rank(d)
        assert result.interval == "Hodges-Lehmann exact" and result.n == n
        # scipy's "exact" drops the zeros and counts the rest; its "auto" (with zeros and
        # n <= 13 an exhaustive permutation test: slow, so a few cases) gives the same p.
        assert result.p == pytest.approx(scipy_stats.wilcoxon(d, zero_method="wilcox", method="exact").pvalue, rel=1e-9)
        if case < 5:
            assert result.p == pytest.approx(scipy_stats.wilcoxon(d, zero_method="wilcox").pvalue, rel=1e-9)
        assert result.estimate == np.median(inference.walsh_averages(d[d != 0]))


def test_the_normal_approximation_p_is_scipys_asymptotic_p_with_ties_zeros_and_many_pairs():
    rng = np.random.default_rng(6)
    for _ in range(200):
        n = int(rng.integers(5, 120))
        if rng.random() < 0.5:
            d = np.round(rng.normal(0.3, 1, n) * 3) / 3  # ties and zeros
        else:
            d = rng.normal(0.3, 1, n)
        result = inference.wilcoxon_signed_rank(d)
        expect_exact = np.count_nonzero(d) <= 50 and len(np.unique(np.abs(d[d != 0]))) == np.count_nonzero(d)
        assert result.interval == ("Hodges-Lehmann exact" if expect_exact else "Hodges-Lehmann normal approx.")
        method = "exact" if expect_exact else "asymptotic"
        for alternative in ("two-sided", "less", "greater"):
            reference = scipy_stats.wilcoxon(d, zero_method="wilcox", method=method, correction=False,
                                             alternative=alternative)
            assert inference._signed_rank_p(inference._signed_rank(d), alternative) == pytest.approx(
                reference.pvalue, rel=1e-9, abs=1e-300)
        assert result.statistic == scipy_stats.wilcoxon(d, method=method, correction=False).statistic


# -- Hodges-Lehmann ----------------------------------------------------------------------------------------
def test_hodges_lehmann_is_the_median_of_the_walsh_averages():
    d = np.array([1.0, -2.0, 4.0, 7.0])
    walsh = sorted((d[i] + d[j]) / 2 for i in range(4) for j in range(i, 4))
    assert inference.walsh_averages(d).tolist() == walsh
    assert inference.wilcoxon_signed_rank(d).estimate == np.median(walsh)
    # the count of positive Walsh averages is W+, the rank sum of the positive differences
    rng = np.random.default_rng(7)
    for _ in range(100):
        d = rng.normal(0.2, 1, int(rng.integers(2, 30)))
        w_plus = scipy_stats.rankdata(np.abs(d))[d > 0].sum()
        assert np.count_nonzero(inference.walsh_averages(d) > 0) == w_plus


def test_hodges_lehmann_is_unbounded_where_the_test_cannot_reject():
    rng = np.random.default_rng(8)
    for n in range(2, 6):  # 2/2^5 = 0.0625 > 0.05: never p < 0.05 with 5 pairs
        result = inference.wilcoxon_signed_rank(rng.normal(10, 1, n))
        assert (result.low, result.high) == (-math.inf, math.inf) and result.p >= 0.0625
    six = inference.wilcoxon_signed_rank(rng.normal(10, 1, 6))  # all positive: p = 2/64
    assert six.p == 2 / 64 and math.isfinite(six.low) and six.low > 0
    five_at_90 = inference.wilcoxon_signed_rank(rng.normal(10, 1, 5), confidence=0.9)
    assert math.isfinite(five_at_90.low) and five_at_90.p == 0.0625


def test_hodges_lehmann_at_six_pairs_takes_the_extreme_walsh_averages():
    d = np.array([0.3, 1.1, -0.2, 2.5, 0.9, 1.7])
    walsh = inference.walsh_averages(d)
    result = inference.wilcoxon_signed_rank(d)
    # only W+ = 0 or 21 has 2 P(W+ <= w) < 0.05 at n = 6, so k = 1
    assert (result.low, result.high) == (walsh[0], walsh[-1])


def test_hodges_lehmann_excludes_zero_exactly_when_the_signed_rank_p_is_below_the_level():
    rng = np.random.default_rng(9)
    checked = {("exact", True): 0, ("exact", False): 0, ("normal", True): 0, ("normal", False): 0}
    for case in range(3000):
        n = int(rng.choice([int(rng.integers(2, 51)), int(rng.integers(51, 90))]))
        confidence = float(rng.choice([0.8, 0.9, 0.95, 0.99]))
        d = rng.normal(rng.normal(0, 2 / math.sqrt(n)), 1, n)
        if rng.random() < 0.2:
            d[rng.integers(n)] = 0.0  # a zero: dropped from test and interval alike
        result = inference.wilcoxon_signed_rank(d, confidence)
        if case < 200:  # scipy's p (a millisecond a call), checked at length above
            reference = scipy_stats.wilcoxon(d, method="exact" if np.count_nonzero(d) <= 50 else "asymptotic",
                                             correction=False)
            assert result.p == pytest.approx(reference.pvalue, rel=1e-9)
        if _far_from_the_boundary(result.p, 1 - confidence):
            rejects = result.p < 1 - confidence
            assert _excludes_zero(result) == rejects, (d, result)
            checked["exact" if result.interval == "Hodges-Lehmann exact" else "normal", rejects] += 1
    assert min(checked.values()) > 100, checked


def test_hodges_lehmann_agrees_with_its_test_under_ties_that_are_not_opposite_pairs():
    # Tied |d| of one sign keep W+ an integer count of positive Walsh averages; only d_i = -d_j
    # (a Walsh average exactly 0) is the documented corner, excluded here.
    rng = np.random.default_rng(10)
    checked = 0
    for _ in range(1000):
        n = int(rng.integers(6, 80))
        # positive values on the grid 0.25 k, negative ones on 0.25 k + 0.125: ties within a sign only
        d = np.round(rng.normal(rng.normal(0, 2 / math.sqrt(n)), 1, n) * 4) / 4
        d[d < 0] -= 0.125
        assert not np.any(np.isin(d[d != 0], -d[d != 0]))
        result = inference.wilcoxon_signed_rank(d)
        if np.count_nonzero(d) >= 2 and _far_from_the_boundary(result.p, 0.05):
            assert _excludes_zero(result) == (result.p < 0.05), (d, result)
            checked += 1
    assert checked > 200


def test_the_exact_hodges_lehmann_interval_is_the_set_of_shifts_the_test_keeps():
    rng = np.random.default_rng(11)
    for _ in range(30):
        n = int(rng.integers(6, 16))
        d = rng.normal(0.5, 1, n)
        result = inference.wilcoxon_signed_rank(d)
        walsh = inference.walsh_averages(d)
        for theta in (walsh[:-1] + walsh[1:]) / 2:  # a shift between two Walsh averages
            p = inference.wilcoxon_signed_rank(d - theta).p
            assert (p < 0.05) == (theta < result.low or theta > result.high)


def test_wilcoxon_is_undefined_with_fewer_than_two_pairs_or_only_zeros():
    assert math.isnan(inference.wilcoxon_signed_rank([1.0]).p)
    zeros = inference.wilcoxon_signed_rank([0.0, 0.0, 0.0])
    assert zeros.estimate == 0 and math.isnan(zeros.p) and math.isnan(zeros.low)
    assert math.isnan(inference.wilcoxon_signed_rank([1.0, np.inf, 2.0]).p)


# -- by name --------------------------------------------------------------------------------------------------
def test_primary_dispatches_and_refuses_unpaired_runs_for_a_paired_test():
    x, y = [3.0, 4.0, 6.0, 5.0, 9.0, 8.0], [1.0, 3.5, 2.0, 5.5, 4.0, 1.0]
    d = np.subtract(x, y)
    assert inference.primary("paired-t", x, y) == inference.paired_t(d)
    assert inference.primary("wilcoxon", x, y) == inference.wilcoxon_signed_rank(d)
    assert inference.primary("welch", x, y[:4]) == inference.welch(x, y[:4])
    with pytest.raises(ValueError, match="as many runs"):
        inference.primary("wilcoxon", x, y[:4])
    with pytest.raises(ValueError, match="unknown test"):
        inference.primary("mann-whitney", x, y)
    with pytest.raises(ValueError, match="confidence"):
        inference.primary("paired-t", x, y, confidence=95)


# -- TOST ------------------------------------------------------------------------------------------------------
def test_tost_paired_t_is_statsmodels_ttost_paired():
    rng = np.random.default_rng(12)
    for _ in range(100):
        n = int(rng.integers(2, 20))
        x, y = rng.normal(size=n), rng.normal(size=n)
        margin = float(rng.uniform(0.1, 2))
        assert inference.tost("paired-t", x, y, margin) == pytest.approx(ttost_paired(x, y, -margin, margin)[0], rel=1e-9)


def test_tost_welch_is_statsmodels_ttost_ind_with_unequal_variances():
    rng = np.random.default_rng(13)
    for _ in range(100):
        x, y = rng.normal(0, 1, int(rng.integers(2, 15))), rng.normal(0.3, 2, int(rng.integers(2, 15)))
        margin = float(rng.uniform(0.1, 3))
        expected = ttost_ind(x, y, -margin, margin, usevar="unequal")[0]
        assert inference.tost("welch", x, y, margin) == pytest.approx(expected, rel=1e-9)


def test_tost_wilcoxon_is_the_larger_of_scipys_one_sided_signed_rank_tests():
    rng = np.random.default_rng(14)
    for _ in range(100):
        n = int(rng.integers(2, 70))
        x, y = rng.normal(size=n), rng.normal(size=n)
        d, margin = x - y, float(rng.uniform(0.1, 2))
        method = "exact" if n <= 50 else "asymptotic"
        expected = max(scipy_stats.wilcoxon(d + margin, alternative="greater", method=method, correction=False).pvalue,
                       scipy_stats.wilcoxon(d - margin, alternative="less", method=method, correction=False).pvalue)
        assert inference.tost("wilcoxon", x, y, margin) == pytest.approx(expected, rel=1e-9)


def test_tost_declares_equivalence_only_with_enough_data_and_refuses_a_bad_margin():
    rng = np.random.default_rng(15)
    x, y = rng.normal(0, 0.1, 200), rng.normal(0, 0.1, 200)
    for test in inference.TESTS:
        assert inference.tost(test, x, y, 0.1) < 0.05
        assert inference.tost(test, x[:3], y[:3], 0.01) > 0.05
        with pytest.raises(ValueError, match="positive"):
            inference.tost(test, x, y, 0.0)
        assert math.isnan(inference.tost(test, x[:1], y[:1], 1.0))


# -- power and planning ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("effect, sd, n, alpha", [
    (0.5, 1.0, 10, 0.05), (1.0, 2.0, 3, 0.05), (0.2, 1.0, 200, 0.01), (3.0, 1.0, 2, 0.05), (-0.5, 1.0, 30, 0.05),
    (0.05, 0.5, 5000, 0.05 / 3),
])
def test_power_is_statsmodels_t_test_power(effect, sd, n, alpha):
    expected = TTestPower().power(effect_size=abs(effect) / sd, nobs=n, alpha=alpha, alternative="two-sided")
    assert inference.power_paired_t(effect, sd, n, alpha=alpha) == pytest.approx(expected, rel=1e-9)


def test_power_at_the_edges():
    assert math.isnan(inference.power_paired_t(1.0, 1.0, 1))
    assert inference.power_paired_t(1.0, 0.0, 3) == 1.0
    assert inference.power_paired_t(0.0, 1.0, 10) == pytest.approx(0.05)


@pytest.mark.parametrize("effect, sd, family_size", [
    (0.5, 1.0, 1), (0.1, 1.0, 1), (0.05, 1.0, 3), (30.0, 10.0, 1), (4.0, 1.0, 1), (2.0, 1.0, 1),
    (0.3, 1.0, 5), (100.0, 50.0, 10), (-1.0, 1.0, 2),
])
def test_seeds_needed_is_statsmodels_solve_power_rounded_up(effect, sd, family_size):
    solved = TTestPower().solve_power(effect_size=abs(effect) / sd, alpha=0.05 / family_size, power=0.8,
                                      alternative="two-sided")
    n = inference.seeds_needed(effect, sd, family_size=family_size)
    assert abs(n - math.ceil(solved)) <= 1
    assert inference.power_paired_t(effect, sd, n, alpha=0.05 / family_size) >= 0.8
    assert n == 2 or inference.power_paired_t(effect, sd, n - 1, alpha=0.05 / family_size) < 0.8


def test_seeds_needed_spans_three_to_hundreds_and_grows_with_the_family():
    assert inference.seeds_needed(3.0, 1.0) == 4 and inference.seeds_needed(4.0, 1.0) == 3
    assert inference.seeds_needed(0.1, 1.0) > 100
    one, three = inference.seeds_needed(0.5, 1.0), inference.seeds_needed(0.5, 1.0, family_size=3)
    assert three > one
    assert three == math.ceil(TTestPower().solve_power(effect_size=0.5, alpha=0.05 / 3, power=0.8))
    assert inference.seeds_needed(0.0, 1.0, max_n=1000) == 1001
    assert inference.seeds_needed(0.001, 1.0, max_n=1000) == 1001
    assert inference.seeds_needed(1.0, 0.0) == 2
    with pytest.raises(ValueError):
        inference.seeds_needed(math.nan, 1.0)
    with pytest.raises(ValueError):
        inference.seeds_needed(1.0, 1.0, family_size=0)


@pytest.mark.parametrize("n", [2, 3, 5, 10, 40])
def test_the_paired_t_mde_is_where_statsmodels_power_reaches_the_target(n):
    sd = 2.5
    mde = inference.minimum_detectable_effect("paired-t", n, sd)
    assert TTestPower().power(effect_size=mde / sd, nobs=n, alpha=0.05) == pytest.approx(0.8, abs=1e-9)
    if n >= 3:
        assert mde / sd == pytest.approx(TTestPower().solve_power(nobs=n, alpha=0.05, power=0.8), rel=1e-6)
    assert inference.minimum_detectable_effect("paired-t", n, sd, power=0.9) > mde
    assert inference.minimum_detectable_effect("paired-t", n, sd, alpha=0.01) > mde


def test_the_wilcoxon_mde_is_infinite_below_six_pairs_and_scaled_by_the_relative_efficiency_above():
    for n in range(2, 6):
        assert inference.minimum_detectable_effect("wilcoxon", n, 1.0) == math.inf
    assert inference.minimum_detectable_effect("wilcoxon", 5, 1.0, alpha=0.1) < math.inf
    for n in (6, 10, 30):
        assert inference.minimum_detectable_effect("wilcoxon", n, 1.0) == pytest.approx(
            inference.minimum_detectable_effect("paired-t", n, 1.0) * math.sqrt(math.pi / 3))


def test_the_mdes_by_simulation():
    """At its MDE a test rejects about `power` of the time (normal data; 20,000 studies)."""
    rng = np.random.default_rng(16)
    studies = 20_000
    n, sd = 8, 1.5
    d = rng.normal(inference.minimum_detectable_effect("paired-t", n, sd), sd, (studies, n))
    t = d.mean(axis=1) / (d.std(axis=1, ddof=1) / math.sqrt(n))
    assert np.mean(2 * scipy_stats.t.sf(np.abs(t), n - 1) < 0.05) == pytest.approx(0.8, abs=0.015)
    n, m, sd_x, sd_y = 6, 12, 1.0, 3.0
    shift = inference.minimum_detectable_effect("welch", n, sd_x, m=m, sd_y=sd_y)
    x, y = rng.normal(shift, sd_x, (studies, n)), rng.normal(0, sd_y, (studies, m))
    p = scipy_stats.ttest_ind(x, y, axis=1, equal_var=False).pvalue
    assert np.mean(p < 0.05) == pytest.approx(0.8, abs=0.02)  # Welch's df is estimated: an approximation


def test_mde_edges():
    for test in inference.TESTS:
        assert math.isnan(inference.minimum_detectable_effect(test, 1, 1.0, m=5, sd_y=1.0))
        assert math.isnan(inference.minimum_detectable_effect(test, 10, math.nan, m=5, sd_y=1.0))
    assert inference.minimum_detectable_effect("paired-t", 10, 0.0) == 0.0
    assert inference.minimum_detectable_effect("welch", 10, 0.0, m=10, sd_y=0.0) == 0.0
    assert math.isnan(inference.minimum_detectable_effect("welch", 10, 1.0))  # no m, no sd_y
    equal = inference.minimum_detectable_effect("welch", 10, 1.0, m=10, sd_y=1.0)
    assert equal > inference.minimum_detectable_effect("paired-t", 10, 1.0)  # the paired design's gain


# -- rates ---------------------------------------------------------------------------------------------------------------
def test_clopper_pearson_zero_of_three():
    assert inference.clopper_pearson(0, 3, side="upper") == pytest.approx((0.0, 1 - 0.05 ** (1 / 3)))
    assert inference.clopper_pearson(0, 3, side="upper")[1] == pytest.approx(0.632, abs=5e-4)
    assert inference.clopper_pearson(0, 3)[1] == pytest.approx(0.708, abs=5e-4)
    assert inference.clopper_pearson(3, 3, side="lower") == pytest.approx((0.05 ** (1 / 3), 1.0))


@pytest.mark.parametrize("k, n", [(0, 1), (1, 3), (2, 3), (3, 3), (5, 20), (17, 20), (0, 50), (49, 50)])
def test_clopper_pearson_is_statsmodels_beta_interval_and_the_beta_quantile_one_sided(k, n):
    for confidence in (0.9, 0.95):
        a = 1 - confidence
        assert inference.clopper_pearson(k, n, confidence) == pytest.approx(
            proportion_confint(k, n, alpha=a, method="beta"), abs=1e-12)
        upper = 1.0 if k == n else scipy_stats.beta.ppf(confidence, k + 1, n - k)
        assert inference.clopper_pearson(k, n, confidence, side="upper") == pytest.approx((0.0, upper), abs=1e-12)


def test_clopper_pearson_refuses_nonsense():
    assert all(math.isnan(v) for v in inference.clopper_pearson(0, 0))
    for k, n in ((4, 3), (-1, 3), (1.5, 3)):
        with pytest.raises(ValueError):
            inference.clopper_pearson(k, n)
    with pytest.raises(ValueError, match="side"):
        inference.clopper_pearson(1, 3, side="both")


# -- robust aggregates ----------------------------------------------------------------------------------------------------
def test_bca_is_scipys_bca_and_is_not_given_below_min_n():
    rng = np.random.default_rng(18)
    values = rng.lognormal(size=12)
    low, high = inference.bca_interval(values, app_stats.iqm, resamples=2000, seed=3)
    reference = scipy_stats.bootstrap((values,), lambda v, axis: scipy_stats.trim_mean(v, 0.25, axis=axis),
                                      method="BCa", vectorized=True, axis=-1, n_resamples=2000,
                                      random_state=np.random.default_rng(3)).confidence_interval
    assert (low, high) == pytest.approx((reference.low, reference.high), rel=1e-12)
    assert low < app_stats.iqm(values) < high
    assert inference.bca_interval(values, app_stats.iqm, resamples=2000, seed=3) == (low, high)  # seeded
    assert all(math.isnan(v) for v in inference.bca_interval(values[:9], app_stats.iqm))
    assert not math.isnan(inference.bca_interval(values[:9], app_stats.iqm, resamples=500, min_n=5)[0])
    assert all(math.isnan(v) for v in inference.bca_interval(np.ones(12), app_stats.iqm))
