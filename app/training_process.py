"""The parent's side of a training run in a spawned child (``app.training_child``).

The parent only consumes: ``TrainingProcess.poll()`` drains whatever arrived without
blocking, and turns a child that died without a ``Finished`` event (exception, ``os._exit``,
a signal) into a ``Finished("failed")`` carrying the reason. ``RecordedRun`` adds the run
store (``app.recording``): the parent is the store's one writer.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import queue
import signal
import sys
from collections.abc import Callable
from pathlib import Path

from app.recording import RunRecorder
from app.training_child import LOG_NAME, child_main, child_population_main, position
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Event, Finished

_SPAWN = mp.get_context("spawn")


def _ensure_resource_tracker() -> None:
    """Start multiprocessing's helper process with a real stderr.

    Inside a Textual app ``sys.stderr`` is a capture object without a usable file
    descriptor, and the helper's first start would fail with "bad value(s) in fds_to_keep".
    """
    from multiprocessing import resource_tracker

    saved = sys.stderr
    try:
        saved.fileno()
    except (AttributeError, OSError, ValueError):
        sys.stderr = sys.__stderr__
    else:
        if saved.fileno() < 0:
            sys.stderr = sys.__stderr__
    try:
        resource_tracker.ensure_running()
    finally:
        sys.stderr = saved


def _exit_reason(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"the training process was killed by {name}"
    return f"the training process exited with code {exitcode} before the run ended"


def _log_tail(log_path: Path | None, lines: int = 1) -> str:
    if log_path is None or not log_path.is_file():
        return ""
    with log_path.open("rb") as f:
        f.seek(max(0, log_path.stat().st_size - 4096))
        text = f.read().decode("utf-8", "replace")
    tail = [line for line in text.splitlines() if line.strip()][-lines:]
    return " | ".join(tail)


class TrainingProcess:
    """One training run in a spawned child; control it with pause/resume/stop/kill."""

    members = 1

    def __init__(self, config: RunConfig, *, log_path: Path | None = None, checkpoint_dir: Path | None = None,
                 target: Callable[..., None] = child_main):
        self.config = config
        self._spawn(target, config.model_dump_json(), log_path, str(checkpoint_dir) if checkpoint_dir else None)

    def _spawn(self, target: Callable[..., None], payload: str, log_path: Path | None, checkpoints: str | None):
        self.log_path = log_path
        _ensure_resource_tracker()
        self._events = _SPAWN.Queue()
        self._running = _SPAWN.Event()
        self._running.set()
        self._stop = _SPAWN.Event()
        self._process = _SPAWN.Process(
            target=target,
            args=(payload, self._events, self._running, self._stop,
                  str(log_path) if log_path else None, os.getpid(), checkpoints),
            daemon=True,  # never outlive the dashboard
            name="ddpg-training",
        )
        self.finished: Finished | None = None  # (a population's: its last member's)
        self._kill_message: str | None = None
        self._open = {k: (0, 0) for k in range(self.members)}  # members not finished: (step, episode)

    # -- control ---------------------------------------------------------------------------
    def start(self) -> None:
        if self.log_path:
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._process.start()

    @property
    def pid(self) -> int | None:
        return self._process.pid

    @property
    def paused(self) -> bool:
        return not self._running.is_set()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    @property
    def active(self) -> bool:
        return self.finished is None

    def pause(self) -> None:
        self._running.clear()

    def resume(self) -> None:
        self._running.set()

    def stop(self) -> None:
        """Finish the running episode, then end the run as ``interrupted``."""
        self._stop.set()
        self._running.set()  # a paused child must wake up to reach the episode end

    def kill(self, message: str = "killed from the dashboard") -> None:
        """End the run now (``interrupted``); what the running episode collected is lost."""
        if self.finished is None and self._process.is_alive():
            self._kill_message = message
            self._process.kill()

    # -- events ----------------------------------------------------------------------------
    def poll(self, max_events: int = 10_000) -> list[Event]:
        """Every event that arrived since the last call, without blocking.

        Ends with a synthesized ``Finished`` when the child is gone without having sent one.
        """
        return [event for _, event in self.poll_members(max_events)]

    def poll_members(self, max_events: int = 10_000) -> list[tuple[int, Event]]:
        """``poll`` with each event's member (always 0 for a single run)."""
        out = self._drain(max_events)
        if self.finished is None and not self._process.is_alive() and len(out) < max_events:
            out += self._drain(max_events - len(out))  # what it flushed just before exiting
            if self.finished is None:
                self._process.join(1.0)
                if self._kill_message is not None:
                    status, message = "interrupted", self._kill_message
                else:
                    reason = _exit_reason(self._process.exitcode)
                    tail = _log_tail(self.log_path)
                    status, message = "failed", f"{reason}: {tail}" if tail else reason
                for k, (step, episode) in list(self._open.items()):
                    out.append((k, self._finish(k, Finished(status, step, episode, message))))
        if self.finished is not None and self._process.exitcode is None:
            self._process.join(0)  # reap the child once it is done, without waiting for it
        return out

    def _finish(self, k: int, event: Finished) -> Finished:
        del self._open[k]
        if not self._open:
            self.finished = event
        return event

    def _drain(self, limit: int) -> list[tuple[int, Event]]:
        out: list[tuple[int, Event]] = []
        while len(out) < limit and self.finished is None:
            try:
                item = self._events.get_nowait()
            except queue.Empty:
                break
            except (EOFError, OSError):  # the pipe broke with the child
                break
            k, event = item if self.members > 1 else (0, item)
            if k not in self._open:
                continue
            if isinstance(event, Finished):
                self._finish(k, event)
            else:
                self._open[k] = position(event, *self._open[k])
            out.append((k, event))
        return out

    def reap(self, timeout: float = 1.0) -> None:
        """Wait for the child to end, killing it if it does not within ``timeout``."""
        if self._process.is_alive():
            self._process.join(timeout)
        if self._process.is_alive():
            self._process.kill()
            self._process.join(timeout)

    def close(self, timeout: float = 5.0) -> None:
        """Reap the child (after ``Finished`` it only has to tear down) and release the queue."""
        self.reap(timeout)
        self._events.close()
        self._events.cancel_join_thread()


