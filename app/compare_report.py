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
from ddpg.atomic import atomic_write


# -- the terminal table ------------------------------------------------------------------------
def decimals_for(comparison: Comparison) -> int:
    """One precision for the whole table, from the size of its returns: 0 decimals from 1,000
    on, 1 from 10 on, else 3 (so Pendulum's -1,234 and a return of 0.123 both read well)."""
    largest = max((abs(v) for r in comparison.rows for e in (r.final, r.auc)
                   for v in (e.mean, e.iqm, *e.mean_ci, *e.iqm_ci) if not math.isnan(v)), default=0.0)
    return 0 if largest >= 1000 else 1 if largest >= 10 else 3


def format_return(value: float, decimals: int) -> str:
    return "–" if math.isnan(value) else f"{value:,.{decimals}f}"


def format_p(p: float) -> str:
    if math.isnan(p):
        return "–"
    return f"{p:.3f}" if p >= 0.001 else f"{p:.1e}"


def _with_interval(centre: str, ci: tuple[float, float], fmt) -> str:
    return centre if math.isnan(ci[0]) else f"{centre} [{fmt(ci[0])}, {fmt(ci[1])}]"


def render_table(comparison: Comparison) -> Table:
    """A row per configuration and metric: mean and IQM over runs with 95% intervals, and
    against the baseline P(improvement) with its interval and Welch's p."""
    c = comparison
    decimals = decimals_for(c)
    ret = lambda v: format_return(v, decimals)  # noqa: E731
    prob = lambda v: "–" if math.isnan(v) else f"{v:.2f}"  # noqa: E731
    table = Table(
        title=f"{len(c.rows)} configuration{'s' if len(c.rows) > 1 else ''} · {c.episodes} episodes per run"
              f" · baseline: {c.baseline}",
        caption=f"final: mean of the last {FINAL_EPISODES} episode returns; AUC: mean of all {c.episodes}. "
                f"IQM: interquartile mean over runs. [95% CI]: percentile bootstrap, {c.resamples:,} "
                f"resamples, seed {c.seed}. P(>base): chance that a run beats a baseline run (0.5: no "
                "difference). p: Welch's t-test, two-sided.",
        title_justify="left", caption_justify="left", box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True,
    )
    table.add_column("configuration", min_width=16)
    table.add_column("metric", no_wrap=True)
    for header in ("runs", "mean [95% CI]", "IQM [95% CI]", "P(>base) [95% CI]", "p"):
        table.add_column(header, justify="right", no_wrap=header in ("runs", "p"))
    for row in c.rows:
        for metric, e, versus in (("final", row.final, row.final_vs_baseline),
                                  ("AUC", row.auc, row.auc_vs_baseline)):
            first = metric == "final"
            against = (["baseline", ""] if versus is None else
                       [_with_interval(prob(versus.p_improvement), versus.p_improvement_ci, prob),
                        format_p(versus.welch.p)])
            table.add_row(Text(row.name) if first else "", metric, str(row.n_runs) if first else "",
                          _with_interval(ret(e.mean), e.mean_ci, ret),
                          _with_interval(ret(e.iqm), e.iqm_ci, ret), *against, end_section=not first)
    return table


# -- CSV and JSON: every number ------------------------------------------------------------------
CSV_COLUMNS = [
    "configuration", "metric", "runs", "episodes", "baseline",
    "mean", "mean_ci_low", "mean_ci_high", "iqm", "iqm_ci_low", "iqm_ci_high",
    "p_improvement", "p_improvement_ci_low", "p_improvement_ci_high", "welch_t", "welch_df", "welch_p",
    "confidence", "resamples", "seed", "run_ids", "values",
]


def records(comparison: Comparison) -> list[dict[str, Any]]:
    """One record per configuration x metric ("final", "auc"); nan where undefined."""
    out = []
    for row in comparison.rows:
        for metric, e, v in (("final", row.final, row.final_vs_baseline), ("auc", row.auc, row.auc_vs_baseline)):
            nan2 = (math.nan, math.nan)
            out.append({
                "configuration": row.name, "metric": metric, "runs": row.n_runs, "episodes": row.episodes,
                "baseline": comparison.baseline,
                "mean": e.mean, "mean_ci_low": e.mean_ci[0], "mean_ci_high": e.mean_ci[1],
                "iqm": e.iqm, "iqm_ci_low": e.iqm_ci[0], "iqm_ci_high": e.iqm_ci[1],
                "p_improvement": v.p_improvement if v else math.nan,
                "p_improvement_ci_low": (v.p_improvement_ci if v else nan2)[0],
                "p_improvement_ci_high": (v.p_improvement_ci if v else nan2)[1],
                "welch_t": v.welch.t if v else math.nan, "welch_df": v.welch.df if v else math.nan,
                "welch_p": v.welch.p if v else math.nan,
                "confidence": stats.CONFIDENCE, "resamples": comparison.resamples, "seed": comparison.seed,
                "run_ids": list(row.run_ids), "values": list(e.values),
            })
    return out


def _csv_cell(value: Any) -> Any:
    if isinstance(value, float) and math.isnan(value):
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
def png_bytes(
    curves_by_config: dict[str, np.ndarray],
    *,
    env_ids: Iterable[str] = (),
    intervals: dict[str, tuple[float, float, float]] | None = None,
) -> bytes:
    """Figure 1 of the report: per configuration, the mean over runs of each run's rolling mean
    (``stats.ROLLING_WINDOW`` episodes) of episode returns, with a 95% Student-t band over
    runs. With ``intervals`` (name -> (IQM, low, high) of the final return), a second panel
    draws those."""
    require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    import matplotlib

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
        side.set_yticks(range(len(names)), [names[len(names) - 1 - k] for k in range(len(names))], fontsize=7)
        side.yaxis.tick_right()
        side.set_ylim(-0.7, len(names) - 0.3)
        side.set_title(f"final return (last {FINAL_EPISODES} episodes):\nIQM, 95% bootstrap CI", fontsize=9)
        side.set_xlabel("final return")
        side.grid(axis="x", alpha=0.3)
    figure.tight_layout()
    out = io.BytesIO()
    figure.savefig(out, format="png")
    return out.getvalue()


def comparison_png(comparison: Comparison) -> bytes:
    return png_bytes(comparison.curves, env_ids=comparison.env_ids,
                     intervals={r.name: (r.final.iqm, *r.final.iqm_ci) for r in comparison.rows})


def write_outputs(comparison: Comparison, png: Path | None, csv_path: Path | None) -> list[str]:
    """Render everything first, then write each file atomically; returns what was written."""
    png_data = comparison_png(comparison) if png is not None else None
    written = []
    if csv_path is not None:
        write_csv(comparison, csv_path)
        written.append(f"wrote {2 * len(comparison.rows)} rows to {csv_path}")
    if png_data is not None:
        with atomic_write(png, "wb") as out:
            out.write(png_data)
        written.append(f"wrote the plot to {png}")
    return written
