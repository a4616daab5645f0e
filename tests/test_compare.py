"""``ddpg-tui compare`` on a store of fixed synthetic curves, checked against hand computations."""

import csv
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import CLI, ROOT, run_cli
from PIL import Image
from scipy import stats as scipy_stats

from app.compare import compare_groups, groups_from_runs
from app.store import RunStore
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Episode, Finished

UNIFORM, SOFTMAX = "uniform · buffer 1M", "softmax beta=1 · buffer 1M"

# Baseline: 3 runs of return(e) = -100 + 2e + c over episodes e = 0..11.
UNIFORM_OFFSETS = [0, 30, -6]
# Softmax: 4 runs (so the IQM drops one from each end) of -80 + 3e + d; the last run has two
# more episodes of +1000, which the comparison must cut off (common length 12).
SOFTMAX_OFFSETS = [0, 4, -4, 20]

# By hand. Final = mean of the last 10 (e = 2..11): mean(2e) = 13, mean(3e) = 19.5.
# AUC = mean of all 12 (e = 0..11): mean(2e) = 11, mean(3e) = 16.5.
UNIFORM_FINAL = [-87.0, -57.0, -93.0]           # mean -79.0; n = 3 so IQM = mean
UNIFORM_AUC = [-89.0, -59.0, -95.0]             # mean -81.0
SOFTMAX_FINAL = [-60.5, -56.5, -64.5, -40.5]    # mean -55.5; IQM mean(-60.5, -56.5) = -58.5
SOFTMAX_AUC = [-63.5, -59.5, -67.5, -43.5]      # mean -58.5; IQM mean(-63.5, -59.5) = -61.5
# P(improvement), final: vs -87 and -93 all 4 softmax runs win (8), vs -57 only -56.5 and
# -40.5 do (2): 10/12. AUC: vs -59 only -43.5 wins (1), vs -89 and -95 all 4 (8): 9/12.
P_IMPROVEMENT = {"final": 10 / 12, "auc": 9 / 12}


def _record_curve(store, config, returns, status="finished"):
    run_id = store.create_run(config)
    for episode, value in enumerate(returns, start=1):
        store.record(run_id, Episode(episode, episode * 200, float(value), 200, {"all": episode * 200}, None, 1.0))
    if status == "finished":
        store.record(run_id, Finished("finished", len(returns) * 200, len(returns)))
    return run_id


def _config(strategy, seed, **extra):
    return RunConfig.model_validate({"buffer": {"strategy": strategy}, "train": {"seed": seed}, **extra})


@pytest.fixture(scope="module")
def store_runs(tmp_path_factory):
    runs_dir = tmp_path_factory.mktemp("compare") / "runs"
    ids = {"uniform": [], "softmax": []}
    with RunStore(runs_dir) as store:
        for seed, c in enumerate(UNIFORM_OFFSETS):
            ids["uniform"].append(_record_curve(store, _config({"kind": "uniform"}, seed),
                                                [-100 + 2 * e + c for e in range(12)]))
        for seed, d in enumerate(SOFTMAX_OFFSETS):
            extra = [1000, 1000] if seed == 3 else []
            config = _config({"kind": "softmax"}, seed, description=f"a note that differs per run {seed}")
            ids["softmax"].append(_record_curve(store, config, [-80 + 3 * e + d for e in range(12)] + extra))
        ids["short"] = [_record_curve(store, _config({"kind": "uniform"}, 9), [-1.0] * 5, status="running")]
    return runs_dir, ids


def t_ci(values):
    """The Student t interval of the mean over runs, from scipy."""
    return tuple(scipy_stats.ttest_1samp(values, 0).confidence_interval())


def welch_ci(x, y):
    return tuple(scipy_stats.ttest_ind(x, y, equal_var=False).confidence_interval())


