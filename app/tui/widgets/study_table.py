"""A study's trials, one row each: state, value with its 95% interval over seeds, progress
through its runs' budgets, each searched parameter, and why it was pruned or failed (the
columns of ``ddpg-tui studies --watch``'s table).

A study's trials come one after another, so a poll adds the rows of new trials and rewrites
the cells of the trials that moved; the rest stay as they are.
"""

from __future__ import annotations

from rich.text import Text
from textual.widgets import DataTable

from app.tui.tables import cursor_key
from app.tuning.feed import StudyFeed
from app.tuning.listing import LEFT, trial_cells, trial_columns

STYLES = {"running": "bold", "complete": "", "pruned": "italic", "failed": "bold reverse"}


class StudyTable(DataTable):
    def __init__(self, **kw):
        super().__init__(cursor_type="row", zebra_stripes=True, **kw)
        self.keys: tuple[str, ...] = ()

    def show(self, feed: StudyFeed, trials: set[int] | None = None) -> None:
        """Add every trial's row, or add or rewrite those of ``trials``."""
        if not self.columns:
            self.keys = trial_columns(feed)
            for key in self.keys:
                self.add_column(key, key=key)
        for trial in sorted(feed.trials if trials is None else trials):
            cells = [Text(text, style=STYLES.get(text, "") if key == "state" else "",
                          justify="left" if key in LEFT else "right")
                     for key, text in zip(self.keys, trial_cells(feed, trial))]
            if str(trial) not in self.rows:
                self.add_row(*cells, key=str(trial))
                continue
            for key, cell in zip(self.keys[1:], cells[1:]):
                self.update_cell(str(trial), key, cell, update_width=True)

    def current_trial(self) -> int | None:
        key = cursor_key(self)
        return None if key is None else int(key)
