"""The run's progress through its budget (steps or episodes), as one line.

Drawn from Rich's progress bar: Textual's ProgressBar updates its percentage label as a
Static, which relayouts the screen on every update.
"""

from __future__ import annotations

from rich.progress_bar import ProgressBar as Bar
from rich.table import Table
from textual.widget import Widget

from app.tui.history import RunHistory


class RunProgress(Widget):
    DEFAULT_CSS = """
    RunProgress { width: 1fr; height: 1; }
    """

    def __init__(self, **kw):
        super().__init__(**kw)
        self.done, self.total = 0.0, 1.0

    @property
    def percentage(self) -> int:
        return int(100 * self.done / self.total) if self.total else 0

    def render(self):
        grid = Table.grid(expand=True)
        grid.add_column(ratio=1)
        grid.add_column(width=5, justify="right")
        grid.add_row(Bar(total=self.total, completed=self.done, style="bar.back", complete_style="bar.complete",
                         finished_style="bar.finished"), f"{self.percentage}%")
        return grid

    def show(self, history: RunHistory) -> None:
        done, total = history.progress()
        if (done, total) != (self.done, self.total):
            self.done, self.total = done, total
            self.refresh()
