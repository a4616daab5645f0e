"""The local backend: trials as spawned training processes, at most ``workers`` at once,
each single-threaded (one trial per core). Events stream back over each child's queue; the
driver, not the children, writes the store."""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Iterator

from app.runner import LOG_NAME, TrainingProcess, child_resume_main
from app.store import RunStore
from app.sweeps.records import TrialRow
from ddpg.config import RunConfig
from ddpg.events import Event

_IDLE_S = 0.05


class LocalPool:
    def __init__(self, store: RunStore, trials: list[TrialRow], workers: int):
        self.store, self.trials, self.workers = store, trials, workers

    def _start(self, trial: TrialRow) -> TrainingProcess:
        config = RunConfig.model_validate_json(trial.config_json)
        config.train.threads = 1
        run_dir = self.store.run_dir(trial.run_id)
        process = TrainingProcess(config, log_path=run_dir / LOG_NAME, checkpoint_dir=run_dir,
                                  target=child_resume_main)  # continues a trial from its checkpoint
        process.start()
        return process

    def run(self, stop: Callable[[], bool]) -> Iterator[tuple[int, Event]]:
        """(trial index, event) pairs until every trial has ended, or, after ``stop()``, until
        the running ones have checkpointed and stopped; trials not started stay pending."""
        waiting = deque(self.trials)
        active: dict[int, TrainingProcess] = {}
        stopping = False
        try:
            while waiting or active:
                if stop() and not stopping:
                    stopping = True
                    waiting.clear()
                    for process in active.values():
                        process.stop()
                while waiting and len(active) < self.workers:
                    trial = waiting.popleft()
                    active[trial.trial] = self._start(trial)
                busy = False
                for index, process in list(active.items()):
                    for event in process.poll():
                        busy = True
                        yield index, event
                    if process.finished is not None:
                        process.close()
                        del active[index]
                if not busy:
                    time.sleep(_IDLE_S)
        finally:  # a second Ctrl-C or an error in the driver: no child outlives it
            for process in active.values():
                process.kill("the sweep driver stopped")
                process.close(timeout=2.0)
