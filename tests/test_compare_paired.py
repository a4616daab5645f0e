"""``ddpg-tui compare`` on runs paired by seed: the design it picks, its p-values against
scipy on the same numbers, Holm across configurations, the fields of --json and --csv and
--metric eval; then a real small sweep, trained and compared."""

import csv
import json

import numpy as np
import pytest
from conftest import TINY, run_cli
from scipy import stats as scipy_stats
from sweep_helpers import PLAN, SWEEP_ID, make_sweep
from test_sweep import SMALL_GRID  # seeds 0 and 1 of uniform and softmax

from app import stats
from app.compare import compare_groups, groups_from_runs
from app.store import RunStore
from app.verdicts import seed_partners
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Episode, Eval, Finished

UNIFORM, SOFTMAX = "uniform · buffer 1M", "softmax beta=1 · buffer 1M"
STRATIFIED = "stratified x=-0.5 ratio=0.5 · buffer 1M"
SEEDS = 6
# Every seed has its own level, shared by the configurations (sd 100); softmax sits 6 above
# the baseline, stratified 1 below, each with its own small noise (sd 2) per run.
rng = np.random.default_rng(42)
PER_SEED = rng.normal(0.0, 100.0, SEEDS)
SHIFTS = {UNIFORM: 0.0, SOFTMAX: 6.0, STRATIFIED: -1.0}
FINAL = {name: PER_SEED + shift + rng.normal(0.0, 2.0, SEEDS) for name, shift in SHIFTS.items()}
EVAL = {name: values + 20.0 for name, values in FINAL.items()}  # the last evaluation, noise-free
STRATEGIES = {UNIFORM: {"kind": "uniform"}, SOFTMAX: {"kind": "softmax"},
              STRATIFIED: {"kind": "stratified", "x": -0.5, "ratio": 0.5}}


def _record(store, strategy, seed, final, last_eval=None):
    """12 flat episodes at ``final`` (so final = AUC = ``final``), evaluations at episodes 6 and 12."""
    config = RunConfig.model_validate({"buffer": {"strategy": strategy}, "train": {"seed": seed}})
    run_id = store.create_run(config)
    for episode in range(1, 13):
        store.record(run_id, Episode(episode, episode * 200, float(final), 200, {"all": episode * 200}, None, 1.0))
        if last_eval is not None and episode % 6 == 0:
            value = float(last_eval) if episode == 12 else -9999.0
            store.record(run_id, Eval(step=episode * 200, episode=episode, mean_return=value, std_return=0.0,
                                      q_estimate=0.0, discounted_return=0.0, returns=(value,)))
    store.record(run_id, Finished("finished", 12 * 200, 12))
    return run_id


@pytest.fixture(scope="module")
def paired_store(tmp_path_factory):
    runs_dir = tmp_path_factory.mktemp("paired") / "runs"
    ids = {}
    with RunStore(runs_dir) as store:
        for name, strategy in STRATEGIES.items():
            ids[name] = [_record(store, strategy, s, FINAL[name][s], EVAL[name][s]) for s in range(SEEDS)]
        ids["stratified-no-seed-5"] = ids[STRATIFIED][:-1]
        ids["no-eval"] = [_record(store, {"kind": "softmax", "beta": 2.0}, s, -100.0) for s in range(SEEDS)]
    return runs_dir, ids


def _against_scipy(versus, x, y):
    """A paired row by the default primary test, the paired t test, with the Wilcoxon
    signed-rank test beside it; the share of seeds won with its Clopper-Pearson interval."""
    assert (versus.design, versus.test, versus.interval, versus.n_pairs) == ("paired", "paired-t", "paired t", len(x))
    assert versus.differences == pytest.approx(list(x - y))
    t_rel = scipy_stats.ttest_rel(x, y)
    assert versus.diff_mean == pytest.approx(np.mean(x - y))
    assert versus.diff_ci == pytest.approx(tuple(t_rel.confidence_interval()))
    assert (versus.p, versus.primary.statistic, versus.primary.df) == pytest.approx(
        (t_rel.pvalue, t_rel.statistic, len(x) - 1))
    assert versus.other.test == "wilcoxon" and versus.other.p == pytest.approx(scipy_stats.wilcoxon(x, y).pvalue)
    assert versus.tests_disagree == ((t_rel.pvalue < 0.05) != (scipy_stats.wilcoxon(x, y).pvalue < 0.05))
    wins = int(np.sum(x > y))
    assert versus.wins == wins and versus.p_improvement == pytest.approx(wins / len(x))
    exact = scipy_stats.binomtest(wins, len(x)).proportion_ci(0.95, method="exact")
    assert versus.p_improvement_ci == pytest.approx((exact.low, exact.high))


def test_seed_partners_pair_only_the_same_seeds_each_once():
    assert seed_partners([2, 0, 1], [0, 1, 2]) == [2, 0, 1]
    assert seed_partners([0, 1], [0, 1, 2]) is None  # the baseline's seed 2 would be left out
    assert seed_partners([0, 1, 2], [0, 1]) is None
    assert seed_partners([0, 0, 1], [0, 1, 1]) is None