def run_wide(*args, runs_dir, columns=250):
    """The installed console script as run_cli runs it, on a terminal wide enough that no cell
    of the table wraps (at run_cli's 120 columns rich wraps "mean [95% CI]" over two lines)."""
    env = {**os.environ, "COLUMNS": str(columns), "DDPG_TUI_RUNS_DIR": str(runs_dir)}
    return subprocess.run([CLI, *args], capture_output=True, text=True, timeout=300, env=env)


def _welch_by_hand(x, y):
    n, m = len(x), len(y)
    vx = sum((v - sum(x) / n) ** 2 for v in x) / (n - 1) / n
    vy = sum((v - sum(y) / m) ** 2 for v in y) / (m - 1) / m
    t = (sum(x) / n - sum(y) / m) / math.sqrt(vx + vy)
    df = (vx + vy) ** 2 / (vx**2 / (n - 1) + vy**2 / (m - 1))
    return t, df


def test_compare_in_process_matches_the_hand_computation(store_runs):
    runs_dir, ids = store_runs
    with RunStore(runs_dir) as store:
        groups = groups_from_runs(store, ids["uniform"] + ids["softmax"])
        assert groups == {UNIFORM: ids["uniform"], SOFTMAX: ids["softmax"]}  # descriptions ignored
        comparison = compare_groups(store, groups)
    assert comparison.baseline == UNIFORM and comparison.episodes == 12
    assert comparison.curves[SOFTMAX].shape == (4, 12)
    uniform, softmax = comparison.rows
    assert uniform.final.values == tuple(UNIFORM_FINAL) and uniform.auc.values == tuple(UNIFORM_AUC)
    assert softmax.final.values == tuple(SOFTMAX_FINAL) and softmax.auc.values == tuple(SOFTMAX_AUC)
    assert (uniform.final.mean, uniform.final.iqm, uniform.auc.mean, uniform.auc.iqm) == (-79, -79, -81, -81)
    assert (softmax.final.mean, softmax.final.iqm, softmax.auc.mean, softmax.auc.iqm) == (-55.5, -58.5, -58.5, -61.5)
    assert uniform.final_vs_baseline is None
    assert softmax.final_vs_baseline.p_improvement == pytest.approx(10 / 12)
    assert softmax.auc_vs_baseline.p_improvement == pytest.approx(9 / 12)
    # Softmax has a seed (3) the baseline lacks: independent runs, Welch's test and interval.
    versus = softmax.final_vs_baseline
    assert (versus.design, versus.test, versus.interval, versus.other) == ("independent", "welch", "Welch t", None)
    t, df = _welch_by_hand(SOFTMAX_FINAL, UNIFORM_FINAL)
    assert (versus.primary.statistic, versus.primary.df) == pytest.approx((t, df))
    assert versus.diff_mean == pytest.approx(-55.5 - -79.0)
    assert versus.diff_ci == pytest.approx(welch_ci(SOFTMAX_FINAL, UNIFORM_FINAL))
    assert versus.p == pytest.approx(scipy_stats.ttest_ind(SOFTMAX_FINAL, UNIFORM_FINAL, equal_var=False).pvalue)
    # Each metric is its own Holm family of one comparison: Holm's p is the p itself.
    assert (versus.family, versus.family_size, versus.p_holm) == (f"final vs {UNIFORM}", 1, pytest.approx(versus.p))
    assert comparison.families == {f"final vs {UNIFORM}": 1, f"auc vs {UNIFORM}": 1}
    for row, finals in ((uniform, UNIFORM_FINAL), (softmax, SOFTMAX_FINAL)):
        assert row.final.mean_ci == pytest.approx(t_ci(finals))
        assert math.isnan(row.final.iqm_ci[0])  # no bootstrap interval below 10 runs


def test_configurations_differing_beyond_strategy_and_buffer_are_told_apart(tmp_path):
    with RunStore(tmp_path) as store:
        a = _record_curve(store, _config({"kind": "uniform"}, 0), range(10))
        b = _record_curve(store, _config({"kind": "uniform"}, 1, agent={"tau": 0.01}), range(10))
        c = _record_curve(store, _config({"kind": "uniform"}, 2), range(10))
        groups = groups_from_runs(store, [a, b, c])
    assert groups == {f"{UNIFORM} · agent.tau=0.005": [a, c], f"{UNIFORM} · agent.tau=0.01": [b]}


