"""The dashboard app: owns the run store, the training processes and their histories.

Events from the children are drained in a timer on the UI's own loop (never one
``call_from_thread`` per step): each tick records whatever arrived into the store, applies
it to the run's history and posts one coalescing ``RunUpdated`` per run to its screens.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from textual.app import App
from textual.binding import Binding

from app.store import RunStore, StoreError
from app.training_child import child_main
from app.training_process import RecordedRun
from app.tui.history import RunHistory
from app.tui.messages import RunEnded, RunUpdated
from app.tui.screens.configure import ConfigureScreen
from app.tui.screens.confirm import ConfirmScreen
from app.tui.screens.help import HelpScreen, Sections
from app.tui.screens.live import LiveScreen
from app.tui.screens.overlay import OverlayScreen
from app.tui.screens.runs import RunsScreen
from app.tui.screens.sweeps import SweepsScreen
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Finished

POLL_S = 0.2  # how often the children's queues are drained
QUIT_MESSAGE = "stopped when the dashboard quit"


class DashboardApp(App, inherit_bindings=False):
    CSS_PATH = "app.tcss"
    TITLE = "ddpg-tui"
    BINDINGS = [
        # Not a priority binding, so a screen may show it in its footer (the configure form does).
        Binding("ctrl+q", "quit", "Quit", show=False, tooltip="quit (asks while training runs)"),
        Binding("ctrl+c", "help_quit", show=False, system=True),
        Binding("question_mark,f1", "help", "Help", tooltip="this help"),
        Binding("ctrl+t", "toggle_theme", "Theme", tooltip="switch between the dark and the light theme"),
        # Priority, so focus moves as the app reads the key: keys typed right after it (a paste,
        # a busy machine) then go to the next field. As the screen's own binding, Tab would
        # first wait in the focused widget's queue behind them.
        Binding("tab", "focus_next", "Next field", show=False, priority=True, tooltip="the next field"),
        Binding("shift+tab", "focus_previous", "Previous field", show=False, priority=True,
                tooltip="the previous field"),
    ]

    def __init__(self, store: RunStore, *, start: RunConfig | None = None, preset: str | None = None,
                 target: Callable[..., None] = child_main, theme: str | None = None,
                 watch: str | None = None, tensorboard: Path | bool = True, sweep: str | None = None,
                 study: str | None = None):
        super().__init__()
        self.store = store
        self.tensorboard = tensorboard  # where every run this dashboard starts writes for TensorBoard
        self.watch_run_id = watch
        self.watch_sweep_id = sweep
        self.watch_study_id = study
        self.start_config = start
        self.start_preset = preset
        self.target = target
        self.live_runs: dict[str, RecordedRun] = {}
        self.histories: dict[str, RunHistory] = {}
        self.first_run_id: str | None = None
        if theme:
            self.theme = theme

    def on_mount(self) -> None:
        self.set_interval(POLL_S, self.pump)
        if self.start_config is not None:
            self.start_run(self.start_config)
        elif self.watch_run_id is not None:
            self.push_screen(ConfigureScreen(preset=self.start_preset))
            self.watch_agent(self.watch_run_id)
        elif self.watch_sweep_id is not None:
            self.push_screen(SweepsScreen())  # escape goes from the sweep to the list of sweeps
            self.open_sweep(self.watch_sweep_id)
        elif self.watch_study_id is not None:
            self.push_screen(SweepsScreen())  # escape goes from the study to the list of sweeps and studies
            self.open_study(self.watch_study_id)
        else:
            self.push_screen(ConfigureScreen(preset=self.start_preset))

    # -- runs --------------------------------------------------------------------------------
    def start_run(self, config: RunConfig, *, replace_screen=None) -> str:
        run = RecordedRun(self.store, config, target=self.target, tensorboard=self.tensorboard).start()
        self.live_runs[run.run_id] = run
        history = RunHistory(run.run_id, config)
        self.histories[run.run_id] = history
        self.first_run_id = self.first_run_id or run.run_id
        screen = LiveScreen(history, run)
        if replace_screen is not None and replace_screen is self.screen:
            self.switch_screen(screen)
        else:
            self.push_screen(screen)
        self.pump()  # a run that could not even start says so at once
        return run.run_id

    def pump(self) -> None:
        for run_id, run in list(self.live_runs.items()):
            if not run.active:
                run.process.poll()  # reaps the finished child once it has exited
                continue
            events = run.pump()
            if not events:
                continue
            history = self.histories[run_id]
            for event in events:
                history.apply(event)
            self._post_to_screens(run_id, RunUpdated(run_id))
            last = events[-1]
            if isinstance(last, Finished):
                self._post_to_screens(run_id, RunEnded(run_id, last.status, last.message))
                self._announce(run_id, last)

    def _post_to_screens(self, run_id: str, message) -> None:
        for screen in self.screen_stack:
            if isinstance(screen, LiveScreen) and screen.run_id == run_id:
                screen.post_message(message)

    def _announce(self, run_id: str, finished: Finished) -> None:
        if finished.status == "failed":
            self.notify(f"run {run_id} failed: {finished.message}", title="training failed",
                        severity="error", timeout=15)
        elif finished.status == "interrupted":
            self.notify(f"run {run_id} stopped and kept as interrupted", timeout=6)
        else:
            self.notify(f"run {run_id} finished", timeout=6)

    @property
    def training(self) -> list[str]:
        return [run_id for run_id, run in self.live_runs.items() if run.active]

    def history_of(self, run_id: str) -> RunHistory:
        if run_id in self.histories:
            return self.histories[run_id]
        return RunHistory.from_store(self.store, run_id)

    def open_run(self, run_id: str) -> None:
        for screen in self.screen_stack:
            if isinstance(screen, LiveScreen) and screen.run_id == run_id:
                while self.screen is not screen:
                    self.pop_screen()
                return
        try:
            history = self.history_of(run_id)
        except StoreError as exc:
            self.notify(str(exc), severity="error")
            return
        run = self.live_runs.get(run_id)
        self.push_screen(LiveScreen(history, run, external=run is None and history.active))

    def watch_agent(self, run_id: str) -> None:
        """The run's policy played in the terminal: its best, where it has one (``p`` turns to
        its final policy and its latest checkpoint's)."""
        from app.tui.screens.agent import AgentScreen, playable

        run_dir = self.store.run_dir(run_id)
        if not playable(run_dir):
            self.notify(f"run {run_id} has no checkpoint yet", severity="warning", timeout=4)
            return
        self.push_screen(AgentScreen(run_id, run_dir))

    def overlay_runs(self, run_ids: list[str]) -> None:
        self.push_screen(OverlayScreen([self.history_of(r) for r in run_ids]))

    def open_sweep(self, sweep_id: str) -> None:
        """The sweep's trials and curves, followed while another process runs it."""
        from app.tui.screens.sweep import SweepScreen

        try:
            screen = SweepScreen.open(self.store.runs_dir, sweep_id)
        except StoreError as exc:
            self.notify(str(exc), severity="error")
            return
        self.push_screen(screen)

    def open_study(self, study_id: str) -> None:
        """The study's trials and best value so far, followed while its driver runs it."""
        from app.tui.screens.study import StudyScreen

        try:
            screen = StudyScreen.open(self.store.runs_dir, study_id)
        except StoreError as exc:
            self.notify(str(exc), severity="error")
            return
        self.push_screen(screen)

    # -- navigation ------------------------------------------------------------------------
    def action_new_run(self) -> None:
        current = self.screen
        config = current.history.config if isinstance(current, LiveScreen) else None
        self.push_screen(ConfigureScreen(config=config))

    def action_show_runs(self) -> None:
        for screen in self.screen_stack:
            if isinstance(screen, RunsScreen):
                while self.screen is not screen:
                    self.pop_screen()
                return
        self.push_screen(RunsScreen())

    def action_show_sweeps(self) -> None:
        for screen in self.screen_stack:
            if isinstance(screen, SweepsScreen):
                while self.screen is not screen:
                    self.pop_screen()
                return
        self.push_screen(SweepsScreen())

    def action_back(self) -> None:
        if len(self.screen_stack) > 2:  # the bottom one is Textual's empty default screen
            self.pop_screen()

    def action_help(self) -> None:
        if not isinstance(self.screen, HelpScreen):
            if not self.is_screen_installed("help"):
                self.install_screen(HelpScreen(help_sections()), "help")  # composed once: later openings are quick
            self.push_screen("help")

    def action_toggle_theme(self) -> None:
        self.theme = "textual-light" if self.current_theme.dark else "textual-dark"

    async def action_quit(self) -> None:
        training = self.training
        if not training:
            self.exit()
            return
        if isinstance(self.screen, ConfirmScreen):
            return

        def answered(yes: bool | None) -> None:
            if yes:
                self.abandon_runs()
                self.exit()

        what = "a run is" if len(training) == 1 else f"{len(training)} runs are"
        self.push_screen(ConfirmScreen(f"Quit? {what} still training.",
                                       "Quitting stops training now; the run is kept and marked interrupted."),
                         answered)

    def abandon_runs(self) -> None:
        for run_id in self.training:
            events = self.live_runs[run_id].abandon(QUIT_MESSAGE)
            for event in events:
                self.histories[run_id].apply(event)

    def on_unmount(self) -> None:
        self.abandon_runs()  # however the app ends, no child is left training unrecorded


