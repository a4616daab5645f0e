"""Watch a run's policy: noise-free episodes from its checkpoint, drawn in half blocks."""

from __future__ import annotations

import time
from pathlib import Path

from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.screen import Screen
from textual.widgets import Footer, Static
from textual.worker import get_current_worker

from app.tui.widgets.agent_view import AgentView

FPS = 20


class AgentScreen(Screen):
    BINDINGS = [
        Binding("space", "replay", "Replay", tooltip="play the evaluation episode again"),
        Binding("escape", "app.back", "Back", tooltip="back to the previous screen"),
        Binding("q", "app.quit", "Quit"),
    ]

    def __init__(self, run_id: str, checkpoint: Path, *, seed: int = 0, max_steps: int | None = None):
        super().__init__()
        self.run_id, self.checkpoint, self.seed, self.max_steps = run_id, checkpoint, seed, max_steps

    def compose(self) -> ComposeResult:
        yield Static(id="agent-status")
        yield AgentView()
        yield Footer()

    def on_mount(self) -> None:
        self.action_replay()

    def action_replay(self) -> None:
        self.play()

    @work(thread=True, exclusive=True, exit_on_error=False)
    def play(self) -> None:
        from ddpg.run.render import policy_frames

        worker = get_current_worker()
        for frame in policy_frames(self.checkpoint, seed=self.seed, max_steps=self.max_steps):
            if worker.is_cancelled:
                return
            started = time.perf_counter()
            status = Text(f" run {self.run_id} · checkpoint policy, no noise · step {frame.step}"
                          f" · return {frame.episode_return:,.1f}")
            self.app.call_from_thread(self._show, frame.rgb, status)
            time.sleep(max(0.0, 1 / FPS - (time.perf_counter() - started)))

    def _show(self, rgb, status: Text) -> None:
        self.query_one("#agent-status", Static).update(status)
        self.query_one(AgentView).show(rgb)

    def on_worker_state_changed(self, event) -> None:
        if event.worker.error is not None:
            self.notify(f"cannot play the policy: {event.worker.error}", severity="error")
