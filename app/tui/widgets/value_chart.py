"""The critic's values: mean Q of the training batches, and at each evaluation the mean
Q(s, mu(s)) over the visited states against the discounted return actually observed."""

from __future__ import annotations

import math

from app.tui.downsample import envelope, means
from app.tui.widgets.chart import Chart


class ValueChart(Chart):
    DEPENDS = ("updates", "evals")

    def __init__(self, **kw):
        super().__init__("Q vs observed", **kw)

    def draw(self, plt, buckets: int) -> None:
        h = self.source
        self.line(*means(h.mean_q.x, h.mean_q.y, buckets), "mean_q", "mean Q")
        for field, name, label, marker in (("q_estimate", "q_estimate", "eval Q", "◆"),
                                           ("discounted_return", "observed", "observed", "+")):
            points = [(e.step, getattr(e, field)) for e in h.evals if _finite(getattr(e, field))]
            if points:
                self.dots(*envelope(*zip(*points), buckets), name, label, marker=marker)
        plt.xlabel("step")


def _finite(value: float | None) -> bool:
    """NaN (no state to compare, live) and None (the same, read back from the store) are not drawn."""
    return value is not None and math.isfinite(value)