def test_runs_sharing_seeds_are_paired_and_match_scipy(paired_store):
    runs_dir, ids = paired_store
    with RunStore(runs_dir) as store:
        groups = groups_from_runs(store, ids[UNIFORM] + ids[SOFTMAX] + ids[STRATIFIED])
        comparison = compare_groups(store, groups)
    assert comparison.baseline == UNIFORM and comparison.metrics == ("final", "auc")
    rows = {r.name: r for r in comparison.rows}
    assert rows[UNIFORM].final_vs_baseline is None
    for name in (SOFTMAX, STRATIFIED):
        _against_scipy(rows[name].final_vs_baseline, FINAL[name], FINAL[UNIFORM])
    softmax = rows[SOFTMAX].final_vs_baseline
    # The seeds' spread hides softmax's shift from Welch; its pairs show it, to both tests.
    assert softmax.p < 0.05 and softmax.other.p < 0.05
    assert scipy_stats.ttest_ind(FINAL[SOFTMAX], FINAL[UNIFORM], equal_var=False).pvalue > 0.5
    assert softmax.diff_ci[0] > 0 and softmax.verdict == "better"
    # Holm over the two configurations by hand: the smaller p doubled, the larger one kept,
    # but never below the doubled smaller one.
    p = {name: rows[name].final_vs_baseline.p for name in (SOFTMAX, STRATIFIED)}
    low, high = sorted(p, key=p.get)
    assert rows[low].final_vs_baseline.p_holm == pytest.approx(min(1, 2 * p[low]))
    assert rows[high].final_vs_baseline.p_holm == pytest.approx(max(min(1, 2 * p[low]), p[high]))


def test_a_configuration_missing_a_seed_is_compared_independently(paired_store):
    runs_dir, ids = paired_store
    with RunStore(runs_dir) as store:
        comparison = compare_groups(store, {UNIFORM: ids[UNIFORM], SOFTMAX: ids[SOFTMAX],
                                            STRATIFIED: ids["stratified-no-seed-5"]})
    rows = {r.name: r.final_vs_baseline for r in comparison.rows}
    assert rows[SOFTMAX].design == "paired"
    x, y = FINAL[STRATIFIED][:-1], FINAL[UNIFORM]
    assert (rows[STRATIFIED].design, rows[STRATIFIED].test, rows[STRATIFIED].n_pairs) == ("independent", "welch", 0)
    assert rows[STRATIFIED].p == pytest.approx(scipy_stats.ttest_ind(x, y, equal_var=False).pvalue)
    assert rows[STRATIFIED].diff_mean == pytest.approx(x.mean() - y.mean())
    assert rows[STRATIFIED].p_improvement == pytest.approx(stats.probability_of_improvement(x, y))
    welch_ci = scipy_stats.ttest_ind(x, y, equal_var=False).confidence_interval()
    assert rows[STRATIFIED].diff_ci == pytest.approx((welch_ci.low, welch_ci.high))
    assert (rows[STRATIFIED].interval, rows[STRATIFIED].other, rows[STRATIFIED].wins) == ("Welch t", None, 0)
    # A paired row and an independent one share one Holm family.
    assert rows[SOFTMAX].family == rows[STRATIFIED].family == f"final vs {UNIFORM}"
    assert rows[SOFTMAX].family_size == rows[STRATIFIED].family_size == 2
    assert [rows[n].p_holm for n in (SOFTMAX, STRATIFIED)] == pytest.approx(
        list(stats.holm([rows[SOFTMAX].p, rows[STRATIFIED].p])))


