"""A sweep's trials, one row each: status, progress through the budget, last return, final eval.

Rows are added once (a sweep's trials are fixed when it is created); a poll then rewrites
only the cells of the trials that moved, so a 300-trial table costs nothing to keep current.
"""

from __future__ import annotations

from rich.text import Text
from textual.widgets import DataTable

from app.sweeps.feed import SweepFeed
from app.sweeps.listing import fmt_progress, fmt_return
from app.tui.tables import STATUS_STYLES, cursor_key

COLUMNS = ("trial", "configuration", "seed", "status", "progress", "last return", "final eval")
STYLES = {**STATUS_STYLES, "pending": "dim"}


class TrialsTable(DataTable):
    def __init__(self, **kw):
        super().__init__(cursor_type="row", zebra_stripes=True, **kw)

    def show(self, feed: SweepFeed, trials: set[int] | None = None) -> None:
        """Add every trial's row, or rewrite the cells of ``trials``."""
        if not self.columns:
            for name in COLUMNS:
                self.add_column(name, key=name)
        if not self.row_count:
            for i, t in feed.trials.items():
                self.add_row(Text(str(i), justify="right"), t.configuration, Text(str(t.seed), justify="right"),
                             *self._moving_cells(feed, i), key=str(i))
            return
        for i in sorted(trials or ()):
            for column, cell in zip(COLUMNS[3:], self._moving_cells(feed, i)):
                self.update_cell(str(i), column, cell, update_width=True)

    @staticmethod
    def _moving_cells(feed: SweepFeed, trial: int) -> tuple[Text, ...]:
        state = feed.states.get(trial)
        if state is None:
            return Text(""), Text(""), Text(""), Text("")
        return (Text(state.status, style=STYLES.get(state.status, "")),
                Text(fmt_progress(feed.progress(trial)), justify="right"),
                Text(fmt_return(state.last_return), justify="right"),
                Text(fmt_return(state.final_eval), justify="right"))

    def current_trial(self) -> int | None:
        key = cursor_key(self)
        return None if key is None else int(key)
