"""What the dashboard knows about one run: the series its charts draw and its status.

Built either from live events (``apply``) or from the run store (``from_store``), so a
finished run opened from the runs list looks exactly like the live view did.
"""

from __future__ import annotations

import json
import math
import time
from collections import deque
from dataclasses import dataclass, field

from app.stats import ROLLING_WINDOW
from ddpg.configuration.models import RunConfig, stored_config
from ddpg.run.events import Episode, Eval, Event, Finished, RunStarted, Update

RATE_WINDOW_S = 30.0  # steps/s is measured over the last half minute of arrivals


@dataclass
class Series:
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)

    def add(self, x: float, y: float | None) -> None:
        if y is not None and math.isfinite(y):
            self.x.append(x)
            self.y.append(y)

    def __len__(self) -> int:
        return len(self.x)


class RateMeter:
    """Steps per second over a sliding window of (time, step) samples; pauses excluded."""

    def __init__(self, window_s: float = RATE_WINDOW_S):
        self.window_s = window_s
        self.samples: deque[tuple[float, int]] = deque()

    def add(self, now: float, step: int) -> None:
        self.samples.append((now, step))
        while len(self.samples) > 2 and now - self.samples[0][0] > self.window_s:
            self.samples.popleft()

    def reset(self) -> None:
        self.samples.clear()

    def rate(self) -> float | None:
        if len(self.samples) < 2:
            return None
        (t0, s0), (t1, s1) = self.samples[0], self.samples[-1]
        return (s1 - s0) / (t1 - t0) if t1 > t0 and s1 > s0 else None


