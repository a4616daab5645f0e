"""Replay-buffer fill over env steps: good and bad parts and the threshold for stratified
sampling (threshold on the right axis), the total for the other strategies."""

from __future__ import annotations

from app.tui.downsample import means
from app.tui.widgets.chart import Chart


def _compact(n: float) -> str:
    for unit, size in (("M", 1e6), ("k", 1e3)):
        if abs(n) >= size:
            return f"{n / size:.3g}{unit}"
    return f"{n:.0f}"


def fit_title(parts: list[str], width: int) -> str:
    """As many of the parts as fit (plotext drops a title wider than the plot), most important last."""
    while len(parts) > 1 and len(" · ".join(parts)) > width:
        parts = parts[1:]
    return " · ".join(parts)


class BufferChart(Chart):
    DEPENDS = ("episodes",)

    def __init__(self, **kw):
        super().__init__("buffer", **kw)

    def draw(self, plt, buckets: int) -> None:
        h = self.source
        capacity = h.config.buffer.size
        if h.stratified:
            good, bad = h.fill["good"], h.fill["bad"]
            self.line(*means(good.x, good.y, buckets), "good", "good")
            self.line(*means(bad.x, bad.y, buckets), "bad", "bad")
            self.line(*means(h.threshold.x, h.threshold.y, buckets), "threshold", "threshold →", yside="right")
            parts = [f"buffer {_compact(capacity)}"]
            if len(good):
                parts.append(f"good {_compact(good.y[-1])} bad {_compact(bad.y[-1])}")
            if h.last_threshold is not None:
                parts.append(f"t={h.last_threshold:,.1f}")
        else:
            total = h.fill["all"]
            self.line(*means(total.x, total.y, buckets), "all", "stored")
            parts = [f"buffer {_compact(total.y[-1]) if len(total) else 0} / {_compact(capacity)}"]
        plt.title(fit_title(parts, self.size.width - 4))
        plt.xlabel("step")
