"""What ``ddpg-tui compare`` shows and writes: the terminal table, CSV and JSON lines with
every number, and the PNG laid out like the report's Figure 1."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any, Iterable

import numpy as np
from rich import box
from rich.table import Table
from rich.text import Text

from app import stats
from app.compare import FINAL_EPISODES, Comparison, require_matplotlib
from app.verdicts import SMALL_N, VersusBaseline
from ddpg.checkpoints.atomic import atomic_write


# -- the terminal table ------------------------------------------------------------------------
def decimals_for(comparison: Comparison) -> int:
    """One precision for the whole table, from the size of its returns: 0 decimals from 1,000
    on, 1 from 10 on, else 3 (so Pendulum's -1,234 and a return of 0.123 both read well)."""
    largest = max((abs(v) for r in comparison.rows for e in r.estimates.values()
                   for v in (e.mean, e.iqm, *e.mean_ci, *e.iqm_ci) if not math.isnan(v)), default=0.0)
    return 0 if largest >= 1000 else 1 if largest >= 10 else 3


def format_return(value: float, decimals: int) -> str:
    if math.isinf(value):
        return "+∞" if value > 0 else "−∞"
    return "–" if math.isnan(value) else f"{value:,.{decimals}f}"


def format_p(p: float) -> str:
    if math.isnan(p):
        return "–"
    return f"{p:.3f}" if p >= 0.001 else f"{p:.1e}"


def _with_interval(centre: str, ci: tuple[float, float], fmt) -> str:
    return centre if math.isnan(ci[0]) else f"{centre} [{fmt(ci[0])}, {fmt(ci[1])}]"


METRIC_LABELS = {"final": "final", "auc": "AUC", "eval": "eval", "distance": "distance",
                 "final-eval": "final policy", "best-eval": "best policy"}


def design_summary(comparison: Comparison) -> str:
    """The design named in the table's title: paired, independent, or both ("" with nothing
    set against the baseline)."""
    designs = {v.design for r in comparison.rows for v in r.against.values() if v is not None}
    if designs == {"paired"}:
        return " · design: paired by seed"
    if designs == {"independent"}:
        return " · design: independent runs"
    return " · design: paired by seed or independent, per row" if designs else ""


def _precision_summary(comparison: Comparison) -> str:
    precisions = {r.precision for r in comparison.rows}
    return f" · {precisions.pop()} products" if len(precisions) == 1 else ""


def _versus(comparison: Comparison) -> list[VersusBaseline]:
    return [v for r in comparison.rows for v in r.against.values() if v is not None]


INTERVAL_WORDS = {
    "paired t": "paired t: the mean of the per-seed differences with its t interval",
    "Hodges-Lehmann exact": "Hodges-Lehmann exact: the pseudo-median of the per-seed differences (not their mean) "
                            "with the interval that inverts the signed-rank test (unbounded where n is too small "
                            "for that test ever to reject)",
    "Hodges-Lehmann normal approx.": "Hodges-Lehmann normal approx.: the pseudo-median of the per-seed differences "
                                     "with the signed-rank test's interval, normal approximation",
    "Welch t": "Welch t: the difference of the two means with Welch's interval",
}
TEST_WORDS = {"paired-t": "paired t test", "wilcoxon": "Wilcoxon signed-rank test", "welch": "Welch's t test"}


def _caption(c: Comparison) -> str:
    versus = _versus(c)
    methods = list(dict.fromkeys(v.interval for v in versus))
    primaries = list(dict.fromkeys(v.test for v in versus))
    others = list(dict.fromkeys(v.other.test for v in versus if v.other is not None))
    parts = [
        f"final: mean of the last {FINAL_EPISODES} episode returns; AUC: mean of all {c.episodes}"
        + ("; eval: the run's last noise-free evaluation" if "eval" in c.metrics else "")
        + (f"; distance: mean x progress of the last {FINAL_EPISODES} episodes" if "distance" in c.metrics else "")
        + "".join(f"; {m}: the run's final evaluation of its {m.split('-')[0]} policy, on fresh env seeds"
                  for m in ("final-eval", "best-eval") if m in c.metrics),
        "mean [95% CI]: Student t interval over runs. IQM: interquartile mean over runs (its BCa bootstrap interval, "
        "from 10 runs on, is in --csv and --json)",
    ]
    if versus:
        parts += [
            "Δ [95% CI]: against the baseline, per comparison and unadjusted; " + "; ".join(INTERVAL_WORDS[m] for m in methods),
            "p: the primary test, declared before the data: " + ", ".join(TEST_WORDS[t] for t in primaries)
            + (f"; p {_short(others[0])}: the {TEST_WORDS[others[0]]} beside it, a robustness check "
               "(! where it and the primary test disagree at 0.05)" if others else ""),
            "Holm: p adjusted over its family, " + "; ".join(f"{name} ({size} comparison{'s' * (size != 1)})"
                                                            for name, size in c.families.items()),
        ]
        if c.options.margin is not None:
            parts.append(f"TOST: the two one-sided tests of equivalence within ±{_margin_text(c.options.margin)} "
                         "(each row's margin is in --csv and --json), Holm-adjusted over the same family")
        parts += [
            "MDE: the smallest true difference the primary test detects with 80% power at 0.05 / family size "
            "(Holm's strictest level), for this n and the observed spread",
            "verdict: better or worse where Holm < 0.05; equivalent where the TOST's Holm < 0.05; "
            "else no difference detected",
        ]
    return ". ".join(parts) + "."


def _short(test: str) -> str:
    return {"paired-t": "t", "wilcoxon": "W", "welch": "Welch"}[test]


def _margin_text(margin: tuple[float, bool]) -> str:
    amount, relative = margin
    return f"{amount * 100:g}% of the baseline's mean" if relative else f"{amount:g}"


WRAP_MIN_WIDTH = 9


def _differences(v: VersusBaseline, ret) -> str:
    return " ".join(ret(d) for d in v.differences) if v.design == "paired" and v.n_pairs < SMALL_N else ""


def render_table(comparison: Comparison) -> Table:
    """A row per configuration and metric: mean (with its t interval) and IQM over runs, and
    against the baseline the primary test's estimate with its own interval, its p and Holm p,
    the robustness test's p, the equivalence test where a margin is set, the MDE and the
    verdict; with fewer than 5 pairs, the per-seed differences themselves."""
    c = comparison
    decimals = decimals_for(c)
    ret = lambda v: format_return(v, decimals)  # noqa: E731
    versus = _versus(c)
    designs = {v.design for v in versus}
    mixed = len(designs) > 1
    others = [v.other for v in versus if v.other is not None]
    methods = {v.interval for v in versus}
    margin = c.options.margin is not None
    small = any(_differences(v, ret) for v in versus)
    table = Table(
        title=f"{len(c.rows)} configuration{'s' if len(c.rows) > 1 else ''} · {c.episodes} episodes per run"
              f" · baseline: {c.baseline}{design_summary(c)}{_precision_summary(c)}"
              + (f" · margin ±{_margin_text(c.options.margin)}" if margin else ""),
        caption=_caption(c),
        title_justify="left", caption_justify="left", box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True,
    )
    # Text columns wrap (down to WRAP_MIN_WIDTH) and numbers do not, so a narrow terminal folds
    # the names and intervals onto more lines instead of dropping whole columns.
    table.add_column("configuration", min_width=WRAP_MIN_WIDTH, overflow="fold")
    table.add_column("metric", no_wrap=True)
    headers = ["runs", "mean [95% CI]", "IQM", *(["design"] if mixed else []), *(["interval"] if len(methods) > 1 else []),
               "Δ [95% CI]", "p", *([f"p {_short(others[0].test)}"] if others else []), "Holm",
               *(["TOST Holm"] if margin else []), "MDE", "verdict", *(["per seed"] if small else [])]
    wrapping = ("mean [95% CI]", "Δ [95% CI]", "verdict", "per seed", "interval", "design")
    for header in headers:
        table.add_column(header, justify="right", no_wrap=header not in wrapping,
                         min_width=WRAP_MIN_WIDTH if header in wrapping else None)
    for row in c.rows:
        for metric in c.metrics:
            e, v = row.estimates[metric], row.against[metric]
            if v is None:
                cells = ["baseline", *[""] * (len(headers) - 4)]
            else:
                other = "" if v.other is None else format_p(v.other.p) + (" !" if v.tests_disagree else "")
                cells = [*([f"paired {v.n_pairs}" if v.design == "paired" else "indep."] if mixed else []),
                         *([v.interval] if len(methods) > 1 else []),
                         _with_interval(ret(v.diff_mean), v.diff_ci, ret),
                         format_p(v.p), *([other] if others else []), format_p(v.p_holm),
                         *([format_p(v.p_equivalence_holm)] if margin else []), ret(v.mde), v.verdict_text(),
                         *([_differences(v, ret)] if small else [])]
            first, last = metric == c.metrics[0], metric == c.metrics[-1]
            table.add_row(Text(row.name) if first else "", METRIC_LABELS[metric], str(row.n_runs) if first else "",
                          _with_interval(ret(e.mean), e.mean_ci, ret), ret(e.iqm), *cells, end_section=last)
    return table


# -- CSV and JSON: every number ------------------------------------------------------------------
CSV_COLUMNS = [
    "configuration", "metric", "runs", "episodes", "precision", "baseline",
    "mean", "mean_ci_low", "mean_ci_high", "mean_interval", "iqm", "iqm_ci_low", "iqm_ci_high", "iqm_interval",
    "design", "n_pairs", "test", "diff", "diff_estimator", "diff_ci_low", "diff_ci_high", "interval",
    "p", "family", "family_size", "p_holm", "other_test", "other_p", "tests_disagree",
    "margin", "p_equivalence", "p_equivalence_holm", "mde", "verdict",
    "wins", "p_improvement", "p_improvement_ci_low", "p_improvement_ci_high", "differences",
    "confidence", "resamples", "seed", "run_ids", "values",
]
ESTIMATORS = {"paired-t": "mean of per-seed differences", "wilcoxon": "pseudo-median of per-seed differences",
              "welch": "difference of means"}


AGAINST_TEXT = ("design", "n_pairs", "test", "diff_estimator", "interval", "family", "family_size", "other_test",
                "tests_disagree", "verdict", "wins", "differences")  # None on the baseline's own rows; the rest nan


def _against_record(v: VersusBaseline | None) -> dict[str, Any]:
    if v is None:
        keys = _against_record_keys()
        return {k: None if k in AGAINST_TEXT else math.nan for k in keys}
    return {
        "design": v.design, "n_pairs": v.n_pairs, "test": v.test, "diff": v.diff_mean,
        "diff_estimator": ESTIMATORS[v.test], "diff_ci_low": v.diff_ci[0], "diff_ci_high": v.diff_ci[1],
        "interval": v.interval, "p": v.p, "family": v.family, "family_size": v.family_size, "p_holm": v.p_holm,
        "other_test": v.other.test if v.other else None, "other_p": v.other.p if v.other else math.nan,
        "tests_disagree": v.tests_disagree, "margin": v.margin, "p_equivalence": v.p_equivalence,
        "p_equivalence_holm": v.p_equivalence_holm, "mde": v.mde, "verdict": v.verdict,
        "wins": v.wins if v.design == "paired" else None, "p_improvement": v.p_improvement,
        "p_improvement_ci_low": v.p_improvement_ci[0], "p_improvement_ci_high": v.p_improvement_ci[1],
        "differences": list(v.differences) if v.design == "paired" else None,
    }


def _against_record_keys() -> list[str]:
    start, end = CSV_COLUMNS.index("design"), CSV_COLUMNS.index("confidence")
    return CSV_COLUMNS[start:end]


def records(comparison: Comparison) -> list[dict[str, Any]]:
    """One record per configuration x metric, in the comparison's metric order; nan (None
    for text) where undefined, as on the baseline's own rows."""
    out = []
    for row in comparison.rows:
        for metric in comparison.metrics:
            e = row.estimates[metric]
            out.append({
                "configuration": row.name, "metric": metric, "runs": row.n_runs, "episodes": row.episodes,
                "precision": row.precision, "baseline": comparison.baseline,
                "mean": e.mean, "mean_ci_low": e.mean_ci[0], "mean_ci_high": e.mean_ci[1],
                "mean_interval": e.mean_interval,
                "iqm": e.iqm, "iqm_ci_low": e.iqm_ci[0], "iqm_ci_high": e.iqm_ci[1], "iqm_interval": e.iqm_interval,
                **_against_record(row.against[metric]),
                "confidence": stats.CONFIDENCE, "resamples": comparison.resamples, "seed": comparison.seed,
                "run_ids": list(row.run_ids), "values": list(e.values),
            })
    return out


def _csv_cell(value: Any) -> Any:
    if value is None or isinstance(value, float) and math.isnan(value):
        return ""
    if isinstance(value, list):
        return " ".join(map(str, value))
    return value


def csv_text(comparison: Comparison) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for record in records(comparison):
        writer.writerow([_csv_cell(record[k]) for k in CSV_COLUMNS])
    return out.getvalue()


def json_lines(comparison: Comparison) -> list[str]:
    def clean(value):
        return None if isinstance(value, float) and math.isnan(value) else value

    return [json.dumps({k: clean(v) for k, v in r.items()}, ensure_ascii=False) for r in records(comparison)]


def write_csv(comparison: Comparison, path: Path) -> None:
    with atomic_write(path, "w", newline="", encoding="utf-8") as out:
        out.write(csv_text(comparison))


# -- the PNG ---------------------------------------------------------------------------------------
PANEL_TITLES = {"final": f"final return (last {FINAL_EPISODES} episodes)", "auc": "AUC return (all episodes)",
                "eval": "last evaluation return", "distance": f"final distance (last {FINAL_EPISODES} episodes)",
                "final-eval": "final policy, final evaluation", "best-eval": "best policy, final evaluation"}


def png_bytes(
    curves_by_config: dict[str, np.ndarray],
    *,
    env_ids: Iterable[str] = (),
    intervals: dict[str, tuple[float, float, float]] | None = None,
    metric: str = "final",
    verdicts: dict[str, str] | None = None,
) -> bytes:
    """Figure 1 of the report: per configuration, the mean over runs of each run's rolling mean
    (``stats.ROLLING_WINDOW`` episodes) of episode returns, with a 95% Student-t band over
    runs. With ``intervals`` (name -> (mean, low, high) of ``metric``), a second panel draws
    those, each labelled with its verdict against the baseline (``verdicts``: name -> text)."""
    require_matplotlib()
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    names = list(curves_by_config)
    colors = matplotlib.colormaps["tab10" if len(names) <= 10 else "tab20"]
    figure = Figure(figsize=(12, 5.5) if intervals else (8, 5.5), dpi=110)
    FigureCanvasAgg(figure)
    grid = figure.add_gridspec(1, 2, width_ratios=[3, 1.3]) if intervals else figure.add_gridspec(1, 1)
    ax = figure.add_subplot(grid[0, 0])
    counts = sorted({len(c) for c in curves_by_config.values()})
    runs = f"{counts[0]} runs" if len(counts) == 1 else f"{counts[0]}-{counts[-1]} runs"
    env = f" on {', '.join(env_ids)}" if env_ids else ""
    for i, name in enumerate(names):
        episodes = curves_by_config[name].shape[1]
        x = np.arange(1, episodes + 1)
        centre, low, high = stats.t_interval(stats.rolling_mean(curves_by_config[name], stats.ROLLING_WINDOW).T)
        ax.plot(x, centre, color=colors(i), label=name, linewidth=1.4)
        if not np.isnan(low).all():
            ax.fill_between(x, low, high, color=colors(i), alpha=0.18, linewidth=0)
    ax.set_title(f"Average reward ({runs}, rolling average with window size {stats.ROLLING_WINDOW}){env}, "
                 f"{len(names)} configurations", fontsize=10)
    ax.set_xlabel("episode")
    ax.set_ylabel("average return")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, title="shaded: 95% t-interval over runs", title_fontsize=7, loc="best")
    if intervals:
        side = figure.add_subplot(grid[0, 1])
        for i, name in enumerate(names):
            centre, low, high = intervals[name]
            y = len(names) - 1 - i
            if not math.isnan(low):
                side.plot([low, high], [y, y], color=colors(i), linewidth=2.5, solid_capstyle="butt")
            side.plot([centre], [y], "o", color=colors(i), markersize=5)
            if verdicts and verdicts.get(name):
                side.annotate(verdicts[name], (0.02, y + 0.22), xycoords=("axes fraction", "data"), fontsize=6.5,
                              color="0.25")
        side.set_yticks(range(len(names)), [names[len(names) - 1 - k] for k in range(len(names))], fontsize=7)
        side.yaxis.tick_right()
        side.set_ylim(-0.7, len(names) - 0.3)
        side.set_title(f"{PANEL_TITLES[metric]}:\nmean, 95% t interval; verdict vs baseline", fontsize=9)
        side.set_xlabel("distance" if metric == "distance" else f"{METRIC_LABELS[metric]} return")
        side.grid(axis="x", alpha=0.3)
    figure.tight_layout()
    out = io.BytesIO()
    figure.savefig(out, format="png")
    return out.getvalue()


