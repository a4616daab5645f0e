"""A sink that writes each run's events as TensorBoard scalars in ``LOG_DIR/RUN_ID/``: by
default the run's own folder in the store (``runs/RUN_ID/``), else ``--tensorboard DIR``; so
``tensorboard --logdir runs`` shows one run per run id, the x axis being the env step.

Beside the scalars, each run's file says what the run is (``RunAbout``): its readable name as
a text summary (``run/name``) and an HParams session whose hparams are the name, the run's
place in a sweep and its configuration's dotted fields; when the run ends, its final metrics
(``final/return``, ``final/eval``), which the HParams tab shows beside them.

A resumed run (RunStarted.start_step = S) writes a new event file that opens with a
SessionLog.START at step S + 1: TensorBoard's Python reader then drops whatever the stopped
process had written after its checkpoint, and the data server (rustboard) drops a tag's
points from the step at which the replay writes that tag again. Either way each step shows once.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from app.tfevents import HPARAMS_SUCCESS, EventFile, HParam, session_end_value, session_start_value, text_value
from ddpg.run.events import Checkpoint, Episode, Eval, Event, Finished, RunStarted, Update

FLUSH_S = 10.0  # a live `tensorboard` sees new points within this, besides at each checkpoint


def scalars(event: Event) -> dict[str, float]:
    """The TensorBoard tags and values of one trainer event (none for the others)."""
    if isinstance(event, Episode):
        out = {"episode/return": event.return_, "episode/length": event.length,
               "speed/steps_per_second": event.steps_per_second,
               "buffer/size": sum(event.fill.values())}
        if len(event.fill) > 1:  # a buffer of several parts (StrategyModel.buffer_parts): each one's count
            out.update({f"buffer/fill_{part}": n for part, n in event.fill.items()})
        if event.threshold is not None and math.isfinite(event.threshold):  # -inf: no returns yet
            out["buffer/threshold"] = event.threshold
        if event.distance is not None:
            out["episode/distance"] = event.distance
        return out
    if isinstance(event, Update):
        return {"loss/critic": event.critic_loss, "loss/actor": event.actor_loss, "q/mean": event.mean_q}
    if isinstance(event, Eval):
        out = {"eval/mean_return": event.mean_return, "eval/std_return": event.std_return,
               "eval/q_estimate": event.q_estimate, "eval/discounted_return": event.discounted_return}
        if event.value_states is not None:
            out["eval/value_states"] = event.value_states
        return out
    return {}


NAME_TAG = "run/name"


def run_name(env_id: str, label: str, seed: int) -> str:
    """``Pendulum-v1 · stratified x=-0.5 ratio=0.5 · seed 3``: as the dashboard's live view
    titles a run; ``label`` is the strategy's summary, or a sweep trial's configuration."""
    return f"{env_id} · {label} · seed {seed}"


def dotted_fields(config: Mapping[str, object], prefix: str = "") -> dict[str, HParam]:
    """A configuration's fields as HParams values, named by their dotted paths
    (``buffer.strategy.x``): lists as JSON text, unset (None) fields left out."""
    out: dict[str, HParam] = {}
    for name, value in config.items():
        if isinstance(value, Mapping):
            out.update(dotted_fields(value, f"{prefix}{name}."))
        elif isinstance(value, (list, tuple)):
            out[prefix + name] = json.dumps(value)
        elif value is not None:
            out[prefix + name] = value
    return out


@dataclass(frozen=True)
class RunAbout:
    """What a run's event files say besides its scalars. ``final_metrics`` is read when the
    run ends (tag -> value)."""

    name: str
    hparams: dict[str, HParam]
    final_metrics: Callable[[], dict[str, float]]

    @classmethod
    def of(cls, config: Mapping[str, object], strategy: str, tags: Mapping[str, object],
           final_metrics: Callable[[], dict[str, float]] = dict) -> "RunAbout":
        """A run of ``config`` (its JSON form) whose strategy reads ``strategy``; ``tags``:
        its place in a sweep (``sweep_id``, ``trial``, ``configuration``), or none."""
        label = str(tags.get("configuration") or strategy)
        name = run_name(config["env"]["id"], label, config["train"]["seed"])
        return cls(name, {"name": name, **dotted_fields(tags), **dotted_fields(config)}, final_metrics)


def check_log_dir(path: Path) -> None:
    """Raise ValueError unless ``path`` is a folder this process may write in, or may create."""
    existing = Path(path)
    while not os.path.lexists(existing):
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(f"{existing} is not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"{existing} is not writable")


class TensorBoardWriter:
    """Called with each event of run ``run_id``; a new event file at each RunStarted (opened
    with what ``about`` says), flushed at checkpoints, closed at Finished. A write error stops
    the writing, not the run."""

    def __init__(self, log_dir: Path, run_id: str, about: RunAbout | None = None):
        self.folder = Path(log_dir) / run_id
        self.about = about
        self.file: EventFile | None = None
        self.error: str | None = None
        self._flushed = time.monotonic()

    def __call__(self, event: Event) -> None:
        if self.error is None:
            self._guarded(self._write, event)

    def close(self) -> None:
        self._guarded(self._close)

    def _guarded(self, action, *args) -> None:
        try:
            action(*args)
        except OSError as exc:
            self.error = f"{type(exc).__name__}: {exc}"
            print(f"ddpg-tui: TensorBoard: cannot write {self.folder} ({self.error}); training goes on",
                  file=sys.stderr)
            file, self.file = self.file, None
            if file is not None:
                try:
                    file.close()
                except OSError:
                    pass

    def _write(self, event: Event) -> None:
        if isinstance(event, RunStarted):
            self._close()
            self.file = EventFile(self.folder)
            self.file.session_start(event.start_step + 1)
            if self.about is not None:  # at the marker's step: a step going back would purge points
                self.file.summary(event.start_step + 1, [
                    text_value(NAME_TAG, self.about.name),
                    session_start_value(self.about.hparams, time.time())])
            return
        if self.file is None:  # a run that failed before it started has nothing to plot
            return
        values = scalars(event)
        if values:
            self.file.scalars(event.step, values)
        if isinstance(event, Finished):
            self._finish(event)
            self._close()
        elif isinstance(event, Checkpoint):
            self._flush(durable=True)  # what precedes a checkpoint is never written again
        elif time.monotonic() - self._flushed > FLUSH_S:
            self._flush()

    def _finish(self, event: Finished) -> None:
        if self.about is None:
            return
        final = self.about.final_metrics()
        if final:
            self.file.scalars(event.step, final)
        if event.status == "finished":
            # Only a finished run ends its session: TensorBoard keeps a tag's first metadata,
            # so a failed run's end, written first, would outlive the resume that finishes it.
            self.file.summary(event.step, [session_end_value(HPARAMS_SUCCESS, time.time())])

    def _flush(self, durable: bool = False) -> None:
        self.file.flush(durable=durable)
        self._flushed = time.monotonic()

    def _close(self) -> None:
        if self.file is not None:
            file, self.file = self.file, None
            file.close()
