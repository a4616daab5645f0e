"""The critic's values: mean Q of the training batches, and at each evaluation the mean
Q(s, mu(s)) over the visited states against the discounted return actually observed."""

from __future__ import annotations

from app.tui.downsample import envelope, means
from app.tui.widgets.chart import Chart


class ValueChart(Chart):
    DEPENDS = ("updates", "evals")

    def __init__(self, **kw):
        super().__init__("Q vs observed", **kw)

    def draw(self, plt, buckets: int) -> None:
        h = self.source
        self.line(*means(h.mean_q.x, h.mean_q.y, buckets), "mean_q", "mean Q")
        evals = [e for e in h.evals if e.q_estimate is not None and e.discounted_return is not None]
        if evals:
            steps = [e.step for e in evals]
            self.dots(*envelope(steps, [e.q_estimate for e in evals], buckets), "q_estimate", "eval Q", marker="◆")
            self.dots(*envelope(steps, [e.discounted_return for e in evals], buckets), "observed", "observed", marker="+")
        plt.xlabel("step")
