"""Critic loss (left axis) and actor loss (right axis) over env steps."""

from __future__ import annotations

from app.tui.downsample import means
from app.tui.widgets.chart import Chart


class LossChart(Chart):
    DEPENDS = ("updates",)

    def __init__(self, **kw):
        super().__init__("losses", **kw)

    def draw(self, plt, buckets: int) -> None:
        h = self.source
        self.line(*means(h.critic_loss.x, h.critic_loss.y, buckets), "critic", "critic")
        self.line(*means(h.actor_loss.x, h.actor_loss.y, buckets), "actor", "actor →", yside="right")
        plt.xlabel("step")
