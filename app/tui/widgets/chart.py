"""The base of every chart: a plotext plot of a ``RunHistory`` that redraws only on change.

textual-plotext rebuilds the plot on each ``render``; here the rebuild happens only when
the data, the size or the theme changed, and the data is downsampled to the widget's
width first. Subclasses implement ``draw(plt, width)``.
"""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual_plotext import PlotextPlot

# Series colours by role, for dark and for light backgrounds (both checked for contrast). A
# buffer part's role is its tone (ddpg.strategies.base.TONES), a strategy's level is "level".
DARK = {
    "raw": (135, 150, 170), "rolling": (80, 170, 255), "eval": (255, 190, 60), "level": (240, 90, 110),
    "positive": (90, 200, 120), "negative": (240, 120, 90), "total": (80, 170, 255), "neutral": (230, 220, 90),
    "critic": (80, 170, 255), "actor": (255, 150, 60), "mean_q": (190, 140, 255),
    "q_estimate": (255, 190, 60), "observed": (90, 200, 120), "distance": (90, 200, 120), "best": (255, 110, 220),
}
LIGHT = {
    "raw": (95, 95, 110), "rolling": (0, 70, 160), "eval": (160, 85, 0), "level": (170, 20, 50),
    "positive": (0, 115, 40), "negative": (175, 50, 20), "total": (0, 70, 160), "neutral": (110, 100, 0),
    "critic": (0, 70, 160), "actor": (165, 75, 0), "mean_q": (110, 40, 170),
    "q_estimate": (160, 85, 0), "observed": (0, 115, 40), "distance": (0, 115, 40), "best": (150, 0, 120),
}
# Extra colours for overlaying several runs.
RUN_COLOURS_DARK = [(80, 170, 255), (255, 150, 60), (90, 200, 120), (240, 90, 110), (190, 140, 255), (230, 220, 90)]
RUN_COLOURS_LIGHT = [(0, 70, 160), (165, 75, 0), (0, 115, 40), (170, 20, 50), (110, 40, 170), (110, 100, 0)]

Y_AXIS_COLUMNS = 10  # what plotext's tick labels and frame take from the width


class Chart(PlotextPlot):
    DEFAULT_CSS = """
    Chart { width: 1fr; height: 1fr; min-height: 6; min-width: 20; }
    """

    def __init__(self, title: str, *, id: str | None = None, classes: str | None = None):
        super().__init__(id=id, classes=classes)
        self.chart_title = title
        self.source: Any = None
        self._drawn_key: tuple | None = None
        self._rendered: Text | None = None
        self.points_drawn = 0  # how many points the last draw plotted (tests read it)

    def show(self, source: Any) -> None:
        self.source = source
        self.refresh()

    DEPENDS: tuple[str, ...] = ("episodes", "evals", "updates")  # the history rows it draws

    def data_version(self) -> Any:
        versions = getattr(self.source, "versions", None)
        return None if versions is None else tuple(versions[k] for k in self.DEPENDS)

    def refresh_if_changed(self) -> None:
        if self._key() != self._drawn_key:
            self.refresh()

    def _key(self) -> tuple:
        return (self.size.width, self.size.height, self.app.theme, self.data_version())

    @property
    def colours(self) -> dict[str, tuple[int, int, int]]:
        return DARK if self.app.current_theme.dark else LIGHT

    @property
    def run_colours(self) -> list[tuple[int, int, int]]:
        return RUN_COLOURS_DARK if self.app.current_theme.dark else RUN_COLOURS_LIGHT

    def render(self) -> Text:
        key = self._key()
        if key == self._drawn_key and self._rendered is not None:
            return self._rendered
        plt = self.plt
        plt.clear_figure()
        plt.title(self.chart_title)
        self.points_drawn = 0
        buckets = max(4, self.size.width - Y_AXIS_COLUMNS)
        if self.source is not None and self.size.width > 0 and self.size.height > 0:
            self.draw(plt, buckets)
        self._rendered = super().render()
        self._drawn_key = key
        return self._rendered

    def draw(self, plt, buckets: int) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- helpers for subclasses ---------------------------------------------------------------
    def line(self, x, y, role: str, label: str, **kw) -> None:
        if len(x):
            self.plt.plot(x, y, color=self.colours[role], label=label, marker="braille", **kw)
            self.points_drawn += len(x)

    def dots(self, x, y, role: str, label: str, marker: str = "dot", **kw) -> None:
        if len(x):
            self.plt.scatter(x, y, color=self.colours[role], label=label, marker=marker, **kw)
            self.points_drawn += len(x)
