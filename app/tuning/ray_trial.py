"""One study trial as a Ray Tune function trainable, run in a Ray worker: the trial's seeds,
as one population with batched networks where they can train as one (all fresh, a steps
budget, the fused update), else one after another.

Like a sweep's trial (``app.sweeps.ray_trial``, whose pieces it uses) it never opens the run
store: every event goes over the channel actor to the driver. After each episode it reports
the trial's curve (``SeedMeanCurve``: the mean over seeds of their rolling returns) to Tune, as
``{"episode": e, "value": v}``, for the ASHA scheduler. The channel keeps each run's returns,
so a continued or retried run's curve starts from those before its checkpoint; its answer
says whether to stop: the study was stopped, or ASHA pruned the trial.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import ray
from pydantic import ValidationError
from ray import tune

from app.run_lock import hold_run_lock
from app.sweeps.ray_trial import DriverLink, check_retry_sees_its_checkpoint, claim_run, report_checkpoint, run_events
from app.tuning.objective import SeedMeanCurve
from app.tuning.records import run_id_of
from ddpg.configuration.spaces import space_from_json, trial_configs
from ddpg.run.events import Checkpoint, Episode, Event, Finished, RunStarted

# The keys of a Tune trial's config beside its parameters (dotted fields, never these).
TRIAL, SEEDS, REPORTED = "trial", "seeds", "reported"  # Optuna's number; the seeds to train; the last episode reported


def train_study_trial(config: dict, *, channel, study: dict) -> None:
    """``config``: the trial's parameters and number, the seeds to train and the episode its
    curve was reported up to; ``study``: its id, runs folder, space, base and overrides."""
    from ddpg.checkpoints.names import has_checkpoint
    from ddpg.run.population import train_population
    from ddpg.run.population_rules import population_key
    from ddpg.run.process import prepare_training_process

    number, todo = config[TRIAL], config[SEEDS]
    link = DriverLink(channel, number)
    if link.stopping:  # the study was stopped before this trial began: it stays unfinished
        return
    space = space_from_json(study["space"])
    try:
        runs = trial_configs(space, study["base"], study["overrides"], {p.field: config[p.field] for p in space.params},
                             f"trial {number}")
    except ValidationError:  # the driver has failed the trial, saying why
        return
    for run in runs:
        run.config.train.threads = 1  # one CPU per trial, as Ray accounts them
    dirs = [Path(study["runs_dir"]) / run_id_of(study["study_id"], number, run.seed) for run in runs]
    check_retry_sees_its_checkpoint()
    follow = _Follower(link, number, SeedMeanCurve(len(runs), config[REPORTED]))
    should_stop = lambda: link.stopping  # noqa: E731
    configs = [runs[seed].config for seed in todo]
    fresh = not any(has_checkpoint(dirs[seed]) for seed in todo)
    if len(todo) > 1 and fresh and population_key(configs[0]) is not None:
        for seed in todo[1:]:
            hold_run_lock(dirs[seed])
        claim_run(dirs[todo[0]])  # its log gets the population's output
        prepare_training_process(len(todo))
        for k, event in train_population(configs, should_stop=should_stop, checkpoint_dirs=[dirs[s] for s in todo]):
            follow(todo[k], event)
        return
    prepare_training_process()
    for seed, run_config in zip(todo, configs):
        claim_run(dirs[seed])
        if follow.ends_trial(seed, run_events(run_config, dirs[seed], should_stop)):
            return


class _Follower:
    """Each event to the driver, and the trial's curve to Tune as its seeds reach an episode."""

    def __init__(self, link: DriverLink, number: int, curve: SeedMeanCurve):
        self.link, self.number, self.curve = link, number, curve
        for seed in curve.returns:
            curve.restart(seed, self._history(seed))

    def _history(self, seed: int) -> list[float]:
        return ray.get(self.link.channel.history.remote((self.number, seed)))

    def __call__(self, seed: int, event: Event) -> None:
        self.link.send(event, (self.number, seed))
        if isinstance(event, RunStarted):  # the channel has dropped the returns after its checkpoint
            self.curve.restart(seed, self._history(seed))
        elif isinstance(event, Episode):
            for episode, value in self.curve.add(seed, event.return_):
                tune.report({"episode": episode, "value": value})
                self.link.refresh()  # the answer holds ASHA's decision on that result
        elif isinstance(event, Checkpoint):
            report_checkpoint(event)

    def ends_trial(self, seed: int, events: Iterator[Event]) -> bool:
        """Follow one run of seeds trained one after another; whether the trial ends with it
        (it failed or was stopped: the later seeds stay pending)."""
        for event in events:
            self(seed, event)
            if isinstance(event, Finished):
                return event.status != "finished" or self.link.stopping
        return True
