"""One sweep, followed while a headless driver runs it: its trials and each configuration's
curve over seeds. It reads the store through its own read-only connection, once a second,
and only where something changed (see ``SweepFeed``)."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Container, Vertical
from textual.screen import Screen
from textual.widgets import DataTable, Footer, Static

from app.store import StoreError
from app.sweeps.feed import Changes, SweepFeed
from app.sweeps.listing import sweep_line
from app.sweeps.read_only_store import ReadOnlyStore
from app.tui.widgets.sweep_chart import SweepChart
from app.tui.widgets.sweep_legend import SweepLegend
from app.tui.widgets.trials_table import TrialsTable

POLL_S = 1.0


class SweepScreen(Screen):
    # Wide terminals put the table beside the chart; narrower ones stack them.
    HORIZONTAL_BREAKPOINTS = [(0, "-stacked"), (140, "-side")]
    BINDINGS = [
        Binding("enter", "open", "Open", tooltip="open the trial's run (live while it trains)"),
        Binding("b", "toggle_band", "Band", tooltip="show or hide the 95% bands over seeds"),
        Binding("r", "app.show_runs", "Runs", tooltip="the runs in the store"),
        Binding("escape", "app.back", "Back", tooltip="back to the previous screen"),
        Binding("q", "app.quit", "Quit"),
    ]

    def __init__(self, reader: ReadOnlyStore, feed: SweepFeed):
        super().__init__()
        self.reader, self.feed = reader, feed

    @classmethod
    def open(cls, runs_dir: Path, sweep_id: str) -> "SweepScreen":
        """Raises StoreError for an unknown sweep."""
        reader = ReadOnlyStore(runs_dir)
        try:
            return cls(reader, SweepFeed(reader, sweep_id))
        except StoreError:
            reader.close()
            raise

    @property
    def sweep_id(self) -> str:
        return self.feed.sweep_id

    def compose(self) -> ComposeResult:
        yield Static(id="sweep-title")
        with Container(id="sweep-body"):
            yield TrialsTable(id="trials")
            with Vertical(id="sweep-plot"):
                yield SweepChart(id="sweep-chart")
                yield SweepLegend(id="sweep-legend")
        yield Footer(show_command_palette=False)

    def on_mount(self) -> None:
        self.feed.poll()
        self.query_one(TrialsTable).show(self.feed)
        self.query_one(SweepChart).show(self.feed)
        self.show_summary()
        self.set_interval(POLL_S, self.poll)
        self.query_one(TrialsTable).focus()

    def on_unmount(self) -> None:
        self.reader.close()

    def on_screen_resume(self) -> None:
        self.poll()

    def poll(self) -> Changes | None:
        if not self.is_current:  # a screen above it: it catches up on resume
            return None
        try:
            changes = self.feed.poll()
        except sqlite3.Error as exc:  # say, the store busy recovering its WAL: the next tick reads again
            self.query_one("#sweep-title", Static).update(Text(f"{self.sweep_id} · cannot read the store: {exc}"))
            return None
        if changes.trials:
            self.query_one(TrialsTable).show(self.feed, changes.trials)
        if changes:
            self.show_summary()
        self.query_one(SweepChart).refresh_if_changed()  # also draws what a slow chart held back
        return changes

    def show_summary(self) -> None:
        self.query_one("#sweep-title", Static).update(Text(sweep_line(self.feed.sweep, self.feed.counts())))
        self.query_one(SweepLegend).show(self.feed)

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        event.stop()
        self.app.open_run(self.feed.trials[int(event.row_key.value)].run_id)

    def action_open(self) -> None:
        trial = self.query_one(TrialsTable).current_trial()
        if trial is not None:
            self.app.open_run(self.feed.trials[trial].run_id)

    def action_toggle_band(self) -> None:
        self.query_one(SweepChart).toggle_band()
