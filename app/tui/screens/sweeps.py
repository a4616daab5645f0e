"""The sweeps in the store (id, grid, status, trials finished of all) and, beside them, its
studies (id, space, status, trials done of the target, best value): pick one to watch."""

from __future__ import annotations

import sqlite3

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.screen import Screen
from textual.widgets import DataTable, Footer, Static

from app.sweeps.listing import grid_name
from app.sweeps.read_only_store import ReadOnlyStore
from app.tui.tables import cursor_key
from app.tuning.listing import study_summaries
from app.tuning.report import fmt_value

REFRESH_S = 2.0
COLUMNS = ("sweep", "grid", "status", "finished")
STUDY_COLUMNS = ("study", "space", "status", "done", "best value")


class SweepsScreen(Screen):
    BINDINGS = [
        Binding("enter", "open", "Watch", tooltip="watch the sweep or study: its trials and curves"),
        Binding("tab", "app.focus_next", "Sweeps/studies", tooltip="from the sweeps to the studies and back"),
        Binding("r", "app.show_runs", "Runs", tooltip="the runs in the store"),
        Binding("escape", "app.back", "Back", tooltip="back to the previous screen"),
        Binding("q", "app.quit", "Quit"),
    ]

    def __init__(self):
        super().__init__()
        self.reader: ReadOnlyStore | None = None

    def compose(self) -> ComposeResult:
        yield Static(id="sweeps-title")
        yield DataTable(id="sweeps", cursor_type="row", zebra_stripes=True)
        yield Static(id="studies-title")
        yield DataTable(id="studies", cursor_type="row", zebra_stripes=True)
        yield Static(id="sweeps-hint", classes="hint")
        yield Footer(show_command_palette=False)

    def on_mount(self) -> None:
        self.reader = ReadOnlyStore(self.app.store.runs_dir)
        for table, columns in ((self.sweeps_table, COLUMNS), (self.studies_table, STUDY_COLUMNS)):
            for name in columns:
                table.add_column(name, key=name)
        self.reload()
        self.set_interval(REFRESH_S, self.reload)
        (self.studies_table if self.studies_table.row_count and not self.sweeps_table.row_count
         else self.sweeps_table).focus()

    @property
    def sweeps_table(self) -> DataTable:
        return self.query_one("#sweeps", DataTable)

    @property
    def studies_table(self) -> DataTable:
        return self.query_one("#studies", DataTable)

    def on_unmount(self) -> None:
        self.reader.close()

    def on_screen_resume(self) -> None:
        self.reload()

    def reload(self) -> None:
        if not self.reader.changed():
            return
        try:
            with self.reader.snapshot():
                summaries, studies = self.reader.sweeps(), study_summaries(self.reader.db)
        except sqlite3.Error:  # the store busy for a moment: the next tick reads again
            self.reader.forget()
            return
        right = lambda text: Text(text, justify="right")  # noqa: E731
        self._fill(self.sweeps_table, [  # newest first
            (s.sweep.sweep_id, grid_name(s.sweep.grid), s.sweep.status, right(f"{s.finished}/{s.total}"))
            for s in reversed(summaries)])
        self._fill(self.studies_table, [
            (s.study.study_id, grid_name(s.study.space), s.study.status, right(f"{s.done}/{s.study.target}"),
             right(fmt_value(s.best))) for s in reversed(studies)])
        self.query_one("#sweeps-title", Static).update(
            Text(f"sweeps in {self.app.store.runs_dir} · {len(summaries)} sweeps"))
        self.query_one("#studies-title", Static).update(
            Text(f"studies · {len(studies)} stud{'y' if len(studies) == 1 else 'ies'}"))
        self.query_one("#sweeps-hint", Static).update(
            "enter watches the sweep or study under the cursor; tab goes between the tables" if summaries or studies
            else "no sweeps or studies yet: `ddpg-tui sweep GRID` or `ddpg-tui tune SPACE` runs one (headless); "
                 "it shows here as it runs")

    @staticmethod
    def _fill(table: DataTable, rows: list[tuple]) -> None:
        """Refill the table, keeping the cursor on the row it was on; each row's first cell is its id."""
        cursor = cursor_key(table)
        table.clear()
        for row in rows:
            table.add_row(*row, key=row[0])
        if cursor is not None and cursor in table.rows:
            table.move_cursor(row=table.get_row_index(cursor))

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        event.stop()
        self._open(event.data_table, event.row_key.value)

    def action_open(self) -> None:
        table = self.studies_table if self.studies_table.has_focus else self.sweeps_table
        key = cursor_key(table)
        if key:
            self._open(table, key)

    def _open(self, table: DataTable, key: str) -> None:
        if table.id == "studies":
            self.app.open_study(key)
        else:
            self.app.open_sweep(key)
