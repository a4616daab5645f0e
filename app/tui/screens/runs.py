"""The runs in the store: open one (finished or running), mark two or more to overlay."""

from __future__ import annotations

import json

from rich.cells import cell_len
from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.screen import Screen
from textual.widgets import DataTable, Footer, Static
from textual.widgets.data_table import ColumnKey

from app.store import RunRow
from app.tui.tables import STATUS_STYLES, cursor_key
from ddpg import strategies

REFRESH_S = 2.0
PAGE = 100  # runs read into the table at a time: the next page as the cursor nears the last loaded row
# Rows changed up to this long before the last change seen are read again: a run's first row
# carries the time its writer took before the write, which another write may have overtaken.
CHANGE_SLACK_S = 10.0
# The most telling columns first: at 80 columns the table scrolls sideways after the strategy.
COLUMNS = ("", "run", "status", "episodes", "best eval", "at step", "last eval", "strategy", "env", "steps",
           "last return")


def short_strategy(row: RunRow) -> str:
    """The run's strategy as its model abbreviates it (``StrategyModel.short_summary``); the
    summary stored with the run where its strategy is not registered here."""
    try:
        data = json.loads(row.config_json)["buffer"]["strategy"]
        return strategies.get(data["kind"]).model_validate(data).short_summary()
    except (ValueError, KeyError, TypeError):  # pydantic's ValidationError is a ValueError
        return row.strategy


def _number(value: float | None) -> Text:
    return Text("" if value is None else f"{value:,.1f}", justify="right")


def _cells(r: RunRow, marked: bool) -> tuple:
    return ("✓" if marked else " ", r.run_id, Text(r.status, style=STATUS_STYLES.get(r.status, "")),
            Text(f"{r.episodes:,}", justify="right"), _number(r.best_eval),
            Text("" if r.best_step is None else f"{r.best_step:,}", justify="right"), _number(r.final_eval),
            short_strategy(r), r.env_id, Text(f"{r.steps:,}", justify="right"), _number(r.last_return))


