"""The local backend: trials as spawned training processes, at most ``workers`` at once,
each single-threaded (one process per core). Events stream back over each child's queue;
the driver, not the children, writes the store.

With ``population`` K > 1, fresh trials that can train together (``population_key``: one
env, network shape and steps budget) go K to a process as one population with batched
networks; a trial that resumes from a checkpoint, or cannot join one, trains alone.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Iterator

from app.store import RunStore
from app.sweeps.records import TrialRow
from app.training_child import LOG_NAME, child_resume_main
from app.training_process import PopulationProcess, TrainingProcess
from ddpg.checkpoints.names import has_checkpoint
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Event
from ddpg.run.population_rules import population_key

_IDLE_S = 0.05


def pack_trials(trials: list[TrialRow], size: int, resumes: Callable[[TrialRow], bool]) -> list[list[TrialRow]]:
    """The trials in processes of up to ``size``, in the order their first trial comes."""
    packs: list[list[TrialRow]] = []
    filling: dict[tuple, list[TrialRow]] = {}
    for trial in trials:
        key = None
        if size > 1 and not resumes(trial):
            key = population_key(RunConfig.model_validate_json(trial.config_json))
        if key is None:
            packs.append([trial])
            continue
        if key not in filling:
            filling[key] = []
            packs.append(filling[key])
        filling[key].append(trial)
        if len(filling[key]) == size:
            del filling[key]
    return packs


class LocalPool:
    def __init__(self, store: RunStore, trials: list[TrialRow], workers: int, population: int = 1):
        self.store, self.trials, self.workers, self.population = store, trials, workers, population

    def _config(self, trial: TrialRow) -> RunConfig:
        config = RunConfig.model_validate_json(trial.config_json)
        config.train.threads = 1
        return config

    def _start(self, pack: list[TrialRow]) -> TrainingProcess:
        dirs = [self.store.run_dir(t.run_id) for t in pack]
        if len(pack) == 1:  # continues a trial from its checkpoint, if it has one
            process = TrainingProcess(self._config(pack[0]), log_path=dirs[0] / LOG_NAME, checkpoint_dir=dirs[0],
                                      target=child_resume_main)
        else:
            process = PopulationProcess([self._config(t) for t in pack], dirs, log_path=dirs[0] / LOG_NAME)
        process.start()
        return process

    def _resumes(self, trial: TrialRow) -> bool:
        return has_checkpoint(self.store.run_dir(trial.run_id))

    def run(self, stop: Callable[[], bool]) -> Iterator[tuple[int, Event]]:
        """(trial index, event) pairs until every trial has ended, or, after ``stop()``, until
        the running ones have checkpointed and stopped; trials not started stay pending."""
        waiting = deque(pack_trials(self.trials, self.population, self._resumes))
        active: dict[int, tuple[list[TrialRow], TrainingProcess]] = {}
        stopping = False
        try:
            while waiting or active:
                if stop() and not stopping:
                    stopping = True
                    waiting.clear()
                    for _, process in active.values():
                        process.stop()
                while waiting and len(active) < self.workers:
                    pack = waiting.popleft()
                    active[pack[0].trial] = (pack, self._start(pack))
                busy = False
                for first, (pack, process) in list(active.items()):
                    for member, event in process.poll_members():
                        busy = True
                        yield pack[member].trial, event
                    if process.finished is not None:
                        process.close()
                        del active[first]
                if not busy:
                    time.sleep(_IDLE_S)
        finally:  # a second Ctrl-C or an error in the driver: no child outlives it
            for _, process in active.values():
                process.kill("the sweep driver stopped")
                process.close(timeout=2.0)
