"""Configurations' values judged against a baseline's: one primary test per comparison, the
interval from that test's model, equivalence against a margin, Holm over a named family, the
minimum detectable effect, and one verdict a row.

The input is numbers, not runs (``compare`` reads them from the store, a frozen study from its
CSV), so a table regenerates from the numbers alone. Paired by seed where a configuration has
the baseline's seeds, each once; else independent (Welch). The primary test of a paired
comparison is declared before the data (``Options.primary_test``: the paired t test by default,
or the Wilcoxon signed-rank test); the other is computed beside it as a robustness check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from app import inference, stats

ALPHA = inference.ALPHA
SMALL_N = 5  # below this many pairs a row shows its per-seed differences beside the interval
OTHER_TEST = {"paired-t": "wilcoxon", "wilcoxon": "paired-t"}
VERDICTS = ("better", "worse", "equivalent", "no difference detected")


@dataclass(frozen=True)
class Options:
    """How the rows are judged: fixed before the data (a grid's ``[analysis]``, or flags)."""

    primary_test: str = "paired-t"
    margin: tuple[float, bool] | None = None  # (amount, relative to the baseline's mean), see ddpg.configuration.grids.parse_margin
    family: str = "metric"  # Holm over one metric's comparisons, or "all": every metric and comparison at once
    seed: int = 0
    resamples: int = stats.DEFAULT_RESAMPLES

    def margin_for(self, baseline_mean: float) -> float:
        if self.margin is None:
            return math.nan
        amount, relative = self.margin
        return amount * abs(baseline_mean) if relative else amount


@dataclass(frozen=True)
class Estimate:
    """One metric over a configuration's runs: the mean with its t interval, the IQM with a BCa
    interval from 10 runs on (none below: a bootstrap of a few runs is not a 95% interval)."""

    values: tuple[float, ...]  # one per run, in run order
    mean: float
    mean_ci: tuple[float, float]
    iqm: float
    iqm_ci: tuple[float, float]

    mean_interval = "t"
    iqm_interval = "BCa bootstrap"


@dataclass(frozen=True)
class VersusBaseline:
    """One metric of a configuration against the baseline's.

    ``primary`` is the declared test with its own interval (the mean per-seed difference and its
    t interval; the Hodges-Lehmann pseudo-median and its exact interval; or Welch's difference of
    means and interval); ``other`` the robustness check beside it (paired designs only).
    ``p_holm`` and ``p_equivalence_holm`` are adjusted over ``family`` (``family_size`` rows);
    ``mde`` is the smallest true difference the primary test detects with 80% power at Holm's
    strictest level, alpha / family_size, for this n and the observed spread.
    """

    design: str  # "paired" or "independent"
    n_pairs: int  # 0 when independent
    differences: tuple[float, ...]  # per seed, in the configuration's run order (paired only)
    primary: inference.TestResult
    other: inference.TestResult | None
    p_improvement: float
    p_improvement_ci: tuple[float, float]
    spread: tuple[float, float]  # sd of the differences (paired), or the two sides' sds (independent)
    sizes: tuple[int, int]  # n pairs twice (paired), or the two sides' runs
    margin: float = math.nan
    p_equivalence: float = math.nan
    family: str = ""
    family_size: int = 0
    p_holm: float = math.nan
    p_equivalence_holm: float = math.nan
    mde: float = math.nan
    verdict: str = ""

    @property
    def test(self) -> str:
        return self.primary.test

    @property
    def diff_mean(self) -> float:
        """The primary test's estimate (a pseudo-median for the Wilcoxon test, not a mean)."""
        return self.primary.estimate

    @property
    def diff_ci(self) -> tuple[float, float]:
        return self.primary.low, self.primary.high

    @property
    def p(self) -> float:
        return self.primary.p

    @property
    def interval(self) -> str:
        return self.primary.interval

    @property
    def wins(self) -> int:
        return sum(d > 0 for d in self.differences)

    @property
    def tests_disagree(self) -> bool:
        """The robustness check rejects at ALPHA where the primary test does not, or the other way."""
        if self.other is None or math.isnan(self.other.p) or math.isnan(self.primary.p):
            return False
        return (self.primary.p < ALPHA) != (self.other.p < ALPHA)

    def verdict_text(self) -> str:
        """The verdict in words; a difference that is detected and also shown smaller than the
        margin says both: ``better, within ±10``."""
        if self.verdict == "equivalent":
            return f"equivalent within ±{self.margin:,.4g}"
        if self.verdict in ("better", "worse") and self.p_equivalence_holm < ALPHA:
            return f"{self.verdict}, within ±{self.margin:,.4g}"
        return self.verdict


def estimate(values: np.ndarray, seed: int = 0, resamples: int = stats.DEFAULT_RESAMPLES) -> Estimate:
    centre, low, high = stats.t_interval(values)
    return Estimate(
        values=tuple(float(v) for v in values), mean=float(centre), mean_ci=(float(low), float(high)),
        iqm=float(stats.iqm(values)),
        iqm_ci=inference.bca_interval(values, stats.iqm, resamples=resamples, seed=seed),
    )


def seed_partners(seeds: list[int], baseline_seeds: list[int]) -> list[int] | None:
    """For each run, the index of the baseline run with its seed; None unless the two sides
    have the same seeds, each once. A seed only one side has would leave that side's run out
    of the pairs (with no say in the result), and a repeated seed leaves the pairing ambiguous:
    those comparisons stay independent."""
    if len(set(seeds)) < len(seeds) or sorted(seeds) != sorted(baseline_seeds):
        return None
    where = {s: i for i, s in enumerate(baseline_seeds)}
    return [where[s] for s in seeds]


def _wins_interval(wins: np.ndarray) -> tuple[float, float]:
    """Clopper-Pearson over seeds for the share of wins (a tie counts half: the bounds of the
    share rounded down and up, so a tie widens the interval rather than guessing its side)."""
    n, k = len(wins), float(wins.sum())
    if n < 2:
        return math.nan, math.nan
    return inference.clopper_pearson(math.floor(k), n)[0], inference.clopper_pearson(math.ceil(k), n)[1]


def versus(x: np.ndarray, y: np.ndarray, partners: list[int] | None, primary_test: str) -> VersusBaseline:
    """``x`` (a configuration's values) against ``y`` (the baseline's): paired when
    ``partners`` gives each value of ``x`` its baseline run, else independent; Holm, margin and
    verdict come with the family (:func:`judge`)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if partners is None:
        return VersusBaseline(
            design="independent", n_pairs=0, differences=(), primary=inference.welch(x, y), other=None,
            p_improvement=stats.probability_of_improvement(x, y), p_improvement_ci=(math.nan, math.nan),
            spread=(_sd(x), _sd(y)), sizes=(len(x), len(y)),
        )
    y = y[partners]
    d = x - y
    wins = stats.paired_improvement(x, y)
    return VersusBaseline(
        design="paired", n_pairs=len(d), differences=tuple(float(v) for v in d),
        primary=inference.primary(primary_test, x, y), other=inference.primary(OTHER_TEST[primary_test], x, y),
        p_improvement=float(wins.mean()), p_improvement_ci=_wins_interval(wins),
        spread=(_sd(d), _sd(d)), sizes=(len(d), len(d)),
    )


def _sd(values: np.ndarray) -> float:
    return float(np.std(values, ddof=1)) if len(values) > 1 else math.nan


def _equivalence_p(v: VersusBaseline, x: np.ndarray, y: np.ndarray, partners: list[int] | None, margin: float) -> float:
    if math.isnan(margin):
        return math.nan
    if partners is None:
        return inference.tost("welch", x, y, margin)
    return inference.tost(v.test, x, y[partners], margin)


def _mde(v: VersusBaseline, family_size: int) -> float:
    alpha = ALPHA / max(family_size, 1)
    if v.design == "paired":
        return inference.minimum_detectable_effect(v.test, v.n_pairs, v.spread[0], alpha=alpha)
    return inference.minimum_detectable_effect("welch", v.sizes[0], v.spread[0], alpha=alpha, m=v.sizes[1],
                                               sd_y=v.spread[1])


def verdict_of(p_holm: float, estimate_: float, p_equivalence_holm: float, alpha: float = ALPHA) -> str:
    """better / worse where the primary test rejects after Holm; else equivalent where the
    equivalence test (TOST) rejects after Holm; else no difference detected."""
    if p_holm < alpha:
        return "better" if estimate_ > 0 else "worse"
    if p_equivalence_holm < alpha:
        return "equivalent"
    return "no difference detected"


@dataclass
class Judged:
    """Every metric's rows against the baseline (None for the baseline itself), and the families."""

    against: dict[str, dict[str, VersusBaseline | None]]
    families: dict[str, int] = field(default_factory=dict)  # family name -> size


def family_name(family: str, metric: str, baseline: str, pairs: bool = False) -> str:
    """``final vs uniform`` (one metric's comparisons with one baseline); for a family of pairs
    each with its own baseline, ``final: LABEL``; with ``family="all"``, every metric at once."""
    if pairs:
        return f"all metrics: {baseline}" if family == "all" else f"{metric}: {baseline}"
    return f"all comparisons with {baseline}" if family == "all" else f"{metric} vs {baseline}"


def judge(values: dict[str, dict[str, np.ndarray]], seeds: dict[str, list[int]], baseline: str | dict[str, str],
          options: Options = Options(), label: str | None = None) -> Judged:
    """``values[metric][configuration]`` (one value a run, in the order of ``seeds[configuration]``)
    set against ``baseline``'s: each row's primary test and interval, the equivalence test
    where a margin is given, Holm over the family, the MDE and the verdict. ``baseline`` may map
    each compared configuration to its own baseline instead (one family of pairs, named by
    ``label``); a baseline's own rows are None."""
    if options.primary_test not in OTHER_TEST:
        raise ValueError(f"primary test {options.primary_test!r} is not one of {', '.join(OTHER_TEST)}")
    pairs = baseline if isinstance(baseline, dict) else {n: baseline for n in seeds if n != baseline}
    label = label or (baseline if isinstance(baseline, str) else "its baseline")
    rows: dict[str, dict[str, VersusBaseline | None]] = {}
    for metric, by_name in values.items():
        rows[metric] = {name: None for name in by_name}
        for name, base in pairs.items():
            x, y = np.asarray(by_name[name], float), np.asarray(by_name[base], float)
            partners = seed_partners(seeds[name], seeds[base])
            v = versus(x, y, partners, options.primary_test)
            margin = options.margin_for(float(np.mean(y)))
            rows[metric][name] = replace(v, margin=margin, p_equivalence=_equivalence_p(v, x, y, partners, margin))
    families: dict[str, list[tuple[str, str]]] = {}
    for metric, by_name in rows.items():
        for name, v in by_name.items():
            if v is not None:
                families.setdefault(family_name(options.family, metric, label, isinstance(baseline, dict)),
                                    []).append((metric, name))
    sizes = {}
    for family, members in families.items():
        p_holm = stats.holm([rows[m][n].p for m, n in members])
        p_eq_holm = stats.holm([rows[m][n].p_equivalence for m, n in members])
        # Holm counts the tests it adjusts: a row without a p (one run) is not one of them.
        size = sizes[family] = max(1, sum(not math.isnan(rows[m][n].p) for m, n in members))
        for (metric, name), p, p_eq in zip(members, p_holm, p_eq_holm):
            v = rows[metric][name]
            rows[metric][name] = replace(
                v, family=family, family_size=size, p_holm=float(p), p_equivalence_holm=float(p_eq),
                mde=_mde(v, size), verdict=verdict_of(float(p), v.diff_mean, float(p_eq)))
    return Judged(rows, sizes)