class PopulationProcess(TrainingProcess):
    """Fresh runs trained as one population in a spawned child (``child_population_main``);
    ``poll_members`` says whose each event is. The child's output goes to ``log_path``."""

    def __init__(self, configs: list[RunConfig], checkpoint_dirs: list[Path], *, log_path: Path | None = None):
        self.members, self.configs = len(configs), configs
        self._spawn(child_population_main, json.dumps([c.model_dump_json() for c in configs]), log_path,
                    json.dumps([str(d) for d in checkpoint_dirs]))


class RecordedRun:
    """A training process whose events the parent records into the run store and for
    TensorBoard (``app.recording.tensorboard_writer``: ``tensorboard``) as they arrive."""

    def __init__(self, store, config: RunConfig, *, target: Callable[..., None] = child_main,
                 tensorboard: Path | bool = True):
        self.store = store
        self.config = config
        self.run_id = store.create_run(config)
        self.recorder = RunRecorder(store, self.run_id, tensorboard=tensorboard)
        run_dir = store.run_dir(self.run_id)
        self.process = TrainingProcess(config, log_path=run_dir / LOG_NAME, checkpoint_dir=run_dir, target=target)
        self._pending: list[Event] = []

    def start(self) -> "RecordedRun":
        try:
            self.process.start()
        except Exception as exc:  # could not spawn at all: the run exists, and pump() reports it
            self.process.finished = Finished("failed", 0, 0, f"cannot start training: {exc}")
            self._pending.append(self.process.finished)
        return self

    @property
    def active(self) -> bool:
        return self.process.active

    def pump(self) -> list[Event]:
        """Record and return what arrived since the last call (see ``TrainingProcess.poll``)."""
        events, self._pending = [*self._pending, *self.process.poll()], []
        for event in events:
            self.recorder(event)
        return events

    def abandon(self, message: str) -> list[Event]:
        """Kill the child now (the dashboard is quitting); the run is marked interrupted."""
        self.process.kill(message)
        self.process.reap(timeout=2.0)
        events = self.pump()
        self.process.close()
        return events