def verdict_labels(comparison: Comparison) -> dict[str, str]:
    """Per configuration, its verdict on the comparison's metric as the table words it, with the
    Holm p that decided it (the TOST's for *equivalent*) and the family's size."""
    metric, out = comparison.metric, {}
    for row in comparison.rows:
        v = row.against[metric]
        if v is None:
            out[row.name] = "baseline"
        elif v.verdict == "equivalent":
            out[row.name] = f"{v.verdict_text()} (TOST Holm p {format_p(v.p_equivalence_holm)}, k={v.family_size})"
        else:
            out[row.name] = f"{v.verdict_text()} (Holm p {format_p(v.p_holm)}, k={v.family_size})"
    return out


def comparison_png(comparison: Comparison) -> bytes:
    metric = comparison.metric
    intervals = {r.name: (r.estimates[metric].mean, *r.estimates[metric].mean_ci) for r in comparison.rows}
    return png_bytes(comparison.curves, env_ids=comparison.env_ids, intervals=intervals, metric=metric,
                     verdicts=verdict_labels(comparison))


def write_outputs(comparison: Comparison, png: Path | None, csv_path: Path | None) -> list[str]:
    """Render everything first, then write each file atomically; returns what was written."""
    png_data = comparison_png(comparison) if png is not None else None
    written = []
    if csv_path is not None:
        write_csv(comparison, csv_path)
        written.append(f"wrote {len(comparison.metrics) * len(comparison.rows)} rows to {csv_path}")
    if png_data is not None:
        with atomic_write(png, "wb") as out:
            out.write(png_data)
        written.append(f"wrote the plot to {png}")
    return written
