"""One sweep trial as a Ray Tune function trainable, run in a Ray worker, and the pieces a
study's trial (``app.tuning.ray_trial``) shares with it.

It trains like the local backend's child (``app.training_child``): continues from
``latest.pt`` in the run folder when there is one, holds the run's lock, writes its output
to the run's log. It never opens the run store: every event goes over the channel actor to
the driver, whose answer says whether the driver has asked the trials to stop.
"""

from __future__ import annotations

import json
import logging
import tempfile
from collections.abc import Iterator
from pathlib import Path

import ray
from ray import tune

from app.run_lock import hold_run_lock
from app.training_child import LOG_NAME, redirect_output
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Checkpoint, Episode, Event, Finished

POINTER = "checkpoint.json"


class DriverLink:
    """A trial's end of the channel: ``stopping`` is the driver's last answer for ``key``."""

    def __init__(self, channel, key):
        self.channel, self.key = channel, key
        self.stopping = ray.get(channel.halted.remote(key))

    def send(self, event: Event, key=None) -> None:
        """The event, under ``key`` [the link's]. Synchronous, so a retried trial's events
        can never overtake its first attempt's."""
        self.stopping = ray.get(self.channel.put.remote(self.key if key is None else key, event))

    def refresh(self) -> None:
        self.stopping = ray.get(self.channel.halted.remote(self.key))


def report_checkpoint(event: Checkpoint) -> None:
    """A Tune checkpoint that points to the run folder's checkpoint rather than copying it:
    Tune copies a reported checkpoint into its storage every time, and a DDPG checkpoint
    holds the whole replay buffer."""
    with tempfile.TemporaryDirectory() as folder:
        pointer = {"path": event.path, "step": event.step, "episode": event.episode}
        (Path(folder) / POINTER).write_text(json.dumps(pointer))
        tune.report({"episode": event.episode, "step": event.step},
                    checkpoint=tune.Checkpoint.from_directory(folder))


def report_to_tune(event: Event) -> None:
    """A sweep trial's episode ends become Tune results; checkpoints become Tune checkpoints."""
    if isinstance(event, Episode):
        tune.report({"episode": event.episode, "step": event.step, "episode_return": event.return_})
    elif isinstance(event, Checkpoint):
        report_checkpoint(event)


def check_retry_sees_its_checkpoint() -> None:
    """A retried trial whose last checkpoint is not on this node must not start over quietly."""
    checkpoint = tune.get_checkpoint()
    if checkpoint is None:
        return
    with checkpoint.as_directory() as folder:
        path = Path(json.loads((Path(folder) / POINTER).read_text())["path"])
    if not path.exists():
        raise RuntimeError(f"Ray retried this trial from a checkpoint, but {path} is not on "
                           "this node: the runs folder must be on storage that every Ray node shares")


def claim_run(run_dir: Path) -> None:
    """Hold the run's lock until this worker exits (Tune gives every trial its own), and
    write this worker's output to the run's log from now on."""
    hold_run_lock(run_dir)
    redirect_output(str(run_dir / LOG_NAME))
    logging.getLogger("ray").setLevel(logging.WARNING)  # not a line per checkpoint in the log


def run_events(config: RunConfig, run_dir: Path, should_stop) -> Iterator[Event]:
    """The run's events, continued from its checkpoint or fresh (``resume_or_train``)."""
    from ddpg.run.trainer import resume_or_train

    return resume_or_train(config, run_dir, should_stop=should_stop)


def train_trial(params: dict, *, channel, trials: dict[int, tuple[str, str]]) -> None:
    """``params["trial"]``: the trial's index; ``trials``: index -> (run folder, config JSON)."""
    from ddpg.run.process import prepare_training_process

    trial = params["trial"]
    run_dir, config_json = Path(trials[trial][0]), trials[trial][1]
    link = DriverLink(channel, trial)
    if link.stopping:  # the sweep was stopped before this trial began: it stays pending
        return
    claim_run(run_dir)
    prepare_training_process()
    check_retry_sees_its_checkpoint()
    for event in run_events(RunConfig.model_validate_json(config_json), run_dir, lambda: link.stopping):
        link.send(event)
        report_to_tune(event)
        if isinstance(event, Finished):
            return