def help_sections() -> Sections:
    """The help's key sections, read from the app and its screens."""
    from app.tui.screens.agent import AgentScreen
    from app.tui.screens.study import StudyScreen
    from app.tui.screens.sweep import SweepScreen

    palette = Binding("ctrl+p", "command_palette", "commands: themes, screenshots, keys")
    return [("everywhere", [*DashboardApp.BINDINGS, palette]), ("configure", ConfigureScreen.BINDINGS),
            ("live view", LiveScreen.BINDINGS), ("runs", RunsScreen.BINDINGS),
            ("sweeps", SweepsScreen.BINDINGS), ("sweep", SweepScreen.BINDINGS),
            ("study", StudyScreen.BINDINGS), ("policy view", AgentScreen.BINDINGS)]


def make_app(runs_dir: Path | str, *, start: RunConfig | None = None, preset: str | None = None,
             target: Callable[..., None] = child_main, theme: str | None = None,
             watch: str | None = None, tensorboard: Path | bool = True,
             sweep: str | None = None, study: str | None = None) -> DashboardApp:
    """The dashboard on the run store in ``runs_dir``: on the configure form (``preset`` fills
    it), straight on the live view of a new run of ``start``, or watching run ``watch``'s
    policy, or following sweep ``sweep`` or study ``study``. ``tensorboard``: where the runs
    it starts write for TensorBoard (``app.recording.tensorboard_writer``). Raises StoreError."""
    return DashboardApp(RunStore(runs_dir), start=start, preset=preset, target=target, theme=theme,
                        watch=watch, tensorboard=tensorboard, sweep=sweep, study=study)
