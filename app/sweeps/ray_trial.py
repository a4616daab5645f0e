"""One sweep trial as a Ray Tune function trainable, run in a Ray worker.

It trains like the local backend's child (``app.training_child``): continues from
``latest.pt`` in the run folder when there is one, holds the run's lock, writes its output
to the run's log. It never opens the run store: every event goes over the channel actor to
the driver, whose answer says whether the driver has asked the trials to stop.
"""

from __future__ import annotations

import json
import logging
import tempfile
from pathlib import Path

import ray
from ray import tune

from app.run_lock import hold_run_lock
from app.training_child import LOG_NAME, redirect_output
from ddpg.config import RunConfig
from ddpg.events import Checkpoint, Episode, Event, Finished

POINTER = "checkpoint.json"


class DriverLink:
    """The trial's end of the channel."""

    def __init__(self, channel, trial: int):
        self.channel, self.trial = channel, trial
        self.stopping = ray.get(channel.stopping.remote())

    def send(self, event: Event) -> None:
        # Synchronous, so a retried trial's events can never overtake its first attempt's.
        self.stopping = ray.get(self.channel.put.remote(self.trial, event))


def report_to_tune(event: Event) -> None:
    """Episode ends become Tune results; checkpoints become Tune checkpoints.

    The Tune checkpoint is a pointer to the run folder's checkpoint, not a copy of it: Tune
    copies a reported checkpoint into its storage every time, and a DDPG checkpoint holds
    the whole replay buffer."""
    if isinstance(event, Episode):
        tune.report({"episode": event.episode, "step": event.step, "episode_return": event.return_})
    elif isinstance(event, Checkpoint):
        with tempfile.TemporaryDirectory() as folder:
            pointer = {"path": event.path, "step": event.step, "episode": event.episode}
            (Path(folder) / POINTER).write_text(json.dumps(pointer))
            tune.report({"episode": event.episode, "step": event.step},
                        checkpoint=tune.Checkpoint.from_directory(folder))


def train_trial(params: dict, *, channel, trials: dict[int, tuple[str, str]]) -> None:
    """``params["trial"]``: the trial's index; ``trials``: index -> (run folder, config JSON)."""
    from ddpg.checkpoint import LATEST
    from ddpg.process import prepare_training_process
    from ddpg.trainer import resume, train

    trial = params["trial"]
    run_dir, config_json = Path(trials[trial][0]), trials[trial][1]
    link = DriverLink(channel, trial)
    if link.stopping:  # the sweep was stopped before this trial began: it stays pending
        return
    hold_run_lock(run_dir)  # until this worker exits: Tune gives every trial its own
    redirect_output(str(run_dir / LOG_NAME))
    logging.getLogger("ray").setLevel(logging.WARNING)  # not a line per checkpoint in the log
    prepare_training_process()
    if tune.get_checkpoint() is not None and not (run_dir / LATEST).exists():
        raise RuntimeError(f"Ray retried this trial from a checkpoint, but {run_dir / LATEST} is not on "
                           "this node: the runs folder must be on storage that every Ray node shares")
    if (run_dir / LATEST).exists():  # a retry, or a resumed sweep: RunStarted says where it restarts
        stream = resume(run_dir / LATEST, should_stop=lambda: link.stopping, checkpoint_dir=run_dir)
    else:
        stream = train(RunConfig.model_validate_json(config_json), should_stop=lambda: link.stopping,
                       checkpoint_dir=run_dir)
    for event in stream:
        link.send(event)
        report_to_tune(event)
        if isinstance(event, Finished):
            return
