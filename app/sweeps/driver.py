"""The sweep driver: the store's only writer while a sweep runs.

A backend yields (trial index, event) pairs from wherever its trials train; the driver
records them as they arrive. A trial's first event, RunStarted, says where it (re)starts:
the driver drops the rows that trial wrote after that point (a driver that died mid-sweep
left them), so every episode is stored exactly once. ``--resume`` keeps finished trials and
runs the rest again, each from its last checkpoint.
"""

from __future__ import annotations

import fcntl
import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from app.signals import graceful_stop
from app.store import RunStore, StoreError
from app.sweeps.records import SweepRecords, TrialRow
from app.tensorboard import TensorBoardWriter
from ddpg.events import Episode, Event, Finished, RunStarted

Backend = Callable[[RunStore, list[TrialRow], Callable[[], bool]], Iterator[tuple[int, Event]]]


@contextmanager
def sweep_lock(store: RunStore, sweep_id: str):
    """One driver per sweep: a second one (say, a --resume while the first still runs) is refused."""
    path = store.runs_dir / f"{sweep_id}.lock"
    with open(path, "a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StoreError(f"sweep {sweep_id} is being driven by another process") from None
        yield


class SweepProgress:
    """One Rich progress bar for the whole sweep: trials ended of all, and what runs now."""

    def __init__(self, console: Console, sweep_id: str, trials: list[TrialRow], done: int):
        self.total = len(trials)
        self.done = done
        self.fraction: dict[int, float] = {}
        self.budget: dict[int, RunStarted] = {}
        self.progress = Progress(TextColumn(f"[bold]{sweep_id}"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("{task.fields[line]}"), TimeElapsedColumn(), console=console)
        self.task = self.progress.add_task("sweep", total=self.total, completed=done, line="")

    def __call__(self, trial: int, event: Event) -> None:
        if isinstance(event, RunStarted):
            self.budget[trial] = event
        elif isinstance(event, Episode) and trial in self.budget:
            b = self.budget[trial]
            self.fraction[trial] = (event.episode / b.total_episodes if b.total_episodes
                                    else event.step / max(b.total_steps or 1, 1))
        elif isinstance(event, Finished):
            self.fraction.pop(trial, None)
            self.done += event.status == "finished"
        running = len(self.fraction)
        self.progress.update(self.task, completed=self.done + sum(self.fraction.values()),
                             line=f"{running} running")

    def __enter__(self):
        self.progress.start()
        return self

    def __exit__(self, *exc):
        self.progress.stop()


def set_aside_checkpoints_ahead_of_the_store(store: RunStore, trials: list[TrialRow]) -> list[str]:
    """A trial's child can outlive a killed driver long enough to checkpoint episodes whose
    rows the driver never recorded. Resuming from such a checkpoint would leave those
    episodes missing, so the trial starts over instead (its checkpoint is renamed, not
    deleted). Returns the run ids that start over."""
    from app.runner import wait_until_untrained
    from ddpg.checkpoint import LATEST, CheckpointError, checkpoint_position

    restarted = []
    for t in trials:
        wait_until_untrained(store.run_dir(t.run_id))  # an orphan may still be writing its checkpoint
        path = store.run_dir(t.run_id) / LATEST
        if not path.exists():
            continue
        try:
            _, episode = checkpoint_position(path)
        except CheckpointError:
            episode = 1 + store.recorded_episodes(t.run_id)  # unreadable: start over as well
        if episode > store.recorded_episodes(t.run_id):
            path.replace(path.with_name(LATEST + ".ahead-of-store"))
            restarted.append(t.run_id)
    return restarted


def drive_sweep(store: RunStore, sweep_id: str, backend: Backend, *, json_out: bool,
                tensorboard: Path | None = None) -> dict[str, int]:
    """Run every trial of the sweep that has not finished; returns the trials' status counts.
    Given ``tensorboard``, the driver also writes each trial's run as ``tensorboard/RUN_ID/``."""
    records = SweepRecords(store)
    with sweep_lock(store, sweep_id):
        rows = records.trials(sweep_id)
        # Seed-major: a sweep stopped early has about as many seeds of every configuration.
        todo = sorted((t for t in rows if t.status != "finished"), key=lambda t: (t.seed, t.trial))
        by_index = {t.trial: t for t in rows}
        records.set_status(sweep_id, "running")
        err = Console(stderr=True)
        for run_id in set_aside_checkpoints_ahead_of_the_store(store, todo):
            err.print(f"{run_id}: its checkpoint is ahead of the stored episodes; the trial starts over",
                      markup=False)
        writers: dict[int, TensorBoardWriter] = {}

        def record(trial: int, event: Event) -> None:
            run_id = by_index[trial].run_id
            if isinstance(event, RunStarted):
                store.rewind(run_id, event.start_step, event.start_episode)
            store.record(run_id, event)
            if tensorboard is not None:
                if trial not in writers:
                    writers[trial] = TensorBoardWriter(tensorboard, run_id)
                writers[trial](event)
            if json_out:
                line = event.to_dict()
                line = {"event": line.pop("event"), "run_id": run_id, "sweep_id": sweep_id, "trial": trial,
                        "configuration": by_index[trial].configuration, **line}
                sys.stdout.write(json.dumps(line) + "\n")
                sys.stdout.flush()

        status, message = "finished", None
        with SweepProgress(err, sweep_id, rows, len(rows) - len(todo)) as progress, graceful_stop() as stop:
            try:
                for trial, event in backend(store, todo, stop):
                    record(trial, event)
                    progress(trial, event)
            except KeyboardInterrupt:
                status, message = "interrupted", "aborted by a second interrupt; trials keep their last checkpoints"
            except Exception as exc:  # the backend itself broke (Ray down, ...): trials keep checkpoints
                status, message = "failed", f"{type(exc).__name__}: {exc}"
            if stop():
                status, message = "interrupted", message or "stopped; `ddpg-tui sweep --resume` continues it"
            for writer in writers.values():
                writer.close()
        for t in records.trials(sweep_id):  # trials a broken backend left running, or never started
            if t.status == "running":
                store.set_status(t.run_id, "interrupted", message or "the sweep driver stopped")
        counts = records.summary(sweep_id)
        if status == "finished" and counts.get("finished", 0) != len(rows):
            status = "failed" if counts.get("failed") else "interrupted"
        records.set_status(sweep_id, status, message)
        return counts


def local_backend(workers: int, population: int = 1) -> Backend:
    from app.sweeps.local import LocalPool

    return lambda store, trials, stop: LocalPool(store, trials, workers, population).run(stop)
