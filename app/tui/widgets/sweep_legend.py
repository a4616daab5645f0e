"""The sweep chart's legend: each configuration's colour and its curve's last point, with the
interval and how many seeds it averages."""

from __future__ import annotations

import math

from rich.columns import Columns
from rich.text import Text
from textual.widgets import Static

from app.sweeps.feed import SweepFeed
from app.sweeps.listing import fmt_return
from app.tui.widgets.chart import RUN_COLOURS_DARK, RUN_COLOURS_LIGHT


def legend_entries(feed: SweepFeed, dark: bool) -> list[Text]:
    colours = RUN_COLOURS_DARK if dark else RUN_COLOURS_LIGHT
    entries = []
    for i, (name, band) in enumerate(feed.bands.items()):
        r, g, b = colours[i % len(colours)]
        entry = Text.assemble(("━━ ", f"bold rgb({r},{g},{b})"), (name, "bold"))
        if not len(band):
            entry.append(" no episodes yet", style="italic")
        else:
            line = f" ep {int(band.episode[-1])}: {fmt_return(float(band.mean[-1]))}"
            if math.isfinite(band.low[-1]):
                line += f" [{fmt_return(float(band.low[-1]))}, {fmt_return(float(band.high[-1]))}]"
            seeds = int(band.seeds[-1])
            entry.append(line + f" · {seeds} seed{'s' if seeds != 1 else ''}")
        entries.append(entry)
    return entries


class SweepLegend(Static):
    DEFAULT_CSS = """
    SweepLegend { height: auto; max-height: 6; padding: 0 1; }
    """

    def __init__(self, **kw):
        super().__init__(**kw)
        self.feed: SweepFeed | None = None
        self.entries: list[Text] = []
        self._shown: tuple | None = None

    def on_mount(self) -> None:
        self.app.theme_changed_signal.subscribe(self, lambda _: self.show(self.feed))

    def show(self, feed: SweepFeed | None) -> None:
        self.feed = feed
        key = None if feed is None else (feed.version, self.app.current_theme.dark)
        if feed is not None and key != self._shown:
            self._shown = key
            self.entries = legend_entries(feed, self.app.current_theme.dark)
            # Columns: an entry is never split across lines, and as many fit a line as its width allows.
            self.update(Columns(self.entries, padding=(0, 3)))
