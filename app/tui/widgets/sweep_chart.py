"""A sweep's return curves: per configuration, the mean over seeds of each trial's rolling
mean (``ROLLING_WINDOW`` episodes) as a line, and its 95% Student-t band as two dim lines
of the same colour.

Two dotted lines read better in a terminal than a filled region: with several
configurations a fill hides the curves beneath it, and dots tell the band from the solid
mean even without colour. The legend is a widget of its own (``SweepLegend``): inside the
plot, a dozen configurations would cover the curves.

A dozen configurations are 36 series, slow for plotext to draw; a slow chart redraws less
often (``DRAW_SHARE``), so the table and the keys stay quick.
"""

from __future__ import annotations

import time

import numpy as np

from app.stats import ROLLING_WINDOW
from app.sweeps.feed import SweepFeed
from app.tui.downsample import means
from app.tui.widgets.chart import Chart

BAND_MARKER = "·"
BAND_SHADE = 0.35  # the band's colour: a third of the way from the line's colour to the background
DRAW_SHARE = 0.05  # new data is drawn at most this share of the time (a draw of d waits d / DRAW_SHARE)


def shade(colour: tuple[int, int, int], dark: bool) -> tuple[int, int, int]:
    towards = 0 if dark else 255
    return tuple(round(c + (towards - c) * BAND_SHADE) for c in colour)


class SweepChart(Chart):
    def __init__(self, **kw):
        super().__init__(f"return, mean of {ROLLING_WINDOW} over seeds · 95% t band", **kw)
        self.show_band = True
        self.drawn: dict[str, dict[str, tuple]] = {}  # configuration -> role -> (x, y) drawn (tests read it)
        self._quiet_until = 0.0

    @property
    def feed(self) -> SweepFeed | None:
        return self.source

    def data_version(self):
        return None if self.feed is None else (self.feed.version, self.show_band)

    def refresh_if_changed(self) -> None:
        """New data: drawn now, or once the last slow draw's quiet time is over (the screen
        asks again on every poll)."""
        if time.monotonic() >= self._quiet_until:
            super().refresh_if_changed()

    def render(self):
        start, cached = time.monotonic(), self._rendered
        rendered = super().render()
        if rendered is not cached:  # drawn anew, not the cached drawing
            self._quiet_until = time.monotonic() + (time.monotonic() - start) / DRAW_SHARE
        return rendered

    def toggle_band(self) -> None:
        self.show_band = not self.show_band
        self.refresh()

    def draw(self, plt, buckets: int) -> None:
        colours, dark = self.run_colours, self.app.current_theme.dark
        bands = [(i, name, band) for i, (name, band) in enumerate(self.feed.bands.items()) if len(band)]
        self.drawn = {name: {} for _, name, _ in bands}
        if self.show_band:  # first, so every mean line is drawn over the bands
            for i, name, band in bands:
                known = np.isfinite(band.low)  # a prefix: the episodes two or more trials reached
                for role, bound in (("low", band.low), ("high", band.high)):
                    if known.any():
                        self._draw_series(name, role, band.episode[known], bound[known], buckets,
                                          shade(colours[i % len(colours)], dark), BAND_MARKER)
        for i, name, band in bands:
            self._draw_series(name, "mean", band.episode, band.mean, buckets, colours[i % len(colours)], "braille")
        plt.xlabel("episode")

    def _draw_series(self, name: str, role: str, x, y, buckets: int, colour, marker: str) -> None:
        x, y = means(x, y, buckets)
        self.plt.plot(x, y, color=colour, marker=marker)
        self.points_drawn += len(x)
        self.drawn[name][role] = (x, y)
