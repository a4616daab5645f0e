"""One recorder: a training run's events into the run store, TensorBoard and JSON lines.

TensorBoard's event files go into the run's own folder in the store (``runs/RUN_ID/``)
unless told otherwise, so ``tensorboard --logdir runs`` shows every run.

Whoever drives training (headless, the dashboard, a sweep) is the store's only writer and
writes each run through a ``RunRecorder``. A run's first event, RunStarted, says where it
(re)starts: the recorder first drops the rows the run wrote after that point (a run
stopped or killed after its last checkpoint, or a driver that died mid-sweep left them),
so every episode is stored exactly once. It also records what the run's machine resolved it
to (precision, library versions) and writes ``runs/RUN_ID/config.toml``, which reruns it.

The converse case, a checkpoint ahead of the store, is decided here too: such a run
starts over instead of resuming (``checkpoint_ahead_of_the_store``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import IO

from app.run_lock import wait_until_untrained
from app.stats import ROLLING_WINDOW
from app.store import RunStore
from app.tensorboard import RunAbout, TensorBoardWriter
from ddpg.checkpoints.atomic import atomic_write
from ddpg.configuration.models import stored_config
from ddpg.run.events import Event, RunStarted
from ddpg.run.provenance import config_file_text

CONFIG_FILE = "config.toml"


class JsonLines:
    """One JSON object per event on ``out``: the event's name, the run id, ``tags``, then
    the event's fields."""

    def __init__(self, out: IO[str], run_id: str, tags: Mapping[str, object] | None = None):
        self.out, self.run_id, self.tags = out, run_id, dict(tags or {})

    def __call__(self, event: Event) -> None:
        record = event.to_dict()
        record = {"event": record.pop("event"), "run_id": self.run_id, **self.tags, **record}
        self.out.write(json.dumps(record) + "\n")
        self.out.flush()


def final_metrics(store: RunStore, run_id: str) -> dict[str, float]:
    """What the HParams tab sorts runs by: ``final/return``, the mean return of the run's
    last ROLLING_WINDOW episodes, and ``final/eval``, its last evaluation's mean return."""
    returns = [row["return"] for row in store.episodes(run_id)[-ROLLING_WINDOW:]]
    final_eval = store.get_run(run_id).final_eval
    out = {"final/return": sum(returns) / len(returns)} if returns else {}
    return out | ({"final/eval": final_eval} if final_eval is not None else {})


def tensorboard_writer(store: RunStore, run_id: str, log_dir: Path | bool,
                       tags: Mapping[str, object]) -> TensorBoardWriter | None:
    """The run's TensorBoard writer: into its folder in the store (``log_dir`` True), into
    ``log_dir/RUN_ID/``, or none (False)."""
    if log_dir is False:
        return None
    row = store.get_run(run_id)
    about = RunAbout.of(json.loads(row.config_json), row.strategy, tags, lambda: final_metrics(store, run_id))
    return TensorBoardWriter(store.runs_dir if log_dir is True else log_dir, run_id, about)


def write_config_file(store: RunStore, run_id: str, recorded: dict[str, object]) -> Path:
    """``runs/RUN_ID/config.toml``: the run's config as its machine resolved it, which
    ``ddpg-tui run --preset`` trains again (``ddpg.run.provenance.config_file_text``)."""
    config = stored_config(store.get_run(run_id).config_json)
    path = store.run_dir(run_id) / CONFIG_FILE
    with atomic_write(path, "w", encoding="utf-8") as out:
        out.write(config_file_text(run_id, config, recorded))
    return path


class RunRecorder:
    """Called with each event of run ``run_id``: stores it, writes it for TensorBoard (see
    ``tensorboard_writer``) and, given ``json_out``, as a JSON line there. ``tags``, the run's
    place in a sweep, follow the run id in each JSON line and are hparams in TensorBoard.
    ``close()`` once the events stop."""

    def __init__(self, store: RunStore, run_id: str, *, tensorboard: Path | bool = True,
                 json_out: IO[str] | None = None, tags: Mapping[str, object] | None = None):
        self.store, self.run_id = store, run_id
        self.tensorboard = tensorboard_writer(store, run_id, tensorboard, tags or {})
        self.json = JsonLines(json_out, run_id, tags) if json_out is not None else None

    def __call__(self, event: Event) -> None:
        if isinstance(event, RunStarted):
            self.store.rewind(self.run_id, event.start_step, event.start_episode)
            if event.provenance:
                self.store.set_provenance(self.run_id, event.provenance)
                write_config_file(self.store, self.run_id, event.provenance)
        self.store.record(self.run_id, event)
        if self.tensorboard is not None:
            self.tensorboard(event)
        if self.json is not None:
            self.json(event)

    def close(self) -> None:
        if self.tensorboard is not None:
            self.tensorboard.close()


def checkpoint_ahead_of_the_store(store: RunStore, run_id: str, episode: int) -> bool:
    """Whether a checkpoint at ``episode`` holds episodes whose rows the store lacks.

    A training process can outlive its driver (a killed dashboard or sweep) long enough to
    checkpoint episodes nobody recorded. Resuming there would leave those episodes missing
    for good, so such a run starts over instead."""
    return episode > store.recorded_episodes(run_id)


def set_aside_checkpoints_ahead_of_the_store(store: RunStore, run_ids: list[str]) -> list[str]:
    """Rename (not delete) the checkpoint of each run that is ahead of the store, or that
    cannot be read, so the run starts over; returns those run ids. Waits first for any
    process that still trains one of the runs."""
    from ddpg.checkpoints.files import LATEST, CheckpointError, checkpoint_position

    restarted = []
    for run_id in run_ids:
        wait_until_untrained(store.run_dir(run_id))  # an orphan may still be writing its checkpoint
        path = store.run_dir(run_id) / LATEST
        if not path.exists():
            continue
        try:
            _, episode = checkpoint_position(path)
            ahead = checkpoint_ahead_of_the_store(store, run_id, episode)
        except CheckpointError:
            ahead = True  # unreadable: start over as well
        if ahead:
            path.replace(path.with_name(LATEST + ".ahead-of-store"))
            restarted.append(run_id)
    return restarted


def starting_over(run_id: str, what: str = "run") -> str:
    """What to tell the user about a run (or a sweep's trial) whose checkpoint is ahead of the store."""
    return f"{run_id}: its checkpoint is ahead of the stored episodes; the {what} starts over"
