"""A headless run's progress as this process sees it: the rate over recent episodes (not since
the run began, which a resume would inflate), the ETA from it, warm-up shown as warm-up; drawn
as a Rich bar on a terminal or as plain lines at an interval otherwise."""

from __future__ import annotations

import os
import time
from collections import deque
from datetime import timedelta

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn

from app.stats import ROLLING_WINDOW
from ddpg.run.events import Episode, Event, Finished, RunStarted

PROGRESS_EVERY_S = 10.0  # without a terminal: a line at the first episode end after each interval
PROGRESS_EVERY_VARIABLE = "DDPG_TUI_PROGRESS_EVERY"  # seconds, overriding PROGRESS_EVERY_S
RATE_WINDOW_S = 30.0  # steps/s over the episodes of about the last half minute


def show_number(value: float | None, digits: int = 1) -> str:
    """A return as people read it: one decimal, thousands grouped, "–" for none."""
    return "–" if value is None or value != value else f"{value:,.{digits}f}"


def progress_every_s() -> float:
    try:
        return float(os.environ.get(PROGRESS_EVERY_VARIABLE, PROGRESS_EVERY_S))
    except ValueError:
        return PROGRESS_EVERY_S


class RunSummary:
    """What this process saw of a run: where it (re)started, its episodes, how it ended."""

    def __init__(self) -> None:
        self.started = time.perf_counter()
        self.ended: float | None = None
        self.last_episode_end: tuple[int, float] | None = None  # (step, time)
        self.episode = self.step = 0
        self.returns: deque[float] = deque(maxlen=ROLLING_WINDOW)
        self.finished: Finished | None = None
        self.run_started: RunStarted | None = None

    def __call__(self, event: Event) -> None:
        if isinstance(event, RunStarted):
            self.run_started, self.started = event, time.perf_counter()
            self.step, self.episode = event.start_step, event.start_episode
        elif isinstance(event, Episode):
            self.episode, self.step = event.episode, event.step
            self.last_episode_end = event.step, time.perf_counter()
            self.returns.append(event.return_)
        elif isinstance(event, Finished):
            self.finished, self.ended = event, time.perf_counter()
            self.step, self.episode = event.step, event.episode

    @property
    def resumed(self) -> bool:
        return self.run_started is not None and self.run_started.start_step > 0

    @property
    def rolling_return(self) -> float | None:
        return sum(self.returns) / len(self.returns) if self.returns else None

    @property
    def wall_time(self) -> float:
        return (self.ended or time.perf_counter()) - self.started

    @property
    def steps_per_second(self) -> float | None:
        """Over the episodes this process trained (a resumed run's earlier steps took no time
        here), the final evaluations left out."""
        if self.last_episode_end is None:
            return None
        step, when = self.last_episode_end
        first = self.run_started.start_step if self.run_started else 0
        return (step - first) / max(when - self.started, 1e-9)


class Pace:
    """Steps/s over the episodes of the last RATE_WINDOW_S seconds this process trained, and
    the ETA from it. Warm-up's random steps run far faster than training: they are shown as
    warm-up and left out of the rate."""

    def __init__(self, started: RunStarted, warmup_steps: int):
        self.warmup_steps = warmup_steps
        self.total_steps, self.total_episodes = started.total_steps, started.total_episodes
        self.step, self.episode = started.start_step, started.start_episode
        self.window = deque([(time.perf_counter(), self.step, self.episode)])

    @property
    def warming_up(self) -> bool:
        return self.step < self.warmup_steps

    def episode_ended(self, event: Episode) -> None:
        now = time.perf_counter()
        if self.warming_up:
            self.window.clear()
        self.step, self.episode = event.step, event.episode
        self.window.append((now, self.step, self.episode))
        while len(self.window) > 2 and self.window[1][0] <= now - RATE_WINDOW_S:
            self.window.popleft()

    def rate(self) -> float | None:
        (t0, s0, _), (t1, s1, _) = self.window[0], self.window[-1]
        return (s1 - s0) / (t1 - t0) if t1 > t0 and not self.warming_up else None

    def eta(self) -> float | None:
        (t0, s0, e0), (t1, s1, e1) = self.window[0], self.window[-1]
        if self.total_steps is not None:
            left, done = self.total_steps - s1, s1 - s0
        else:
            left, done = self.total_episodes - e1, e1 - e0
        return left * (t1 - t0) / done if done and not self.warming_up else None

    def fields(self, summary: RunSummary) -> dict[str, str]:
        """The progress shown, piece by piece (an empty piece is left out)."""
        rate, eta = self.rate(), self.eta()
        returns = summary.returns
        return {
            "position": f"ep {self.episode:,}{_of(self.total_episodes)} · step {self.step:,}{_of(self.total_steps)}",
            "pace": (f"warm-up {self.step:,}/{self.warmup_steps:,}" if self.warming_up
                     else f"{rate:,.0f} steps/s" if rate else "- steps/s"),
            "eta": f"ETA {timedelta(seconds=round(eta))}" if eta is not None else "",
            "return": f"return {show_number(returns[-1] if returns else None)}",
            "rolling": f"avg{len(returns)} {show_number(summary.rolling_return)}" if returns else "",
        }


def _of(total: int | None) -> str:
    return f"/{total:,}" if total is not None else ""


class ProgressBar:
    """On a terminal: a Rich progress bar over the run's budget (episodes or steps)."""

    def __init__(self, console: Console, summary: RunSummary, warmup_steps: int):
        self.summary, self.warmup_steps = summary, warmup_steps
        self.progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                                 *(TextColumn(f"{{task.fields[{name}]}}", markup=False)
                                   for name in ("position", "pace", "return", "rolling", "eta")),
                                 console=console, transient=False)
        self.task = self.pace = None

    def __call__(self, event: Event) -> None:
        if isinstance(event, RunStarted):
            self.pace = Pace(event, self.warmup_steps)
            by_steps = event.total_steps is not None
            self.task = self.progress.add_task(
                event.env_id, total=event.total_steps if by_steps else event.total_episodes,
                completed=event.start_step if by_steps else event.start_episode, **self.pace.fields(self.summary))
            self.progress.start()
        elif self.task is None:
            return
        elif isinstance(event, Episode):
            self.pace.episode_ended(event)
            by_steps = self.pace.total_steps is not None
            self.progress.update(self.task, completed=event.step if by_steps else event.episode,
                                 **self.pace.fields(self.summary))
        elif isinstance(event, Finished):
            if event.status == "finished":
                self.progress.update(self.task, completed=self.progress.tasks[0].total)
            self.progress.stop()


class ProgressLines:
    """Without a terminal (a log, CI): a plain line on ``out`` at the first episode end after
    each ``every_s`` seconds, never cut to a width."""

    def __init__(self, out, summary: RunSummary, warmup_steps: int, every_s: float):
        self.out, self.summary, self.warmup_steps, self.every_s = out, summary, warmup_steps, every_s
        self.pace: Pace | None = None
        self.env_id, self.last_line = "", -float("inf")

    def __call__(self, event: Event) -> None:
        if isinstance(event, RunStarted):
            self.pace, self.env_id = Pace(event, self.warmup_steps), event.env_id
        elif isinstance(event, Episode) and self.pace is not None:
            self.pace.episode_ended(event)
            now = time.perf_counter()
            if now - self.last_line >= self.every_s:
                self.last_line = now
                pieces = [self.env_id, *self.pace.fields(self.summary).values()]
                self.out.write(" · ".join(filter(None, pieces)) + "\n")
                self.out.flush()
