"""``ddpg-tui compare``'s verdicts on synthetic studies with known effects, checked against
scipy and statsmodels: the equivalence test (TOST) within ``--margin``, Holm over the family
``--family`` names, the Wilcoxon signed-rank test with its Hodges-Lehmann interval
(``--test wilcoxon``), the same verdicts in the table, ``--json`` and ``--csv``, the seeds
``--plan`` asks for, a sweep's declared ``[analysis]``, and the per-seed column below 5 pairs."""

import csv
import itertools
import json
import math
import os
import subprocess
from unittest import mock

import numpy as np
import pytest
from conftest import CLI, run_cli
from scipy import stats as scipy_stats
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.power import TTestPower
from test_compare_paired import _record

from app.store import RunStore
from app.sweeps.records import SweepRecords
from ddpg.configuration.grids import grid_to_json, parse_grid, trials
from ddpg.run.events import Episode, Finished

BASELINE = "uniform · buffer 1M"
BETTER, WORSE = "softmax beta=1 · buffer 1M", "softmax beta=2 · buffer 1M"
EQUIVALENT, INCONCLUSIVE = "softmax beta=3 · buffer 1M", "softmax beta=4 · buffer 1M"
NAMES = (BASELINE, BETTER, WORSE, EQUIVALENT, INCONCLUSIVE)
BETAS = {BETTER: 1.0, WORSE: 2.0, EQUIVALENT: 3.0, INCONCLUSIVE: 4.0}
SEEDS = 10  # enough pairs for the signed-rank test to reject after Holm over 8 comparisons (2/2^10 x 8 < 0.05)
MARGIN = 5.0  # --margin 5
# Every seed has its own level, shared by the configurations (sd 100), and each run its own
# noise: the true differences are +20 (sd 2), -20 (sd 2), +0.2 (sd 0.5, well inside the margin of
# 5) and +3 (sd 30: too noisy to tell either way).
rng = np.random.default_rng(7)
LEVEL = -500 + rng.normal(0, 100, SEEDS)
FINAL = {BASELINE: LEVEL + rng.normal(0, 1, SEEDS)}
TRUTH = {BETTER: (20.0, 2.0), WORSE: (-20.0, 2.0), EQUIVALENT: (0.2, 0.5), INCONCLUSIVE: (3.0, 30.0)}
for _name, (_shift, _sd) in TRUTH.items():
    FINAL[_name] = LEVEL + _shift + rng.normal(0, _sd, SEEDS)
EXPECTED = {BETTER: "better", WORSE: "worse", EQUIVALENT: "equivalent", INCONCLUSIVE: "no difference detected"}


def _strategy(name):
    return {"kind": "uniform"} if name == BASELINE else {"kind": "softmax", "beta": BETAS[name]}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """Five configurations of 10 flat runs each (final = AUC = the run's value), seeds 0-9."""
    runs_dir = tmp_path_factory.mktemp("verdicts") / "runs"
    with RunStore(runs_dir) as store:
        ids = [_record(store, _strategy(name), s, FINAL[name][s]) for name in NAMES for s in range(SEEDS)]
    return runs_dir, ids


def run_wide(*args, runs_dir):
    """The console script as run_cli runs it, on a terminal wide enough that no cell wraps."""
    env = {**os.environ, "COLUMNS": "250", "DDPG_TUI_RUNS_DIR": str(runs_dir)}
    return subprocess.run([CLI, *args], capture_output=True, text=True, timeout=300, env=env)


@pytest.fixture(scope="module")
def outputs(study, tmp_path_factory):
    """outputs(*options): (JSON records, CSV rows, table text) of compare on the study with
    these options, through the console script; each set of options run once per module."""
    made = {}

    def of(*options):
        if options not in made:
            runs_dir, ids = study
            csv_path = tmp_path_factory.mktemp("csv") / "compare.csv"
            out = run_cli("compare", *ids, *options, "--json", "--csv", str(csv_path), runs_dir=runs_dir)
            assert out.returncode == 0, out.stderr
            with open(csv_path, newline="", encoding="utf-8") as f:
                rows = list(csv.DictReader(f))
            table = run_wide("compare", *ids, *options, runs_dir=runs_dir)
            assert table.returncode == 0, table.stderr
            made[options] = [json.loads(line) for line in out.stdout.splitlines()], rows, table.stdout
        return made[options]

    return of


