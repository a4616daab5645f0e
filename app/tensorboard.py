"""``--tensorboard DIR``: a sink that writes each run's events as TensorBoard scalars in
``DIR/RUN_ID/``, so ``tensorboard --logdir DIR`` shows one run per run id; the x axis is the
env step.

A resumed run (RunStarted.start_step = S) writes a new event file that opens with a
SessionLog.START at step S + 1: TensorBoard's Python reader then drops whatever the stopped
process had written after its checkpoint, and the data server (rustboard) drops a tag's
points from the step at which the replay writes that tag again. Either way each step shows once.
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

from app.tfevents import EventFile
from ddpg.events import Checkpoint, Episode, Eval, Event, Finished, RunStarted, Update

FLUSH_S = 10.0  # a live `tensorboard` sees new points within this, besides at each checkpoint


def scalars(event: Event) -> dict[str, float]:
    """The TensorBoard tags and values of one trainer event (none for the others)."""
    if isinstance(event, Episode):
        out = {"episode/return": event.return_, "episode/length": event.length,
               "speed/steps_per_second": event.steps_per_second,
               "buffer/size": sum(event.fill.values())}
        out.update({f"buffer/fill_{part}": n for part, n in event.fill.items() if part != "all"})
        if event.threshold is not None and math.isfinite(event.threshold):  # -inf: no returns yet
            out["buffer/threshold"] = event.threshold
        return out
    if isinstance(event, Update):
        return {"loss/critic": event.critic_loss, "loss/actor": event.actor_loss, "q/mean": event.mean_q}
    if isinstance(event, Eval):
        return {"eval/mean_return": event.mean_return, "eval/std_return": event.std_return,
                "eval/q_estimate": event.q_estimate, "eval/discounted_return": event.discounted_return}
    return {}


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
    """Called with each event of run ``run_id``; a new event file at each RunStarted, flushed
    at checkpoints, closed at Finished. A write error stops the writing, not the run."""

    def __init__(self, log_dir: Path, run_id: str):
        self.folder = Path(log_dir) / run_id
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
            return
        if self.file is None:  # a run that failed before it started has nothing to plot
            return
        values = scalars(event)
        if values:
            self.file.scalars(event.step, values)
        if isinstance(event, Finished):
            self._close()
        elif isinstance(event, Checkpoint):
            self._flush(durable=True)  # what precedes a checkpoint is never written again
        elif time.monotonic() - self._flushed > FLUSH_S:
            self._flush()

    def _flush(self, durable: bool = False) -> None:
        self.file.flush(durable=durable)
        self._flushed = time.monotonic()

    def _close(self) -> None:
        if self.file is not None:
            file, self.file = self.file, None
            file.close()
