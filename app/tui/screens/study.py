"""One study, followed while its headless driver (``ddpg-tui tune``) runs it: its trials and
the best value so far against the trial number. It reads the store through its own read-only
connection, once a second, and only where something changed (see ``StudyFeed``)."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Container
from textual.screen import Screen
from textual.widgets import DataTable, Footer, Static

from app.store import StoreError
from app.sweeps.read_only_store import ReadOnlyStore
from app.tui.widgets.study_chart import StudyChart
from app.tui.widgets.study_table import StudyTable
from app.tuning.feed import StudyChanges, StudyFeed
from app.tuning.listing import study_line
from app.tuning.report import trial_line

POLL_S = 1.0


class StudyScreen(Screen):
    # Wide terminals put the table beside the chart; narrower ones stack them.
    HORIZONTAL_BREAKPOINTS = [(0, "-stacked"), (140, "-side")]
    BINDINGS = [
        Binding("enter", "open", "Open", tooltip="open the trial's run, or overlay its runs' returns"),
        Binding("r", "app.show_runs", "Runs", tooltip="the runs in the store"),
        Binding("escape", "app.back", "Back", tooltip="back to the previous screen"),
        Binding("q", "app.quit", "Quit"),
    ]

    def __init__(self, reader: ReadOnlyStore, feed: StudyFeed):
        super().__init__()
        self.reader, self.feed = reader, feed

    @classmethod
    def open(cls, runs_dir: Path, study_id: str) -> "StudyScreen":
        """Raises StoreError for an unknown study."""
        reader = ReadOnlyStore(runs_dir)
        try:
            return cls(reader, StudyFeed(reader, study_id))
        except StoreError:
            reader.close()
            raise

    @property
    def study_id(self) -> str:
        return self.feed.study_id

    def compose(self) -> ComposeResult:
        yield Static(id="study-title")
        with Container(id="study-body"):
            yield StudyTable(id="study-trials")
            yield StudyChart(id="study-chart")
        yield Static(id="study-hint", classes="hint")
        yield Footer(show_command_palette=False)

    def on_mount(self) -> None:
        self.feed.poll()
        self.query_one(StudyTable).show(self.feed)
        self.query_one(StudyChart).show(self.feed)
        self.show_summary()
        self.set_interval(POLL_S, self.poll)
        self.query_one(StudyTable).focus()

    def on_unmount(self) -> None:
        self.reader.close()

    def on_screen_resume(self) -> None:
        self.poll()

    def poll(self) -> StudyChanges | None:
        if not self.is_current:  # a screen above it: it catches up on resume
            return None
        try:
            changes = self.feed.poll()
        except sqlite3.Error as exc:  # say, the store busy recovering its WAL: the next tick reads again
            self.query_one("#study-title", Static).update(Text(f"{self.study_id} · cannot read the store: {exc}"))
            return None
        if changes.trials:
            self.query_one(StudyTable).show(self.feed, changes.trials)
        if changes:
            self.show_summary()
        self.query_one(StudyChart).refresh_if_changed()
        return changes

    def show_summary(self) -> None:
        self.query_one("#study-title", Static).update(Text(study_line(self.feed.study,
                                                                      list(self.feed.trials.values()))))
        self._describe_cursor()

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        self._describe_cursor()

    def _describe_cursor(self) -> None:
        """The trial under the cursor in words, its message whole (a narrow table cuts it)."""
        trial = self.query_one(StudyTable).current_trial()
        hint = self.query_one("#study-hint", Static)
        if trial is None:
            hint.update("no trials yet: they show here as the study's driver (`ddpg-tui tune`) starts them")
            return
        hint.update(Text(trial_line(self.feed.trials[trial])))

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        event.stop()
        self.open_trial(int(event.row_key.value))

    def action_open(self) -> None:
        trial = self.query_one(StudyTable).current_trial()
        if trial is not None:
            self.open_trial(trial)

    def open_trial(self, trial: int) -> None:
        """A trial of one seed opens its run (live while it trains); of several, overlays them."""
        run_ids = list(self.feed.trials[trial].run_ids)
        if not run_ids:
            self.notify(f"trial {trial} has no runs: {self.feed.trials[trial].message}", severity="warning",
                        timeout=4)
        elif len(run_ids) == 1:
            self.app.open_run(run_ids[0])
        else:
            self.app.overlay_runs(run_ids)