def by_key(records):
    return {(r["configuration"], r["metric"]): r for r in records}


def holm(p_values):
    return list(multipletests(p_values, method="holm")[1])


def tost_t(d, margin):
    """The paired t TOST by hand from scipy: the larger of the two one-sided p values."""
    return max(scipy_stats.ttest_1samp(d + margin, 0, alternative="greater").pvalue,
               scipy_stats.ttest_1samp(d - margin, 0, alternative="less").pvalue)


def tost_wilcoxon(d, margin):
    return max(scipy_stats.wilcoxon(d + margin, alternative="greater").pvalue,
               scipy_stats.wilcoxon(d - margin, alternative="less").pvalue)


def hodges_lehmann(d, confidence=0.95):
    """The pseudo-median of d (the median of its Walsh averages) and its exact interval, by
    brute force: W+'s null distribution from all 2^n sign patterns of the ranks 1..n, k the
    number of w with 2 P(W+ <= w) < 1 - confidence, the interval [A_(k), A_(N+1-k)]."""
    n = len(d)
    walsh = np.sort([(d[i] + d[j]) / 2 for i in range(n) for j in range(i, n)])
    sums = np.array([sum(r for r, s in zip(range(1, n + 1), signs) if s)
                     for signs in itertools.product((0, 1), repeat=n)])
    cdf = np.array([np.mean(sums <= w) for w in range(n * (n + 1) // 2 + 1)])
    k = int(np.sum(2 * cdf < 1 - confidence))
    return float(np.median(walsh)), (walsh[k - 1], walsh[len(walsh) - k])


def fmt_p(p):
    return f"{p:.3f}" if p >= 0.001 else f"{p:.1e}"


# -- a: the verdicts within a margin, against a TOST by hand -----------------------------------
@pytest.mark.slow
def test_margin_verdicts_follow_holm_then_a_hand_computed_tost(outputs):
    records = by_key(outputs("--margin", "5")[0])
    for metric in ("final", "auc"):
        assert records[BASELINE, metric]["verdict"] is None and records[BASELINE, metric]["p_equivalence"] is None
        rows = [records[name, metric] for name in NAMES[1:]]
        for name, r in zip(NAMES[1:], rows):
            x, y = FINAL[name], FINAL[BASELINE]
            d = x - y
            assert (r["design"], r["test"], r["n_pairs"], r["margin"]) == ("paired", "paired-t", SEEDS, MARGIN)
            assert r["p"] == pytest.approx(scipy_stats.ttest_rel(x, y).pvalue)
            assert r["p_equivalence"] == pytest.approx(tost_t(d, MARGIN), rel=1e-6, abs=1e-12)
            assert r["verdict"] == EXPECTED[name], (name, metric, r)
        # Holm over the family: this metric's four comparisons with the baseline.
        assert {r["family"] for r in rows} == {f"{metric} vs {BASELINE}"} and {r["family_size"] for r in rows} == {4}
        assert [r["p_holm"] for r in rows] == pytest.approx(holm([r["p"] for r in rows]))
        assert [r["p_equivalence_holm"] for r in rows] == pytest.approx(holm([tost_t(FINAL[n] - FINAL[BASELINE], MARGIN)
                                                                             for n in NAMES[1:]]), abs=1e-12)
        # What each verdict rests on: the tiny difference is not told from 0, and is within the margin.
        equivalent, inconclusive = records[EQUIVALENT, metric], records[INCONCLUSIVE, metric]
        assert equivalent["p_holm"] >= 0.05 and equivalent["p_equivalence_holm"] < 0.05
        assert inconclusive["p_holm"] >= 0.05 and inconclusive["p_equivalence_holm"] >= 0.05


# -- b: the table, --json and --csv say the same -----------------------------------------------
def _same(csv_cell, value):
    if value is None:
        return csv_cell == ""
    if isinstance(value, bool):
        return csv_cell == str(value)
    if isinstance(value, float):
        return float(csv_cell) == pytest.approx(value, rel=1e-12)
    if isinstance(value, list):
        return csv_cell.split() == [str(v) for v in value] or \
            [float(v) for v in csv_cell.split()] == pytest.approx(value, rel=1e-12)
    return csv_cell == str(value)


@pytest.mark.slow
@pytest.mark.parametrize("options, family, size, test, interval", [
    (("--margin", "5"), "{metric} vs " + BASELINE, 4, "paired-t", "paired t"),
    (("--margin", "5", "--family", "all", "--test", "wilcoxon"), "all comparisons with " + BASELINE, 8, "wilcoxon",
     "Hodges-Lehmann exact"),
], ids=["metric-paired-t", "all-wilcoxon"])
def test_table_json_and_csv_show_the_same_verdicts_intervals_and_families(outputs, options, family, size, test,
                                                                          interval):
    records, csv_rows, table = outputs(*options)
    records_by_key = by_key(records)
    # --csv: every field of every --json record, in the same order.
    assert [(r["configuration"], r["metric"]) for r in csv_rows] == [(r["configuration"], r["metric"]) for r in records]
    for row, record in zip(csv_rows, records):
        assert set(row) == set(record)
        for key, value in record.items():
            assert _same(row[key], value), (record["configuration"], record["metric"], key, row[key], value)

    versus = [r for r in records if r["configuration"] != BASELINE]
    assert {(r["test"], r["interval"], r["family_size"]) for r in versus} == {(test, interval, size)}
    assert {r["family"] for r in versus} == {family.format(metric=m) for m in ("final", "auc")}
    assert {r["verdict"] for r in versus if r["metric"] == "final"} == set(EXPECTED.values())
    for r in versus:
        assert r["verdict"] == EXPECTED[r["configuration"]]
    for members in ([r for r in versus if family.format(metric=r["metric"]) == f] for f in {r["family"] for r in versus}):
        assert len(members) == size
        assert [r["p_holm"] for r in members] == pytest.approx(holm([r["p"] for r in members]))
        assert [r["p_equivalence_holm"] for r in members] == pytest.approx(holm([r["p_equivalence"] for r in members]))
    for r in versus:
        x, y = FINAL[r["configuration"]], FINAL[BASELINE]
        d = x - y
        if test == "wilcoxon":
            estimate, (low, high) = hodges_lehmann(d)
            assert r["diff_estimator"] == "pseudo-median of per-seed differences"
            assert r["diff"] == pytest.approx(estimate) and r["diff"] != pytest.approx(np.mean(d))
            assert (r["diff_ci_low"], r["diff_ci_high"]) == pytest.approx((low, high))
            assert r["p"] == pytest.approx(scipy_stats.wilcoxon(x, y).pvalue)
            assert (r["other_test"], r["other_p"]) == ("paired-t", pytest.approx(scipy_stats.ttest_rel(x, y).pvalue))
            assert r["p_equivalence"] == pytest.approx(tost_wilcoxon(d, MARGIN))
        else:
            assert r["diff_estimator"] == "mean of per-seed differences"
            paired_ci = scipy_stats.ttest_rel(x, y).confidence_interval()
            assert (r["diff_ci_low"], r["diff_ci_high"]) == pytest.approx((paired_ci.low, paired_ci.high))
            assert (r["other_test"], r["other_p"]) == ("wilcoxon", pytest.approx(scipy_stats.wilcoxon(x, y).pvalue))
        assert (r["diff_ci_low"] > 0 or r["diff_ci_high"] < 0) == (r["p"] < 0.05)  # the interval inverts the test

    # The table: each row's cells as the records say, and the caption names the methods and families.
    lines = table.splitlines()
    other = {"paired-t": "W", "wilcoxon": "t"}[test]
    header = next(line for line in lines if line.lstrip().startswith("configuration"))
    assert header.split()[-8:] == ["p", "p", other, "Holm", "TOST", "Holm", "MDE", "verdict"]
    for name in NAMES[1:]:
        first = next(i for i, line in enumerate(lines) if line.lstrip().startswith(name))
        for line, metric in ((lines[first], "final"), (lines[first + 1], "AUC")):
            r = records_by_key[name, metric.lower()]
            assert metric in line.split()
            assert f"{r['diff']:.1f} [{r['diff_ci_low']:.1f}, {r['diff_ci_high']:.1f}]" in line, line
            verdict = f"equivalent within ±{MARGIN:g}" if r["verdict"] == "equivalent" else r["verdict"]
            expected = [fmt_p(r["p"]), fmt_p(r["other_p"]), *(["!"] if r["tests_disagree"] else []), fmt_p(r["p_holm"]),
                        fmt_p(r["p_equivalence_holm"]), f"{r['mde']:.1f}", *verdict.split()]
            assert line.split("]")[-1].split() == expected, line
    caption = " ".join(table.split())
    assert f"· margin ±{MARGIN:g}" in caption
    assert f"TOST: the two one-sided tests of equivalence within ±{MARGIN:g}" in caption
    assert f"{interval}: " in caption
    families = "; ".join(f"{family.format(metric=m)} ({size} comparisons)" for m in ("final", "auc")) \
        if "{metric}" in family else f"{family} ({size} comparisons)"
    assert f"Holm: p adjusted over its family, {families}." in caption


# -- c: --plan, against statsmodels ------------------------------------------------------------
PILOT_SEEDS = [2, 3, 5, 8]  # the fresh block starts at 9
_pilot_rng = np.random.default_rng(3)
_PILOT_LEVEL = -60 + _pilot_rng.normal(0, 10, len(PILOT_SEEDS))
PILOT = {BASELINE: _PILOT_LEVEL + _pilot_rng.normal(0, 1, len(PILOT_SEEDS)),
         BETTER: _PILOT_LEVEL + 4 + _pilot_rng.normal(0, 3, len(PILOT_SEEDS)),
         WORSE: _PILOT_LEVEL + 2 + _pilot_rng.normal(0, 8, len(PILOT_SEEDS))}


@pytest.fixture(scope="module")
def pilot(tmp_path_factory):
    runs_dir = tmp_path_factory.mktemp("pilot") / "runs"
    with RunStore(runs_dir) as store:
        ids = [_record(store, _strategy(name), seed, PILOT[name][i]) for name in PILOT
               for i, seed in enumerate(PILOT_SEEDS)]
    return runs_dir, ids


@pytest.mark.slow
@pytest.mark.parametrize("effect, family, family_size", [("3", "metric", 2), ("10%", "all", 4)])
def test_plan_asks_for_the_seeds_statsmodels_finds(pilot, effect, family, family_size):
    runs_dir, ids = pilot
    out = run_cli("compare", *ids, "--plan", effect, "--family", family, "--json", runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    rows = [json.loads(line) for line in out.stdout.splitlines()]
    assert [(r["configuration"], r["metric"]) for r in rows] == [(n, m) for n in (BETTER, WORSE) for m in ("final", "auc")]
    size = 3.0 if effect == "3" else 0.10 * abs(np.mean(PILOT[BASELINE]))
    needed = {}
    for r in rows:
        d = PILOT[r["configuration"]] - PILOT[BASELINE]
        sd = np.std(d, ddof=1)
        assert (r["design"], r["n_pairs"], r["test"], r["power"]) == ("paired", len(PILOT_SEEDS), "paired-t", 0.8)
        assert r["sd_differences"] == pytest.approx(sd) and r["effect"] == pytest.approx(size)
        assert (r["family_size"], r["alpha"]) == (family_size, pytest.approx(0.05 / family_size))
        n = TTestPower().solve_power(effect_size=size / sd, alpha=0.05 / family_size, power=0.8, alternative="two-sided")
        assert abs(r["seeds_needed"] - math.ceil(n)) <= 1, (r, n)
        assert r["seeds_to_add"] == max(0, r["seeds_needed"] - len(PILOT_SEEDS))
        needed[r["configuration"], r["metric"]] = r["seeds_needed"]
        first = max(PILOT_SEEDS) + 1
        assert r["fresh_seed_block"] == (None if r["seeds_to_add"] == 0 else [first, first + r["seeds_to_add"] - 1])
    assert max(needed.values()) > len(PILOT_SEEDS)  # the pilot falls short somewhere


# -- d: bad options ----------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("args, words", [
    (["--margin", "0"], ["--margin", "'0'", "must be positive and finite"]),
    (["--margin", "abc"], ["--margin", "'abc' is neither a number nor a percentage such as 5%"]),
    (["--plan", "-3"], ["--plan", "'-3'", "effect must be positive and finite"]),
    (["--test", "z"], ["--test", "'z' is not one of paired-t|wilcoxon"]),
    (["--family", "x"], ["--family", "'x' is not one of metric|all"]),
], ids=["margin-0", "margin-abc", "plan-negative", "test-z", "family-x"])
def test_bad_options_exit_2_naming_the_option_and_the_rule(pilot, tmp_path, args, words):
    runs_dir, ids = pilot
    out = run_cli("compare", *ids, *args, "--csv", str(tmp_path / "c.csv"), "--png", str(tmp_path / "c.png"),
                  runs_dir=runs_dir)
    assert out.returncode == 2, out.stderr
    message = " ".join(out.stderr.split())
    for word in words:
        assert word in message, (word, out.stderr)
    assert "Traceback" not in out.stderr and out.stdout == "" and list(tmp_path.iterdir()) == []


# -- e: a sweep's declared analysis ------------------------------------------------------------
SWEEP_ID = "sweep-20260101-000000-analysis"
SWEEP_SEEDS = 8
ANALYSIS = {"baseline": "soft-a", "metric": "auc", "primary_test": "wilcoxon", "margin": "2%", "family": "all"}
SWEEP_GRID = {
    "description": "three strategies with a declared analysis, for tests",
    "base": "pendulum-uniform",
    "seeds": SWEEP_SEEDS,
    "set": {"train.steps": 12 * 200, "train.episodes": None, "buffer.size": 5000},
    "axes": [{"field": "buffer.strategy",
              "values": [{"kind": "uniform"}, {"kind": "softmax", "beta": 0.5}, {"kind": "softmax", "beta": 2.0}],
              "labels": ["uniform", "soft-a", "soft-b"]}],
    "analysis": ANALYSIS,
}
_sweep_rng = np.random.default_rng(11)
_SWEEP_LEVEL = -1000 + _sweep_rng.normal(0, 50, SWEEP_SEEDS)
# The run's level: soft-a (the declared baseline), uniform 0.5 above it (within 2% of ~1,000),
# soft-b 100 above; each episode 3 more than the last, so final and AUC differ.
SWEEP_LEVELS = {"soft-a": _SWEEP_LEVEL + _sweep_rng.normal(0, 1, SWEEP_SEEDS),
                "uniform": _SWEEP_LEVEL + 0.5 + _sweep_rng.normal(0, 0.3, SWEEP_SEEDS),
                "soft-b": _SWEEP_LEVEL + 100 + _sweep_rng.normal(0, 2, SWEEP_SEEDS)}
SWEEP_METRICS = {"final": {n: v + 3 * np.arange(3, 13).mean() for n, v in SWEEP_LEVELS.items()},
                 "auc": {n: v + 3 * np.arange(1, 13).mean() for n, v in SWEEP_LEVELS.items()}}


def make_analysis_sweep(runs_dir):
    """The sweep as the driver writes one (as sweep_helpers.make_sweep does), every trial finished."""
    with RunStore(runs_dir) as store, mock.patch("app.sweeps.records.new_sweep_id", return_value=SWEEP_ID):
        records = SweepRecords(store)
        grid = parse_grid(SWEEP_GRID)
        assert json.loads(grid_to_json(grid))["analysis"]["margin"] == "2%"
        records.create("tests/analysis.toml", grid_to_json(grid), trials(grid))
        for t in records.trials(SWEEP_ID):
            store.set_status(t.run_id, "running")
            level = SWEEP_LEVELS[t.configuration][t.seed]
            for ep in range(1, 13):
                store.record(t.run_id, Episode(ep, ep * 200, float(level + 3 * ep), 200, {"all": ep * 200}, None, 1.0))
            store.record(t.run_id, Finished("finished", 12 * 200, 12))


@pytest.mark.slow
def test_a_sweep_is_judged_by_its_declared_analysis_unless_a_flag_says_otherwise(tmp_path):
    runs_dir = tmp_path / "runs"
    make_analysis_sweep(runs_dir)
    out = run_cli("compare", SWEEP_ID, "--json", runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    records = [json.loads(line) for line in out.stdout.splitlines()]
    # Declared: soft-a the baseline (not the only uniform one), AUC first, the signed-rank test,
    # a margin of 2% of the baseline's mean, Holm over all four comparisons.
    assert records[0]["metric"] == "auc" and {r["baseline"] for r in records} == {"soft-a"}
    by = by_key(records)
    for metric in ("auc", "final"):
        margin = 0.02 * abs(np.mean(SWEEP_METRICS[metric]["soft-a"]))
        for name, verdict in (("uniform", "equivalent"), ("soft-b", "better")):
            r = by[name, metric]
            x, y = SWEEP_METRICS[metric][name], SWEEP_METRICS[metric]["soft-a"]
            assert (r["test"], r["interval"], r["design"]) == ("wilcoxon", "Hodges-Lehmann exact", "paired")
            assert (r["family"], r["family_size"]) == ("all comparisons with soft-a", 4)
            assert r["margin"] == pytest.approx(margin)
            assert r["p"] == pytest.approx(scipy_stats.wilcoxon(x, y).pvalue)
            assert r["p_equivalence"] == pytest.approx(tost_wilcoxon(x - y, margin))
            assert r["verdict"] == verdict, r

    # Flags over the declarations, each of them.
    out = run_cli("compare", SWEEP_ID, "--json", "--baseline", "uniform", "--metric", "final", "--test", "paired-t",
                  "--margin", "1", "--family", "metric", runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    records = [json.loads(line) for line in out.stdout.splitlines()]
    assert records[0]["metric"] == "final" and {r["baseline"] for r in records} == {"uniform"}
    r = by_key(records)["soft-a", "final"]
    x, y = SWEEP_METRICS["final"]["soft-a"], SWEEP_METRICS["final"]["uniform"]
    assert (r["test"], r["interval"], r["margin"]) == ("paired-t", "paired t", 1.0)
    assert (r["family"], r["family_size"]) == ("final vs uniform", 2)
    assert r["p"] == pytest.approx(scipy_stats.ttest_rel(x, y).pvalue)
    assert r["p_equivalence"] == pytest.approx(tost_t(x - y, 1.0))


# -- f: below 5 pairs, the differences themselves ----------------------------------------------
@pytest.mark.slow
def test_below_five_pairs_the_table_shows_each_seeds_difference_and_the_t_interval(pilot):
    runs_dir, ids = pilot
    out = run_wide("compare", *ids, runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    header = next(line for line in lines if line.lstrip().startswith("configuration"))
    assert header.split()[-2:] == ["per", "seed"]
    for name in (BETTER, WORSE):
        line = next(line for line in lines if line.lstrip().startswith(name))
        x, y = PILOT[name], PILOT[BASELINE]
        d = x - y
        mean_ci = scipy_stats.ttest_1samp(x, 0).confidence_interval()
        diff_ci = scipy_stats.ttest_rel(x, y).confidence_interval()
        assert f"{np.mean(x):.1f} [{mean_ci.low:.1f}, {mean_ci.high:.1f}]" in line, line
        assert f"{np.mean(d):.1f} [{diff_ci.low:.1f}, {diff_ci.high:.1f}]" in line, line
        assert line.rstrip().endswith(" ".join(f"{v:.1f}" for v in d)), line  # in seed order
    caption = " ".join(out.stdout.split())
    assert "paired t: the mean of the per-seed differences with its t interval" in caption
    assert "Δ [95% CI]: against the baseline" in caption and "bootstrap" not in caption.split("Δ [95% CI]: ")[1]
    assert "mean [95% CI]: Student t interval over runs" in caption
