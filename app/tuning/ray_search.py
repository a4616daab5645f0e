"""The Tune side of a study on Ray, in the driver's process: the channel its trials talk to,
Ray Tune's Optuna searcher on the study's own Optuna study, and ASHA whose stop is a prune.

The searcher asks the study's seeded TPE sampler for each new trial, in its storage, under the
study's id, with a define-by-run space built from the space's parameters, so each Tune
trial's config carries its Optuna trial number; a stopped driver's unfinished trials are
handed out first, to continue. It tells Optuna nothing: the driver stores each trial's end
and tells Optuna itself, as it does locally. It passes on what Tune tells it (a trial
started, a trial ended) through queues that the driver reads.
"""

from __future__ import annotations

import queue
import warnings
from collections import deque
from collections.abc import Callable
from typing import Any

import ray
from ray.tune.schedulers import ASHAScheduler
from ray.tune.search import Searcher
from ray.tune.search.optuna import OptunaSearch

from app.sweeps.ray_backend import Channel
from app.tuning.ray_trial import REPORTED, SEEDS, TRIAL
from app.tuning.study import OptunaStudy, suggest
from ddpg.run.events import Episode, Event, RunStarted

METRIC, TIME = "value", "episode"  # what a trial reports to Tune (app.tuning.ray_trial)
REDUCTION = 2  # ASHA keeps the better half at each rung, as the median pruner keeps trials above the median
_NEVER = 10**12  # ASHA's max_t: no run has as many episodes, so the runs' budgets end them, not ASHA


def _take(q: queue.SimpleQueue) -> list:
    out = []
    while not q.empty():
        out.append(q.get())
    return out


class StudyChannel(Channel):
    """The sweeps' channel, keyed by (trial, seed), that also keeps each run's returns (so a
    continued run's trial restarts its curve from them) and the trials ASHA pruned, whose
    runs it answers with a stop."""

    def __init__(self):
        super().__init__()
        self.returns: dict[tuple[int, int], list[float]] = {}
        self.pruned: dict[int, tuple[int, float]] = {}

    def preload(self, returns: dict[tuple[int, int], list[float]]) -> None:
        """The stored returns of the runs a stopped driver left unfinished."""
        self.returns.update(returns)

    def put(self, key, event: Event) -> bool:
        if isinstance(event, RunStarted):  # as the recorder drops the rows after its checkpoint
            self.returns[key] = self.returns.get(key, [])[:event.start_episode]
        elif isinstance(event, Episode):
            self.returns.setdefault(key, []).append(event.return_)
        return super().put(key, event)

    def halted(self, key) -> bool:
        """For a trial number, or a (trial, seed)."""
        number = key[0] if isinstance(key, tuple) else key
        return self.stop_requested or number in self.pruned

    def history(self, key: tuple[int, int]) -> list[float]:
        return list(self.returns.get(key, []))

    def prune(self, number: int, episode: int, value: float) -> None:
        self.pruned.setdefault(number, (episode, value))

    def pruned_at(self, number: int) -> tuple[int, float] | None:
        return self.pruned.get(number)


class StudySearch(OptunaSearch):
    """``unfinished``: (number, params, seeds to train, episode reported) of the trials to
    continue; then ``new`` trials asked for; nothing once ``stopping()``."""

    def __init__(self, study: OptunaStudy, unfinished: list[tuple[int, dict, list[int], int]], new: int,
                 stopping: Callable[[], bool]):
        self.params, self.seeds = study.space.params, list(range(study.space.seeds))
        self.unfinished, self.new, self.stopping = deque(unfinished), new, stopping
        self.numbers: dict[str, int] = {}  # Tune's trial id -> Optuna's number
        self.started: queue.SimpleQueue = queue.SimpleQueue()  # (number, params), as Tune starts trials
        self.ended: queue.SimpleQueue = queue.SimpleQueue()  # (number, error), as Tune ends them
        super().__init__(space=self._define, metric=METRIC, mode="max", sampler=study.study.sampler,
                         study_name=study.study.study_name, storage=study.storage)

    def _define(self, trial) -> dict[str, Any]:
        for param in self.params:
            suggest(trial, param)  # the captured values are the config's parameters
        return {TRIAL: trial.number, SEEDS: self.seeds, REPORTED: 0}

    def suggest(self, trial_id: str) -> dict | str | None:
        if self.stopping():
            return Searcher.FINISHED
        if self.unfinished:
            number, params, seeds, reported = self.unfinished.popleft()
            config = {**params, TRIAL: number, SEEDS: seeds, REPORTED: reported}
        elif self.new > 0:
            self.new -= 1
            with warnings.catch_warnings():  # a slow SQLite write is no fault of the space's
                warnings.filterwarnings("ignore", message="Define-by-run function")
                config = super().suggest(trial_id)
            number, params = config[TRIAL], {p.field: config[p.field] for p in self.params}
        else:
            return Searcher.FINISHED
        self.numbers[trial_id] = number
        self.started.put((number, params))
        return config

    def on_trial_result(self, trial_id: str, result: dict) -> None:
        pass  # the driver reports the trial's curve to Optuna, from the events it records

    def on_trial_complete(self, trial_id: str, result: dict | None = None, error: bool = False) -> None:
        self.ended.put((self.numbers[trial_id], error))  # the driver tells Optuna, with the trial's value

    def take_started(self) -> list[tuple[int, dict]]:
        return _take(self.started)

    def take_ended(self) -> list[tuple[int, bool]]:
        return _take(self.ended)

    def save_to_dir(self, *args, **kwargs) -> None:
        pass  # the study is in its Optuna storage and the run store; Tune's copy would be a pickle

    def __getstate__(self):  # the Tuner pickles its config; queues and a database do not pickle
        return {}


class PruningASHA(ASHAScheduler):
    """ASHA on the trials' curves, from ``warmup`` episodes on; where it would stop a trial,
    the channel records the prune and stops the trial's runs at their next episode end, with a
    checkpoint, so the driver records them as a local prune's."""

    def __init__(self, channel, warmup: int):
        super().__init__(time_attr=TIME, metric=METRIC, mode="max", grace_period=max(1, warmup),
                         reduction_factor=REDUCTION, max_t=_NEVER)
        self.channel = channel

    def on_trial_result(self, tune_controller, trial, result: dict) -> str:
        decision = super().on_trial_result(tune_controller, trial, result)
        if decision == self.STOP:
            # Synchronous: the trial, waiting for Tune to take this result, reads it next.
            ray.get(self.channel.prune.remote(trial.config[TRIAL], result[TIME], result[METRIC]))
        return self.CONTINUE if decision == self.STOP else decision
