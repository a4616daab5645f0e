"""app.stats against hand computations on small fixed arrays."""

import math

import numpy as np
import pytest
from scipy import stats as scipy_stats

from app import stats


def test_rolling_mean_is_trailing_and_averages_what_exists_at_the_start():
    # window 3: [1], [1,2], [1,2,3], [2,3,4], [3,4,5]
    assert stats.rolling_mean([1, 2, 3, 4, 5], window=3).tolist() == [1, 1.5, 2, 3, 4]
    two_runs = stats.rolling_mean([[1, 2, 3, 4, 5], [10, 0, 10, 0, 10]], window=2)
    assert two_runs.tolist() == [[1, 1.5, 2.5, 3.5, 4.5], [10, 5, 5, 5, 5]]
    assert stats.rolling_mean([4.0, 8.0], window=10).tolist() == [4.0, 6.0]


def test_final_and_auc_returns():
    curve = [-100, -90, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
    assert stats.final_return(curve) == 5.5  # mean of 1..10
    assert stats.final_return(curve, last=2) == 9.5
    assert stats.auc_return(curve) == (-190 + 55) / 12
    assert stats.final_return([curve, [0] * 12]).tolist() == [5.5, 0.0]
    with pytest.raises(ValueError, match="needs 10 episodes"):
        stats.final_return([1, 2, 3])


@pytest.mark.parametrize("values, expected", [
    ([1, 2, 3, 4, 5, 6, 7, 8], 4.5),     # drop 1, 2 and 7, 8: (3+4+5+6)/4
    ([8, 1, 7, 2, 6, 3, 5, 4], 4.5),     # order does not matter
    ([1, 2, 3, 100], 2.5),               # n=4: drop one from each end
    ([5, 1, 4, 2, 100], 11 / 3),         # n=5: [1,2,4,5,100] -> (2+4+5)/3
    ([1, 2, 30], 11.0),                  # n=3: floor(3/4) = 0, nothing dropped
    ([7.0], 7.0),
])
def test_iqm_by_hand(values, expected):
    assert stats.iqm(values) == pytest.approx(expected)


def test_iqm_is_scipy_trim_mean_quarter():
    rng = np.random.default_rng(3)
    for n in range(1, 40):
        values = rng.normal(size=n)
        assert stats.iqm(values) == pytest.approx(scipy_stats.trim_mean(values, 0.25))


def test_probability_of_improvement_by_counting_pairs():
    # x=1 beats none of [2, 2, 5]; x=2 ties twice (0.5 + 0.5); x=3 beats both 2s: (0 + 1 + 2) / 9
    assert stats.probability_of_improvement([1, 2, 3], [2, 2, 5]) == pytest.approx(1 / 3)
    assert stats.probability_of_improvement([2, 2, 5], [1, 2, 3]) == pytest.approx(2 / 3)
    assert stats.probability_of_improvement([5, 6], [1, 2, 3]) == 1.0
    assert stats.probability_of_improvement([1, 1], [1, 1, 1]) == 0.5
    u = scipy_stats.mannwhitneyu([1, 2, 3], [2, 2, 5]).statistic
    assert stats.probability_of_improvement([1, 2, 3], [2, 2, 5]) == pytest.approx(u / 9)


def _t_two_sided_p_by_simpson(t: float, df: float, intervals: int = 2000) -> float:
    """p = 1 - 2 * integral_0^|t| of the Student-t density, by Simpson's rule (no scipy)."""
    c = math.gamma((df + 1) / 2) / (math.sqrt(df * math.pi) * math.gamma(df / 2))
    u = np.linspace(0, abs(t), intervals + 1)
    f = c * (1 + u**2 / df) ** (-(df + 1) / 2)
    h = abs(t) / intervals
    integral = h / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum())
    return 1 - 2 * integral


def test_bootstrap_ci_is_the_percentile_of_explicit_resamples_and_seeded():
    values = np.array([3.0, -1.0, 4.0, 1.0, 5.0, 9.0])
    rng = np.random.default_rng(11)
    resampled = values[rng.integers(0, 6, size=(1000, 6))]
    for statistic, explicit in ((stats.mean, resampled.mean(axis=1)),
                                (stats.iqm, [scipy_stats.trim_mean(r, 0.25) for r in resampled])):
        low, high = stats.bootstrap_ci(values, statistic, resamples=1000, seed=11)
        assert (low, high) == pytest.approx(tuple(np.percentile(explicit, [2.5, 97.5])))
        assert values.min() <= low <= statistic(values) <= high <= values.max()
    assert stats.bootstrap_ci(values, seed=5) == stats.bootstrap_ci(values, seed=5)
    assert stats.bootstrap_ci(values, seed=5) != stats.bootstrap_ci(values, seed=6)
    assert all(math.isnan(v) for v in stats.bootstrap_ci([2.0]))


