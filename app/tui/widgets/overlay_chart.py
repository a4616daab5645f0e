"""Several runs' returns on one chart: each run's rolling mean (``ROLLING_WINDOW`` episodes)."""

from __future__ import annotations

from app.stats import ROLLING_WINDOW
from app.tui.downsample import means
from app.tui.widgets.chart import Chart


class OverlayChart(Chart):
    def __init__(self, **kw):
        super().__init__(f"return, mean of {ROLLING_WINDOW}", **kw)

    def data_version(self):
        return tuple(h.version for h in self.source or ())  # every run's rows

    def draw(self, plt, buckets: int) -> None:
        colours = self.run_colours
        for i, h in enumerate(self.source):
            x, y = means(h.rolling.x, h.rolling.y, buckets)
            if x:
                label = f"{h.run_id[-6:]} {h.config.strategy_summary()}"
                plt.plot(x, y, color=colours[i % len(colours)], label=label, marker="braille")
                self.points_drawn += len(x)
        plt.xlabel("episode")
