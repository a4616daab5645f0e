"""The sweep driver: the store's only writer while a sweep runs.

A backend yields (trial index, event) pairs from wherever its trials train; the driver
records them as they arrive, through each trial's ``app.recording.RunRecorder`` (which
drops the rows a trial wrote after the point its RunStarted restarts from: a driver that
died mid-sweep left them). ``--resume`` keeps finished trials and runs the rest again,
each from its last checkpoint, or from the start where that checkpoint is ahead of the store.
"""

from __future__ import annotations

import fcntl
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from app.recording import RunRecorder, set_aside_checkpoints_ahead_of_the_store, starting_over
from app.signals import graceful_stop
from app.store import RunStore, StoreError
from app.sweeps.records import SweepRecords, TrialRow
from ddpg.run.events import Episode, Event, Finished, RunStarted

Backend = Callable[[RunStore, list[TrialRow], Callable[[], bool]], Iterator[tuple[int, Event]]]


@contextmanager
def driver_lock(store: RunStore, driven_id: str, what: str = "sweep"):
    """One driver per sweep (or study): a second one (say, a --resume while the first still
    runs) is refused."""
    path = store.runs_dir / f"{driven_id}.lock"
    with open(path, "a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StoreError(f"{what} {driven_id} is being driven by another process") from None
        yield


class SweepProgress:
    """One Rich progress bar for the whole sweep: trials ended of all, and what runs now."""

    def __init__(self, console: Console, sweep_id: str, total: int, done: int):
        """``sweep_id``: the bar's label (a study's, too); ``total`` runs, ``done`` of them finished."""
        self.total = total
        self.done = done
        self.fraction: dict[int, float] = {}
        self.budget: dict[int, RunStarted] = {}
        self.progress = Progress(TextColumn(f"[bold]{sweep_id}"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("{task.fields[line]}"), TimeElapsedColumn(), console=console)
        self.task = self.progress.add_task("sweep", total=self.total, completed=done, line="")

    def __call__(self, trial, event: Event) -> None:
        """``trial``: whose event (a sweep's trial index, a study's (trial, seed))."""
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


def drive_sweep(store: RunStore, sweep_id: str, backend: Backend, *, json_out: bool,
                tensorboard: Path | bool = True) -> dict[str, int]:
    """Run every trial of the sweep that has not finished; returns the trials' status counts.
    The driver also writes each trial's run for TensorBoard, as ``tensorboard`` says
    (``app.recording.tensorboard_writer``), the trial's place in the sweep among its hparams."""
    records = SweepRecords(store)
    with driver_lock(store, sweep_id):
        rows = records.trials(sweep_id)
        # Seed-major: a sweep stopped early has about as many seeds of every configuration.
        todo = sorted((t for t in rows if t.status != "finished"), key=lambda t: (t.seed, t.trial))
        records.set_status(sweep_id, "running")
        err = Console(stderr=True)
        for run_id in set_aside_checkpoints_ahead_of_the_store(store, [t.run_id for t in todo]):
            err.print(starting_over(run_id, "trial"), markup=False)
        json_lines = sys.stdout if json_out else None
        recorders = {t.trial: RunRecorder(store, t.run_id, tensorboard=tensorboard, json_out=json_lines,
                                          tags={"sweep_id": sweep_id, "trial": t.trial,
                                                "configuration": t.configuration})
                     for t in todo}

        status, message = "finished", None
        with SweepProgress(err, sweep_id, len(rows), len(rows) - len(todo)) as progress, graceful_stop() as stop:
            try:
                for trial, event in backend(store, todo, stop):
                    recorders[trial](event)
                    progress(trial, event)
            except KeyboardInterrupt:
                status, message = "interrupted", "aborted by a second interrupt; trials keep their last checkpoints"
            except Exception as exc:  # the backend itself broke (Ray down, ...): trials keep checkpoints
                status, message = "failed", f"{type(exc).__name__}: {exc}"
            if stop():
                status, message = "interrupted", message or "stopped; `ddpg-tui sweep --resume` continues it"
            for recorder in recorders.values():
                recorder.close()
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