def test_bootstrap_ci_covers_the_true_mean_about_95_percent_of_the_time():
    # For n = 50 normal values the percentile interval is about mean -+ 1.96 s_(ddof=0)/sqrt(n),
    # whose exact coverage is P(|T_49| < 1.96 sqrt(49/50)) = 0.942. Over 200 seeded repetitions
    # the count of intervals containing the true value is binomial: 95% of 200 = 190, with
    # standard deviation sqrt(200 * 0.95 * 0.05) = 3.1; allow 3 of those either side.
    rng = np.random.default_rng(2024)
    covered = {"mean": 0, "iqm": 0}
    for rep in range(200):
        sample = rng.normal(loc=3.0, scale=2.0, size=50)
        for name, statistic in (("mean", stats.mean), ("iqm", stats.iqm)):
            low, high = stats.bootstrap_ci(sample, statistic, resamples=2000, seed=rep)
            covered[name] += low <= 3.0 <= high  # the normal's IQM is its mean too (symmetry)
    for count in covered.values():
        assert 190 - 9 <= count <= 190 + 9, covered


def test_t_interval_by_hand():
    # [1, 2, 3]: mean 2, s = 1, t_{0.975, 2} = 4.302653, half width 4.302653 / sqrt(3)
    centre, low, high = stats.t_interval(np.array([[1.0, 2.0, 3.0]]))
    assert centre.tolist() == [2.0]
    assert (high[0] - centre[0]) == pytest.approx(4.302652730 / math.sqrt(3))
    assert low[0] == pytest.approx(2 * centre[0] - high[0])
    assert np.isnan(stats.t_interval(np.array([[5.0]]))[1]).all()


# -- paired by seed ---------------------------------------------------------------------------------
def _seed_shared(n: int, shift: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A per-seed effect shared by both configurations (sd 100) plus a small shift and small
    own noise (sd 2): a sweep's structure, where seeds share warm-up, env streams and noise."""
    rng = np.random.default_rng(seed)
    per_seed = rng.normal(0.0, 100.0, n)
    return per_seed + shift + rng.normal(0.0, 2.0, n), per_seed + rng.normal(0.0, 2.0, n)


def test_paired_improvement_counts_each_seed_against_its_partner():
    wins = stats.paired_improvement([3, 1, 2, 5], [2, 4, 2, 0])
    assert wins.tolist() == [1.0, 0.0, 0.5, 1.0]


def test_the_paired_difference_interval_covers_the_true_shift():
    # As for bootstrap_ci above: 200 seeded sweeps of 50 seed pairs, true shift 5; the
    # interval over resampled seeds should hold it in about 94% of them, 190 -+ 9.
    covered = 0
    for rep in range(200):
        x, y = _seed_shared(50, shift=5.0, seed=100 + rep)
        low, high = stats.bootstrap_ci(x - y, stats.mean, resamples=2000, seed=rep)
        covered += low <= 5.0 <= high
    assert 190 - 9 <= covered <= 190 + 9, covered


# -- Holm ---------------------------------------------------------------------------------------------
def test_holm_by_hand():
    # m = 4, sorted: 0.005 (x4 = 0.02), 0.01 (x3 = 0.03), 0.03 (x2 = 0.06), 0.04 (x1 = 0.04,
    # raised to 0.06: never below a hypothesis with a smaller raw p). Back in the given order:
    assert stats.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert stats.holm([0.5, 0.9]).tolist() == [1.0, 1.0]  # capped at 1, then monotone
    adjusted = stats.holm([0.2, math.nan, 0.6])  # nan is no hypothesis: m = 2
    assert adjusted[0] == pytest.approx(0.4) and math.isnan(adjusted[1]) and adjusted[2] == pytest.approx(0.6)
    assert stats.holm([0.03]).tolist() == [0.03]
    assert stats.holm([]).tolist() == []
