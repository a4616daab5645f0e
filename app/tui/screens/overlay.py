"""Two or more runs' returns on one chart."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.screen import Screen
from textual.widgets import Footer, Static

from app.tui.history import RunHistory
from app.tui.widgets.overlay_chart import OverlayChart

REFRESH_S = 2.0


class OverlayScreen(Screen):
    BINDINGS = [
        Binding("escape", "app.back", "Back"),
        Binding("q", "app.quit", "Quit"),
    ]

    def __init__(self, histories: list[RunHistory]):
        super().__init__()
        self.histories = histories

    def compose(self) -> ComposeResult:
        names = ", ".join(f"{h.run_id} ({h.config.env.id}, {h.config.strategy_summary()})" for h in self.histories)
        yield Static(Text(f"{len(self.histories)} runs: {names}"), id="overlay-title")
        yield OverlayChart(id="overlay")
        yield Footer(show_command_palette=False)

    def on_mount(self) -> None:
        self.query_one(OverlayChart).show(self.histories)
        self.set_interval(REFRESH_S, self.poll)

    def poll(self) -> None:
        """Runs still training (here or elsewhere) keep growing."""
        for h in self.histories:
            if h.active and h.run_id not in self.app.live_runs:
                h.reload(self.app.store)
        self.query_one(OverlayChart).refresh_if_changed()