class RunsScreen(Screen):
    """Newest first, read a page at a time (a store may hold thousands of runs); every
    REFRESH_S the store is asked whether anything changed, and only the changed runs are read
    and their rows updated in place."""

    BINDINGS = [
        Binding("enter", "open", "Open", tooltip="open the run under the cursor"),
        Binding("space", "mark", "Mark", tooltip="mark or unmark the run for the overlay"),
        Binding("o", "overlay", "Overlay", tooltip="overlay the marked runs' returns on one chart"),
        Binding("v", "view_agent", "Agent", tooltip="watch the run's best policy (p there: its final one, its latest checkpoint's)"),
        Binding("w", "app.show_sweeps", "Sweeps",
                tooltip="the sweeps in the store, and its studies: watch one's trials and curves"),
        Binding("n", "app.new_run", "New run", tooltip="configure and start a new run"),
        Binding("home", "first", "First", show=False, priority=True, tooltip="the newest run"),
        Binding("end", "last", "Last", show=False, priority=True,
                tooltip="the oldest run (reads every run into the list)"),
        Binding("escape", "app.back", "Back", tooltip="back to the previous screen"),
        Binding("q", "app.quit", "Quit"),
    ]

    def __init__(self):
        super().__init__()
        self.marked: list[str] = []
        self._oldest: RunRow | None = None  # the last row loaded; None: none yet
        self._total = 0
        self._change: tuple = ()

    def compose(self) -> ComposeResult:
        yield Static(id="runs-title")
        yield DataTable(id="runs", cursor_type="row", zebra_stripes=True)
        yield Static(id="runs-hint", classes="hint")
        yield Footer(show_command_palette=False)

    def on_mount(self) -> None:
        table = self.query_one(DataTable)
        for name in COLUMNS:
            table.add_column(name, key=name or "mark")
        self.reload()
        self.set_interval(REFRESH_S, self.reload)
        table.focus()

    def on_screen_resume(self) -> None:
        self.reload()

    @property
    def all_loaded(self) -> bool:
        return self.query_one(DataTable).row_count >= self._total

    def reload(self) -> None:
        """Whatever changed in the store since the last look: nothing (one query, on an index),
        runs whose loaded rows are updated in place, or new runs, which come first, so the
        loaded rows are read again."""
        store = self.app.store
        change = store.last_change()
        if change == self._change:
            return
        table = self.query_one(DataTable)
        everything = bool(self._change) and self.all_loaded
        before, self._change, self._total = self._change, change, change[0]
        if not before or before[0] != change[0] or before[1] is None:
            added = change[0] - before[0] if before else 0
            self._rebuild(None if everything else max(PAGE, table.row_count + added))
        else:
            for r in store.runs_changed_since(before[1] - CHANGE_SLACK_S):
                if r.run_id in table.rows:
                    self._set_cells(table, r)
        self._show_title()
        self._describe_cursor()

    def _set_cells(self, table: DataTable, r: RunRow) -> None:
        """The cells of ``r`` that changed. A column is widened only for a wider value: asked to
        fit a narrower one, the table measures every cell of the column again."""
        for name, shown, value in zip(COLUMNS, table.get_row(r.run_id), _cells(r, r.run_id in self.marked)):
            if str(shown) != str(value):
                key = name or "mark"
                wider = cell_len(str(value)) > table.columns[ColumnKey(key)].content_width
                table.update_cell(r.run_id, key, value, update_width=wider)

    def _rebuild(self, count: int | None) -> None:
        """The newest ``count`` runs (None: all) read again, the cursor kept on its run."""
        table = self.query_one(DataTable)
        current = cursor_key(table)
        table.clear()
        self._oldest = None
        self._append(self.app.store.newest_runs(count))
        if current is not None and current in table.rows:
            table.move_cursor(row=table.get_row_index(current))

    def _append(self, rows: list[RunRow]) -> None:
        table = self.query_one(DataTable)
        for r in rows:
            if r.run_id not in table.rows:
                table.add_row(*_cells(r, r.run_id in self.marked), key=r.run_id)
        if rows:
            self._oldest = rows[-1]

    def load_more(self, count: int | None = PAGE) -> None:
        """The next ``count`` older runs (None: all the rest) below the loaded rows."""
        if self.all_loaded:
            return
        self._append(self.app.store.newest_runs(count, older_than=self._oldest))
        self._show_title()

    def _show_title(self) -> None:
        table = self.query_one(DataTable)
        title = f"runs in {self.app.store.runs_dir} · {self._total:,} runs · {len(self.marked)} marked"
        if not self.all_loaded:
            title += f" · the newest {table.row_count:,} listed, more as you scroll (end: all)"
        self.query_one("#runs-title", Static).update(Text(title))

    def action_first(self) -> None:
        self.query_one(DataTable).move_cursor(row=0)

    def action_last(self) -> None:
        self.load_more(None)
        table = self.query_one(DataTable)
        table.move_cursor(row=table.row_count - 1)

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        if event.cursor_row >= event.data_table.row_count - PAGE // 2:
            self.load_more()
        self._describe_cursor()

    def _describe_cursor(self) -> None:
        """The whole row in words under the table, for terminals too narrow for every column."""
        run_id = self.current_run_id()
        hint = self.query_one("#runs-hint", Static)
        if run_id is None:
            hint.update("no runs yet: n starts one")
            return
        r = self.app.store.get_run(run_id)
        best = "–" if r.best_eval is None else f"{r.best_eval:,.1f}" + (
            f" at step {r.best_step:,}" if r.best_step is not None else "")
        last = "–" if r.final_eval is None else f"{r.final_eval:,.1f}"
        line = (f"{r.run_id}: {r.status}, {r.env_id}, {r.strategy}, {r.episodes:,} episodes, best eval {best}, "
                f"last eval {last}")
        if r.message:
            line += f" · {r.message}"
        hint.update(Text(line))

    def current_run_id(self) -> str | None:
        return cursor_key(self.query_one(DataTable))

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        event.stop()
        self.app.open_run(event.row_key.value)

    def action_open(self) -> None:
        run_id = self.current_run_id()
        if run_id:
            self.app.open_run(run_id)

    def action_view_agent(self) -> None:
        run_id = self.current_run_id()
        if run_id:
            self.app.watch_agent(run_id)

    def action_mark(self) -> None:
        run_id = self.current_run_id()
        if run_id is None:
            return
        if run_id in self.marked:
            self.marked.remove(run_id)
        else:
            self.marked.append(run_id)
        table = self.query_one(DataTable)
        table.update_cell(run_id, "mark", "✓" if run_id in self.marked else " ")
        self._show_title()

    def action_overlay(self) -> None:
        if len(self.marked) < 2:
            self.notify("mark two or more runs with space first", severity="warning", timeout=4)
            return
        self.app.overlay_runs(list(self.marked))
