"""The sweeps in the store (id, grid, status, trials finished of all): pick one to watch."""

from __future__ import annotations

import sqlite3

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.screen import Screen
from textual.widgets import DataTable, Footer, Static

from app.sweeps.listing import grid_name
from app.sweeps.reader import SweepReader
from app.tui.tables import cursor_key

REFRESH_S = 2.0
COLUMNS = ("sweep", "grid", "status", "finished")


class SweepsScreen(Screen):
    BINDINGS = [
        Binding("enter", "open", "Watch", tooltip="watch the sweep: its trials and curves over seeds"),
        Binding("r", "app.show_runs", "Runs", tooltip="the runs in the store"),
        Binding("escape", "app.back", "Back", tooltip="back to the previous screen"),
        Binding("q", "app.quit", "Quit"),
    ]

    def __init__(self):
        super().__init__()
        self.reader: SweepReader | None = None

    def compose(self) -> ComposeResult:
        yield Static(id="sweeps-title")
        yield DataTable(id="sweeps", cursor_type="row", zebra_stripes=True)
        yield Static(id="sweeps-hint", classes="hint")
        yield Footer(show_command_palette=False)

    def on_mount(self) -> None:
        self.reader = SweepReader(self.app.store.runs_dir)
        table = self.query_one(DataTable)
        for name in COLUMNS:
            table.add_column(name, key=name)
        self.reload()
        self.set_interval(REFRESH_S, self.reload)
        table.focus()

    def on_unmount(self) -> None:
        self.reader.close()

    def on_screen_resume(self) -> None:
        self.reload()

    def reload(self) -> None:
        if not self.reader.changed():
            return
        try:
            summaries = self.reader.sweeps()
        except sqlite3.Error:  # the store busy for a moment: the next tick reads again
            self.reader.forget()
            return
        table = self.query_one(DataTable)
        cursor = self.current_sweep_id()
        table.clear()
        for s in reversed(summaries):  # newest first
            table.add_row(s.sweep.sweep_id, grid_name(s.sweep.grid), s.sweep.status,
                          Text(f"{s.finished}/{s.total}", justify="right"), key=s.sweep.sweep_id)
        if cursor is not None and cursor in table.rows:
            table.move_cursor(row=table.get_row_index(cursor))
        self.query_one("#sweeps-title", Static).update(
            Text(f"sweeps in {self.app.store.runs_dir} · {len(summaries)} sweeps"))
        self.query_one("#sweeps-hint", Static).update(
            "enter watches the sweep under the cursor" if summaries
            else "no sweeps yet: `ddpg-tui sweep GRID` runs one (headless); it shows here as it runs")

    def current_sweep_id(self) -> str | None:
        return cursor_key(self.query_one(DataTable))

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        event.stop()
        self.app.open_sweep(event.row_key.value)

    def action_open(self) -> None:
        sweep_id = self.current_sweep_id()
        if sweep_id:
            self.app.open_sweep(sweep_id)