class RunHistory:
    def __init__(self, run_id: str, config: RunConfig, status: str = "running", message: str | None = None):
        self.run_id = run_id
        self.config = config
        # The buffer's parts and level, as the run's strategy declares them (StrategyModel).
        self.parts = type(config.buffer.strategy).buffer_parts
        self.level = type(config.buffer.strategy).buffer_level
        self.status = status
        self.message = message
        self.step = 0
        self.episode = 0
        self.returns = Series()
        self.rolling = Series()
        self._window: deque[float] = deque(maxlen=ROLLING_WINDOW)
        # Episode distances (the body's x progress) and their rolling mean, for envs that report one.
        self.distance = Series()
        self._distance_window: deque[float] = deque(maxlen=ROLLING_WINDOW)
        self.fill = {part.name: Series() for part in self.parts}  # each part's count over steps
        self.threshold = Series()  # the level's value over steps, for a strategy that declares one
        self.last_threshold: float | None = None
        self.evals: list[Eval] = []
        self.critic_loss = Series()
        self.actor_loss = Series()
        self.mean_q = Series()
        self._episode_steps = 0
        self._episode_seconds = 0.0
        self._live_rate = RateMeter()
        self.version = 0  # bumped on every change, so a chart redraws only when it must
        self.versions = {"episodes": 0, "evals": 0, "updates": 0}  # the same, per kind of row

    # -- building ----------------------------------------------------------------------------
    def apply(self, event: Event, now: float | None = None) -> None:
        if isinstance(event, RunStarted):
            self.status = "running"
        elif isinstance(event, Episode):
            self._add_episode(event.episode, event.step, event.return_, event.length, event.fill,
                              event.threshold, event.steps_per_second, event.distance)
            self._live_rate.add(time.monotonic() if now is None else now, event.step)
        elif isinstance(event, Eval):
            self._add_eval(event)
        elif isinstance(event, Update):
            self._add_update(event.step, event.critic_loss, event.actor_loss, event.mean_q)
        elif isinstance(event, Finished):
            self.status, self.message = event.status, event.message
            self.step = max(self.step, event.step)
        self.version += 1

    def _add_episode(self, episode, step, return_, length, fill, threshold, sps, distance=None) -> None:
        self.versions["episodes"] += 1
        self.episode, self.step = episode, max(self.step, step)
        self.returns.add(episode, return_)
        self._window.append(return_)
        self.rolling.add(episode, sum(self._window) / len(self._window))
        for name, series in self.fill.items():
            series.add(step, fill.get(name))
        if threshold is not None and math.isfinite(threshold):
            self.threshold.add(step, threshold)
            self.last_threshold = threshold
        if distance is not None:
            self._distance_window.append(distance)
            self.distance.add(episode, sum(self._distance_window) / len(self._distance_window))
        if sps and sps > 0:
            self._episode_steps += length
            self._episode_seconds += length / sps

    def _add_eval(self, point: Eval) -> None:
        self.versions["evals"] += 1
        self.evals.append(point)
        self.step = max(self.step, point.step)

    def _add_update(self, step, critic_loss, actor_loss, mean_q) -> None:
        self.versions["updates"] += 1
        self.step = max(self.step, step)
        self.critic_loss.add(step, critic_loss)
        self.actor_loss.add(step, actor_loss)
        self.mean_q.add(step, mean_q)

    @classmethod
    def from_store(cls, store, run_id: str) -> "RunHistory":
        row = store.get_run(run_id)
        history = cls(run_id, stored_config(row.config_json), row.status, row.message)
        history.reload(store)
        return history

    def reload(self, store) -> None:
        """Rebuild from the store (for a run another process is writing, or a finished one)."""
        row = store.get_run(self.run_id)
        fresh = RunHistory(self.run_id, self.config, row.status, row.message)
        for r in store.episodes(self.run_id):
            fresh._add_episode(r["episode"], r["step"], r["return"], r["length"], json.loads(r["fill_json"]),
                               r["threshold"], r["steps_per_second"], r["distance"])
        for r in store.evals(self.run_id):
            fresh._add_eval(Eval(r["step"], r["episode"], r["mean_return"], r["std_return"],
                                 r["q_estimate"], r["discounted_return"], tuple(json.loads(r["returns_json"])),
                                 r["value_states"]))
        for r in store.updates(self.run_id):
            fresh._add_update(r["step"], r["critic_loss"], r["actor_loss"], r["mean_q"])
        fresh.step = max(fresh.step, row.steps)
        before = (self._shape(), self.versions, self.version)
        self.__dict__.update(fresh.__dict__)
        shape, versions, version = before
        changed = self._shape() != shape
        self.versions = {k: v + changed for k, v in versions.items()}
        self.version = version + changed

    def _shape(self) -> tuple:
        return (len(self.returns), len(self.evals), len(self.critic_loss), self.status, self.step)

    # -- what the status line shows -----------------------------------------------------------
    @property
    def active(self) -> bool:
        return self.status == "running"

    @property
    def best_evaluation(self) -> Eval | None:
        """The evaluation whose policy is best_policy.pt: the first of the highest mean returns."""
        scored = [e for e in self.evals if e.mean_return is not None and math.isfinite(e.mean_return)]
        return max(scored, key=lambda e: (e.mean_return, -e.step)) if scored else None

    @property
    def best_eval(self) -> float | None:
        best = self.best_evaluation
        return None if best is None else best.mean_return

    @property
    def total_steps(self) -> int | None:
        return self.config.train.steps

    @property
    def total_episodes(self) -> int | None:
        return self.config.train.episodes

    def progress(self) -> tuple[float, float]:
        """(done, total) in the unit of the budget."""
        if self.total_steps is not None:
            return float(min(self.step, self.total_steps)), float(self.total_steps)
        total = float(self.total_episodes or 1)
        return float(min(self.episode, total)), total

    def pause_rate(self) -> None:
        """Time spent paused must not count against steps/s."""
        self._live_rate.reset()

    def steps_per_second(self) -> float | None:
        """Live: measured over the last half minute. Otherwise: env steps over episode time."""
        if self.active:
            live = self._live_rate.rate()
            if live is not None:
                return live
        return self._episode_steps / self._episode_seconds if self._episode_seconds > 0 else None

    def eta_seconds(self) -> float | None:
        rate = self.steps_per_second()
        if not self.active or not rate:
            return None
        if self.total_steps is not None:
            return max(0.0, (self.total_steps - self.step) / rate)
        if not self.episode:
            return None
        steps_per_episode = self.step / self.episode
        return max(0.0, (self.total_episodes - self.episode) * steps_per_episode / rate)
