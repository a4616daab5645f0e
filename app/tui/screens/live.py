"""The live view of one run: status, progress and four charts; pause, resume, stop, kill.

The same screen shows a finished run (from the store) or a run another process is
writing; only a run this dashboard started can be controlled.
"""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid
from textual.screen import Screen
from textual.widgets import Footer, Static

from app.tui.history import RunHistory
from app.tui.messages import RunEnded, RunUpdated
from app.tui.widgets.buffer_chart import BufferChart
from app.tui.widgets.loss_chart import LossChart
from app.tui.widgets.return_chart import ReturnChart
from app.tui.widgets.run_progress import RunProgress
from app.tui.widgets.status_line import StatusLine
from app.tui.widgets.value_chart import ValueChart

# Each chart is looked at once a second, one chart per tick, so a redraw (10-20 ms of
# plotext and ANSI parsing) never stacks up with the others in front of a key press.
CHART_TICK_S = 0.25
STATUS_REFRESH_S = 0.5
STORE_POLL_S = 2.0  # a run written by another process is re-read this often


class LiveScreen(Screen):
    HORIZONTAL_BREAKPOINTS = [(0, "-narrow"), (70, "-wide")]
    VERTICAL_BREAKPOINTS = [(0, "-short"), (20, "-tall")]
    BINDINGS = [
        Binding("p", "pause", "Pause", tooltip="pause training (takes effect at the next event the trainer yields)"),
        Binding("p", "resume", "Resume", tooltip="resume training"),
        Binding("s", "stop", "Stop", tooltip="stop at the end of the running episode; the run is kept, marked interrupted"),
        Binding("K", "kill", "Kill", tooltip="kill the training process now; the run is kept, marked interrupted"),
        Binding("n", "app.new_run", "New run", tooltip="configure another run (starts from this one's settings)"),
        Binding("r", "app.show_runs", "Runs", tooltip="the runs in the store"),
        Binding("v", "view_agent", "Agent", tooltip="watch the run's best policy (p there: its final one, its latest checkpoint's)"),
        Binding("escape", "app.back", "Back", show=False, tooltip="back to the previous screen"),
        Binding("q", "app.quit", "Quit", tooltip="quit (asks while training runs)"),
    ]

    def __init__(self, history: RunHistory, run=None, *, external: bool = False):
        """``run``: the ``RecordedRun`` when this dashboard drives it; ``external``: another
        process writes the run, so re-read it from the store while it is running."""
        super().__init__()
        self.history = history
        self.run = run
        self.external = external
        self._shown: tuple = ()

    @property
    def run_id(self) -> str:
        return self.history.run_id

    def titles(self) -> list[Text]:
        """The run's title, longest first: the screen shows the first that fits its width."""
        h, c = self.history, self.history.config
        budget = f"{c.train.steps:,} steps" if c.train.steps else f"{c.train.episodes:,} episodes"
        strategy = c.buffer.strategy
        parts = [[c.env.id, c.strategy_summary(), budget, f"seed {c.train.seed}"],
                 [c.env.id, strategy.short_summary(), budget, f"seed {c.train.seed}"],
                 [c.env.id, strategy.short_summary(), f"seed {c.train.seed}"],
                 [strategy.short_summary()]]
        return [Text.assemble((h.run_id, "bold"), "".join(f" · {p}" for p in rest)) for rest in parts]

    def on_resize(self) -> None:
        room = self.size.width - 2  # the title's padding
        fitting = next((t for t in self.titles() if t.cell_len <= room), self.titles()[-1])
        self.query_one("#run-title", Static).update(fitting)

    def compose(self) -> ComposeResult:
        yield Static(self.titles()[0], id="run-title")
        yield StatusLine(id="status")
        yield Static(id="error", markup=False)
        yield RunProgress(id="progress")
        with Grid(id="charts"):
            yield ReturnChart(id="returns")
            yield BufferChart(id="buffer")
            yield LossChart(id="losses")
            yield ValueChart(id="values")
        yield Footer(show_command_palette=False)

    def on_mount(self) -> None:
        for chart in self.charts:
            chart.show(self.history)
        self.show_status()
        self._next_chart = 0
        self._status_dirty = False
        self.set_interval(CHART_TICK_S, self.refresh_next_chart)
        self.set_interval(STATUS_REFRESH_S, self._refresh_status_if_dirty)
        if self.external:
            self.set_interval(STORE_POLL_S, self.poll_store)

    @property
    def charts(self):
        return [self.query_one(f"#{name}") for name in ("returns", "buffer", "losses", "values")]

    # -- updates -------------------------------------------------------------------------------
    def refresh_charts(self) -> None:
        for chart in self.charts:
            chart.refresh_if_changed()

    def refresh_next_chart(self) -> None:
        charts = self.charts
        self._next_chart = (self._next_chart + 1) % len(charts)
        charts[self._next_chart].refresh_if_changed()

    def _refresh_status_if_dirty(self) -> None:
        if self._status_dirty:
            self.show_status()

    def poll_store(self) -> None:
        if self.history.active:
            self.history.reload(self.app.store)
            self.show_status()

    def on_screen_resume(self) -> None:
        self.show_status()

    def on_run_updated(self, message: RunUpdated) -> None:
        if message.run_id == self.run_id:
            self._status_dirty = True

    def on_run_ended(self, message: RunEnded) -> None:
        if message.run_id == self.run_id:
            self.show_status()
            self.refresh_charts()

    def show_status(self) -> None:
        self._status_dirty = False
        process = self.run.process if self.run else None
        paused = bool(process and process.paused)
        stopping = bool(process and process.stopping)
        self.query_one(StatusLine).show(self.history, paused=paused, stopping=stopping)
        self.query_one(RunProgress).show(self.history)
        failed = self.history.status == "failed"
        error_text = f"✖ training failed: {self.history.message or 'no message'}" if failed else ""
        controls = (self.history.status, paused, stopping, bool(self.run and self.run.active))
        if (error_text, controls) != self._shown:  # both relayout the screen: only on change
            self._shown = (error_text, controls)
            error = self.query_one("#error", Static)
            error.update(error_text)
            error.display = failed
            self.refresh_bindings()

    # -- control -------------------------------------------------------------------------------
    def check_action(self, action: str, parameters) -> bool | None:
        controllable = self.run is not None and self.run.active and self.history.active
        process = self.run.process if self.run else None
        if action == "pause":
            return controllable and not process.paused and not process.stopping
        if action == "resume":
            return controllable and process.paused and not process.stopping
        if action in ("stop", "kill"):
            return controllable and not (action == "stop" and process.stopping)
        return True

    def action_view_agent(self) -> None:
        self.app.watch_agent(self.run_id)

    def action_pause(self) -> None:
        self.run.process.pause()
        self.history.pause_rate()
        self.show_status()

    def action_resume(self) -> None:
        self.history.pause_rate()
        self.run.process.resume()
        self.show_status()

    def action_stop(self) -> None:
        self.run.process.stop()
        self.notify("stopping at the end of the running episode", timeout=4)
        self.show_status()

    def action_kill(self) -> None:
        self.run.process.kill()
        self.show_status()
