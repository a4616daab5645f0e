"""One line under the title: state, episode, step, steps/s, ETA and the best evaluation."""

from __future__ import annotations

from rich.text import Text
from textual.widget import Widget

from app.tui.history import RunHistory

STATE_LABELS = {
    "running": "● running", "paused": "❚❚ paused", "stopping": "■ stopping…",
    "finished": "✔ finished", "interrupted": "■ interrupted", "failed": "✖ failed",
}


def format_duration(seconds: float | None) -> str:
    if seconds is None:
        return "–"
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    if hours:
        return f"{hours}h{minutes:02d}m"
    return f"{minutes}m{secs:02d}s" if minutes else f"{secs}s"


def run_state(history: RunHistory, paused: bool = False, stopping: bool = False) -> str:
    if history.active and stopping:
        return "stopping"
    if history.active and paused:
        return "paused"
    return history.status


class StatusLine(Widget):
    """A plain widget, not a Static: a Static's update relayouts the whole screen, and the
    status changes several times a second."""

    DEFAULT_CSS = """
    StatusLine { height: 1; width: 1fr; }
    """

    def __init__(self, **kw):
        super().__init__(**kw)
        self._text = Text()

    def render(self) -> Text:
        return self._text

    def show(self, history: RunHistory, *, paused: bool = False, stopping: bool = False) -> None:
        state = run_state(history, paused, stopping)
        for name in STATE_LABELS:
            self.set_class(name == state, f"-{name}")
        text = Text()
        text.append(STATE_LABELS.get(state, state), style="bold")
        budget = history.total_steps
        text.append(f"  ep {history.episode:,}")
        if history.total_episodes:
            text.append(f"/{history.total_episodes:,}")
        text.append(f" · step {history.step:,}")
        if budget:
            text.append(f"/{budget:,}")
        rate = history.steps_per_second()
        text.append(f" · {rate:,.0f} steps/s" if rate else " · – steps/s")
        if history.active:
            text.append(f" · ETA {'paused' if paused else format_duration(history.eta_seconds())}")
        best = history.best_eval
        text.append(f" · best eval {best:,.1f}" if best is not None else " · best eval –")
        if text.plain != self._text.plain:
            self._text = text
            self.refresh()
