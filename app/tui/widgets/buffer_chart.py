"""Replay-buffer fill over env steps: a line per part the run's strategy declares
(``StrategyModel.buffer_parts``, coloured by its tone) and its level, if it declares one
(``buffer_level``), on the right axis. The title says how full a one-part buffer is, or how
the parts share it, and the level's last value."""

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
        for part in h.parts:
            series = h.fill[part.name]
            self.line(*means(series.x, series.y, buckets), part.tone, part.label)
        if h.level is not None:
            self.line(*means(h.threshold.x, h.threshold.y, buckets), "level", f"{h.level.name} →", yside="right")
        last = [(part.label, h.fill[part.name].y[-1]) for part in h.parts if len(h.fill[part.name])]
        if len(h.parts) == 1:  # how full the buffer is
            parts = [f"buffer {_compact(last[0][1]) if last else 0} / {_compact(capacity)}"]
        else:  # how its parts share it
            parts = [f"buffer {_compact(capacity)}"]
            if last:
                parts.append(" ".join(f"{label} {_compact(n)}" for label, n in last))
        if h.level is not None and h.last_threshold is not None:
            parts.append(f"{h.level.label}={h.last_threshold:,.1f}")
        plt.title(fit_title(parts, self.size.width - 4))
        plt.xlabel("step")
