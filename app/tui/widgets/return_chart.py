"""Episode returns, their rolling mean (as the report plots it) and the evaluations, the best
of them starred; for an env that reports how far the body got, the rolling mean of that
distance on the right axis, so a walker that stands still without falling (the report's
BipedalWalker) shows as both flat near 0."""

from __future__ import annotations

from app.stats import ROLLING_WINDOW
from app.tui.downsample import envelope, means
from app.tui.widgets.chart import Chart

EVAL_MARKER = "◆"
BEST_MARKER = "★"  # the evaluation whose policy best_policy.pt keeps


class ReturnChart(Chart):
    DEPENDS = ("episodes", "evals")

    def __init__(self, **kw):
        super().__init__("return", **kw)

    def draw(self, plt, buckets: int) -> None:
        h = self.source
        self.dots(*envelope(h.returns.x, h.returns.y, buckets), "raw", "episode")
        self.line(*means(h.rolling.x, h.rolling.y, buckets), "rolling", f"mean {ROLLING_WINDOW}")
        evals = [e for e in h.evals if e.mean_return is not None]
        if evals:
            x, y = envelope([e.episode for e in evals], [e.mean_return for e in evals], buckets)
            self.dots(x, y, "eval", "eval", marker=EVAL_MARKER)
            best = h.best_evaluation
            self.dots([best.episode], [best.mean_return], "best", f"best, step {best.step:,}", marker=BEST_MARKER)
        if len(h.distance):
            self.line(*means(h.distance.x, h.distance.y, buckets), "distance", f"distance {ROLLING_WINDOW} →",
                      yside="right")
        plt.xlabel("episode")