@pytest.mark.slow
def test_cli_json_csv_and_table_carry_the_design_and_metric_eval(paired_store, tmp_path):
    runs_dir, ids = paired_store
    targets = [*ids[UNIFORM], *ids[SOFTMAX], *ids[STRATIFIED]]
    csv_path = tmp_path / "compare.csv"
    out = run_cli("compare", *targets, "--json", "--metric", "eval", "--csv", str(csv_path), runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    lines = [json.loads(line) for line in out.stdout.splitlines()]
    assert [(r["configuration"], r["metric"]) for r in lines] == [
        (name, metric) for name in (UNIFORM, SOFTMAX, STRATIFIED) for metric in ("eval", "final", "auc")]
    records = {(r["configuration"], r["metric"]): r for r in lines}
    base = records[UNIFORM, "eval"]
    assert base["values"] == pytest.approx(list(EVAL[UNIFORM]))  # the last evaluation, not the earlier one
    assert (base["design"], base["test"], base["n_pairs"], base["p"], base["p_holm"]) == (None,) * 5
    p_eval = {}
    for name in (SOFTMAX, STRATIFIED):
        for metric, values in (("eval", EVAL), ("final", FINAL), ("auc", FINAL)):
            r = records[name, metric]
            x, y = values[name], values[UNIFORM]
            assert (r["design"], r["test"], r["n_pairs"], r["interval"]) == ("paired", "paired-t", SEEDS, "paired t")
            t_rel = scipy_stats.ttest_rel(x, y)
            assert r["p"] == pytest.approx(t_rel.pvalue)
            assert (r["other_test"], r["other_p"]) == ("wilcoxon", pytest.approx(scipy_stats.wilcoxon(x, y).pvalue))
            assert r["diff"] == pytest.approx(np.mean(x - y))
            assert r["diff_estimator"] == "mean of per-seed differences"
            assert (r["diff_ci_low"], r["diff_ci_high"]) == pytest.approx(tuple(t_rel.confidence_interval()))
            assert r["differences"] == pytest.approx(list(x - y)) and r["wins"] == int(np.sum(x > y))
            assert (r["family"], r["family_size"]) == (f"{metric} vs {UNIFORM}", 2)
        p_eval[name] = records[name, "eval"]["p"]
    holm = stats.holm([p_eval[SOFTMAX], p_eval[STRATIFIED]])
    assert [records[n, "eval"]["p_holm"] for n in (SOFTMAX, STRATIFIED)] == pytest.approx(list(holm))

    with open(csv_path, newline="", encoding="utf-8") as f:
        rows = {(r["configuration"], r["metric"]): r for r in csv.DictReader(f)}
    assert rows.keys() == records.keys()
    for key, r in rows.items():
        for field in ("design", "n_pairs", "diff", "diff_ci_low", "diff_ci_high", "test", "interval", "p", "p_holm",
                      "other_test", "other_p", "family", "family_size", "verdict", "wins"):
            expected = records[key][field]
            if isinstance(expected, float):
                assert float(r[field]) == pytest.approx(expected), (key, field)
            else:
                assert r[field] == ("" if expected is None else str(expected)), (key, field)

    table = run_cli("compare", *targets, runs_dir=runs_dir)
    assert table.returncode == 0, table.stderr
    text = " ".join(table.stdout.split())
    assert "design: paired by seed" in text and "p: the primary test, declared before the data: paired t test" in text
    assert "p W: the Wilcoxon signed-rank test beside it, a robustness check" in text
    header = next(line for line in table.stdout.splitlines() if "configuration" in line and "metric" in line)
    assert all(column in header.split() for column in ("p", "W", "Holm", "MDE", "verdict"))
    assert "TOST" not in header and "per seed" not in header  # no margin; 6 pairs


@pytest.mark.slow
def test_metric_eval_without_evaluations_exits_2(paired_store):
    runs_dir, ids = paired_store
    out = run_cli("compare", *ids[UNIFORM], *ids["no-eval"], "--metric", "eval", runs_dir=runs_dir)
    assert out.returncode == 2 and "no evaluation recorded" in out.stderr and out.stdout == ""
    bad = run_cli("compare", *ids[UNIFORM], "--metric", "median", runs_dir=runs_dir)
    assert bad.returncode == 2 and "--metric" in bad.stderr


@pytest.mark.slow
def test_a_sweeps_trials_are_paired_once_every_seed_has_finished(tmp_path):
    everything = {t: ("finished", 20) for t in PLAN}
    for plan, design in ((PLAN, "independent"), (everything, "paired")):
        runs_dir = tmp_path / design
        make_sweep(runs_dir, plan)
        out = run_cli("compare", SWEEP_ID, "--json", runs_dir=runs_dir)
        assert out.returncode == 0, out.stderr
        softmax = [json.loads(line) for line in out.stdout.splitlines()][2]
        assert softmax["configuration"] == "softmax" and softmax["design"] == design
        assert softmax["n_pairs"] == (3 if design == "paired" else 0)


@pytest.mark.slow
def test_a_real_sweep_is_compared_paired_by_itself(tmp_path):
    runs_dir, grid = tmp_path / "runs", tmp_path / "small.toml"
    grid.write_text(SMALL_GRID)
    # 10 episodes, the fewest compare takes; updates only in the last one, evaluations at 1000 and 2000.
    short = ["--set", "train.warmup_steps=1800", "--set", "train.eval_every=1000"]
    done = run_cli("sweep", str(grid), "--steps", "2000", "--workers", "2", "--json", *TINY, *short,
                   runs_dir=runs_dir)
    assert done.returncode == 0, done.stderr
    sweep_id = json.loads(done.stdout.splitlines()[0])["sweep_id"]
    out = run_cli("compare", sweep_id, "--json", "--metric", "eval", runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    records = {(r["configuration"], r["metric"]): r for r in map(json.loads, out.stdout.splitlines())}
    softmax = records["softmax", "eval"]
    assert (softmax["design"], softmax["test"], softmax["n_pairs"]) == ("paired", "paired-t", 2)
    with RunStore(runs_dir) as store:
        last_eval = {run_id: store.evals(run_id)[-1]["mean_return"]
                     for r in records.values() for run_id in r["run_ids"]}
    for name in ("uniform", "softmax"):
        assert records[name, "eval"]["values"] == [last_eval[r] for r in records[name, "eval"]["run_ids"]]
    x, y = np.array(records["softmax", "eval"]["values"]), np.array(records["uniform", "eval"]["values"])
    assert softmax["diff"] == pytest.approx(np.mean(x - y))
    assert softmax["p"] == pytest.approx(scipy_stats.ttest_rel(x, y).pvalue, nan_ok=True)