@pytest.mark.slow
def test_cli_table_csv_and_png(store_runs, tmp_path):
    runs_dir, ids = store_runs
    csv_path, png_path = tmp_path / "out" / "compare.csv", tmp_path / "compare.png"
    out = run_wide("compare", *ids["uniform"], *ids["softmax"], "--csv", str(csv_path), "--png", str(png_path),
                   runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    assert "curves cut to 12 episodes" in out.stderr
    lines = out.stdout.splitlines()
    assert "2 configurations · 12 episodes per run · baseline: uniform · buffer 1M" in out.stdout

    def row(name, metric):
        return next(line for line in lines if name in line and metric in line) if name else \
            next(line for line in lines if line.strip().startswith(metric))

    final_p = scipy_stats.ttest_ind(SOFTMAX_FINAL, UNIFORM_FINAL, equal_var=False).pvalue
    auc_p = scipy_stats.ttest_ind(SOFTMAX_AUC, UNIFORM_AUC, equal_var=False).pvalue
    assert 0.05 < final_p < 1 and 0.05 < auc_p < 1
    ci = lambda low_high: "[{:.1f}, {:.1f}]".format(*low_high)  # noqa: E731
    # A Holm family of one comparison per metric: Holm's p is the p, and no difference at 0.05.
    expected = {
        (UNIFORM, "final"): ["3", f"-79.0 {ci(t_ci(UNIFORM_FINAL))}", "-79.0", "baseline"],
        (None, "AUC"): [f"-81.0 {ci(t_ci(UNIFORM_AUC))}", "baseline"],
        (SOFTMAX, "final"): ["4", f"-55.5 {ci(t_ci(SOFTMAX_FINAL))}", "-58.5",
                             f"23.5 {ci(welch_ci(SOFTMAX_FINAL, UNIFORM_FINAL))}", f"{final_p:.3f}  {final_p:.3f}",
                             "no difference detected"],
    }
    for (name, metric), cells in expected.items():
        line = row(name, metric)
        for cell in cells:
            assert cell in line, (cell, line)
    softmax_auc = lines[lines.index(row(SOFTMAX, "final")) + 1]
    for cell in (f"-58.5 {ci(t_ci(SOFTMAX_AUC))}", "-61.5", f"22.5 {ci(welch_ci(SOFTMAX_AUC, UNIFORM_AUC))}",
                 f"{auc_p:.3f}  {auc_p:.3f}", "no difference detected"):
        assert cell in softmax_auc, (cell, softmax_auc)
    header = next(line for line in lines if "configuration" in line and "metric" in line)
    assert header.split()[2:] == ["runs", "mean", "[95%", "CI]", "IQM", "Δ", "[95%", "CI]", "p", "Holm", "MDE", "verdict"]
    caption = " ".join(out.stdout.split())
    for words in ("mean [95% CI]: Student t interval over runs", "Welch t: the difference of the two means",
                  "p: the primary test, declared before the data: Welch's t test",
                  f"final vs {UNIFORM} (1 comparison); auc vs {UNIFORM} (1 comparison)"):
        assert words in caption, words
    assert "bootstrap interval, from 10 runs on" in caption and "per seed" not in header

    with open(csv_path, newline="", encoding="utf-8") as f:
        records = {(r["configuration"], r["metric"]): r for r in csv.DictReader(f)}
    assert set(records) == {(UNIFORM, "final"), (UNIFORM, "auc"), (SOFTMAX, "final"), (SOFTMAX, "auc")}
    for (name, metric), values, iqm in (((UNIFORM, "final"), UNIFORM_FINAL, -79.0), ((UNIFORM, "auc"), UNIFORM_AUC, -81.0),
                                        ((SOFTMAX, "final"), SOFTMAX_FINAL, -58.5), ((SOFTMAX, "auc"), SOFTMAX_AUC, -61.5)):
        r = records[name, metric]
        assert [float(v) for v in r["values"].split()] == values
        assert float(r["mean"]) == pytest.approx(sum(values) / len(values))
        assert float(r["iqm"]) == pytest.approx(iqm)
        assert (float(r["mean_ci_low"]), float(r["mean_ci_high"])) == pytest.approx(t_ci(values))
        assert (r["mean_interval"], r["iqm_interval"], r["iqm_ci_low"], r["iqm_ci_high"]) == ("t", "BCa bootstrap", "", "")
        assert (r["episodes"], r["baseline"], r["resamples"], r["seed"]) == ("12", UNIFORM, "10000", "0")
        assert r["run_ids"].split() == ids["uniform" if name == UNIFORM else "softmax"]
    base = records[UNIFORM, "final"]
    assert base["p_improvement"] == base["p"] == base["test"] == base["verdict"] == base["diff_ci_low"] == ""
    assert float(records[SOFTMAX, "final"]["p_improvement"]) == pytest.approx(P_IMPROVEMENT["final"])
    assert float(records[SOFTMAX, "auc"]["p_improvement"]) == pytest.approx(P_IMPROVEMENT["auc"])
    for metric, x, y, p in (("final", SOFTMAX_FINAL, UNIFORM_FINAL, final_p), ("auc", SOFTMAX_AUC, UNIFORM_AUC, auc_p)):
        r = records[SOFTMAX, metric]
        assert (r["design"], r["n_pairs"], r["test"], r["interval"], r["diff_estimator"], r["other_test"], r["other_p"]) \
            == ("independent", "0", "welch", "Welch t", "difference of means", "", "")
        assert float(r["p"]) == pytest.approx(p) and float(r["p_holm"]) == pytest.approx(p)
        assert float(r["diff"]) == pytest.approx(np.mean(x) - np.mean(y))
        assert (float(r["diff_ci_low"]), float(r["diff_ci_high"])) == pytest.approx(welch_ci(x, y))
        assert (r["family"], r["family_size"], r["verdict"]) == (f"{metric} vs {UNIFORM}", "1", "no difference detected")
        assert r["margin"] == r["p_equivalence"] == r["differences"] == r["wins"] == ""

    data = png_path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    with Image.open(png_path) as image:
        check_figure(np.asarray(image.convert("RGB")).astype(int))


def check_figure(pixels: np.ndarray) -> None:
    """The PNG shows what its data says: each configuration's colour (matplotlib's tab10, in
    the table's order) in the curves and, beside them, in the panel of final-return means with
    their t intervals; softmax's curve above uniform's all along, and its mean to the right of
    uniform's."""
    import matplotlib

    uniform, softmax = (np.abs(pixels - np.round(np.array(matplotlib.colormaps["tab10"](i)[:3]) * 255)).sum(-1) <= 3
                        for i in range(2))
    columns = np.flatnonzero((uniform | softmax).any(axis=0))
    gap = np.diff(columns).argmax()  # between the curves and the panel beside them
    curves, panel = slice(None, columns[gap] + 1), slice(columns[gap + 1], None)
    assert columns[gap] - columns[0] > 0.4 * pixels.shape[1]  # the curves span the episodes
    for mask in (uniform, softmax):
        assert mask[:, curves].sum() > 500 and mask[:, panel].sum() > 50
    mean_row = lambda mask: (mask * np.arange(len(mask))[:, None]).sum(0) / np.maximum(mask.sum(0), 1)  # noqa: E731
    both = uniform[:, curves].any(0) & softmax[:, curves].any(0)
    above = mean_row(softmax[:, curves])[both] < mean_row(uniform[:, curves])[both]
    assert both.sum() > 200 and above.mean() > 0.9  # softmax's returns are the higher
    # Each mean is a dot on its t interval's line, the column where its colour is tallest:
    # softmax's -55.5 right of uniform's -79.0.
    dot = lambda mask: mask[:, panel].sum(0).argmax()  # noqa: E731
    assert dot(softmax) > dot(uniform)


@pytest.mark.slow
def test_cli_json_and_a_chosen_baseline(store_runs):
    runs_dir, ids = store_runs
    out = run_cli("compare", *ids["uniform"], *ids["softmax"], "--json", "--baseline", "softmax", "--seed", "3",
                  runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    records = [json.loads(line) for line in out.stdout.splitlines()]
    assert [(r["configuration"], r["metric"]) for r in records] == [
        (UNIFORM, "final"), (UNIFORM, "auc"), (SOFTMAX, "final"), (SOFTMAX, "auc")]
    assert all(r["baseline"] == SOFTMAX and r["seed"] == 3 for r in records)
    assert records[0]["p_improvement"] == pytest.approx(1 - P_IMPROVEMENT["final"])  # no ties: P(Y>X) = 1 - P(X>Y)
    assert records[2]["p_improvement"] is None
    # The seed is the IQM's bootstrap's (none below 10 runs): the mean's t interval has none.
    assert (records[0]["mean_ci_low"], records[0]["mean_ci_high"]) == pytest.approx(t_ci(UNIFORM_FINAL))
    assert records[0]["iqm_ci_low"] is None
    # Against softmax, uniform's difference is Welch's the other way round.
    assert (records[0]["diff_ci_low"], records[0]["diff_ci_high"]) == pytest.approx(welch_ci(UNIFORM_FINAL, SOFTMAX_FINAL))
    assert records[0]["family"] == f"final vs {SOFTMAX}"


@pytest.mark.slow
@pytest.mark.parametrize("case, message", [
    ("unknown", "no run 'no-such-run'"),
    ("baseline", "--baseline: 'sofmax' is not a configuration"),
    ("short", "5 episodes; compare needs at least 10 per run"),
    ("twice", "is given twice"),
    ("csv_under_a_file", "--csv: cannot create"),
])
def test_cli_bad_input_exits_2_and_writes_nothing(store_runs, tmp_path, case, message):
    runs_dir, ids = store_runs
    targets = [*ids["uniform"], *ids["softmax"]]
    args = {"unknown": [*targets, "no-such-run"], "baseline": [*targets, "--baseline", "sofmax"],
            "short": [*targets, *ids["short"]], "twice": [*targets, ids["uniform"][0]],
            "csv_under_a_file": targets}[case]
    (tmp_path / "a-file").write_text("")
    csv_path = tmp_path / ("a-file" if case == "csv_under_a_file" else "out") / "compare.csv"
    png_path = tmp_path / "compare.png"
    out = run_cli("compare", *args, "--csv", str(csv_path), "--png", str(png_path), runs_dir=runs_dir)
    assert out.returncode == 2, out.stderr
    assert message in out.stderr
    assert "Traceback" not in out.stderr and out.stdout == ""
    if case == "baseline":
        assert UNIFORM in out.stderr and SOFTMAX in out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


@pytest.mark.slow
def test_png_without_matplotlib_exits_2_with_the_install_hint(store_runs, tmp_path):
    runs_dir, ids = store_runs
    csv_path, png_path = tmp_path / "c.csv", tmp_path / "c.png"
    script = ("import sys; sys.modules['matplotlib'] = None; from app.cli import entry; "
              f"sys.argv = ['ddpg-tui', 'compare', *{ids['uniform']!r}, '--runs-dir', {str(runs_dir)!r}, "
              f"'--csv', {str(csv_path)!r}, '--png', {str(png_path)!r}]; entry()")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 2, out.stderr
    assert "pip install 'ddpg-tui[plots]'" in out.stderr and "--png" in out.stderr
    assert not csv_path.exists() and not png_path.exists()
