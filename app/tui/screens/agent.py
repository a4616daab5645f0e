"""Watch a run's policy: noise-free episodes of its best or final policy or its checkpoint,
drawn in half blocks."""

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
from ddpg.checkpoints.names import BEST, FINAL, LATEST

FPS = 20
SOURCES = (("best policy", BEST), ("final policy", FINAL), ("latest checkpoint", LATEST))


def playable(run_dir: Path) -> list[tuple[str, Path]]:
    """What of the run there is to play, best first: its policy files and its checkpoint."""
    return [(label, run_dir / name) for label, name in SOURCES if (run_dir / name).exists()]


class AgentScreen(Screen):
    """Plays the run's best policy where it has one; ``p`` turns to its final policy and its
    latest checkpoint's in turn."""

    BINDINGS = [
        Binding("space", "replay", "Replay", tooltip="play the evaluation episode again"),
        Binding("p", "next_policy", "Policy", tooltip="play the best policy, the final one or the latest checkpoint's"),
        Binding("escape", "app.back", "Back", tooltip="back to the previous screen"),
        Binding("q", "app.quit", "Quit"),
    ]

    def __init__(self, run_id: str, run_dir: Path, *, seed: int = 0, max_steps: int | None = None):
        super().__init__()
        self.run_id, self.seed, self.max_steps = run_id, seed, max_steps
        self.sources = playable(run_dir)
        self.current = 0

    def compose(self) -> ComposeResult:
        yield Static(id="agent-status")
        yield AgentView()
        yield Footer()

    def on_mount(self) -> None:
        self.action_replay()

    def action_replay(self) -> None:
        self.play()

    def action_next_policy(self) -> None:
        self.current = (self.current + 1) % len(self.sources)
        self.play()

    @property
    def playing(self) -> str:
        return self.sources[self.current][0]

    @work(thread=True, exclusive=True, exit_on_error=False)
    def play(self) -> None:
        from ddpg.run.render import policy_file_frames, policy_frames

        label, path = self.sources[self.current]
        frames = policy_frames if path.name == LATEST else policy_file_frames
        worker = get_current_worker()
        for frame in frames(path, seed=self.seed, max_steps=self.max_steps):
            if worker.is_cancelled:
                return
            started = time.perf_counter()
            status = Text(f" run {self.run_id} · {label}, no noise · step {frame.step}"
                          f" · return {frame.episode_return:,.1f}"
                          + (" · p: another policy" if len(self.sources) > 1 else ""))
            self.app.call_from_thread(self._show, frame.rgb, status)
            time.sleep(max(0.0, 1 / FPS - (time.perf_counter() - started)))

    def _show(self, rgb, status: Text) -> None:
        self.query_one("#agent-status", Static).update(status)
        self.query_one(AgentView).show(rgb)

    def on_worker_state_changed(self, event) -> None:
        if event.worker.error is not None:
            self.notify(f"cannot play the policy: {event.worker.error}", severity="error")
