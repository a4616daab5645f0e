"""The Optuna side of a study: its sampler, pruner and storage, and the ask-and-tell calls the
driver makes. The only module that imports optuna.

The study lives in an Optuna RDB storage on SQLite beside the run store
(``RUNS_DIR/optuna.sqlite``), named by the study id; the driver, which asks for trials and tells
their results, is its only writer, as it is the run store's. The sampler is TPE, seeded: trials
run one after another, so the same space, budget and seed give the same study. A resumed study
seeds its sampler with the seed plus the number of trials it has, so its random start-up draws
do not repeat those of its first session. On Ray, Tune's Optuna searcher
(``app.tuning.ray_search``, which imports optuna too) asks for the trials, in the driver's
process, with this sampler and storage (``suggest``); the driver still tells them.
"""

from __future__ import annotations

import logging
import math
import warnings
from pathlib import Path
from typing import Any

import optuna
from optuna.distributions import BaseDistribution, CategoricalDistribution, FloatDistribution, IntDistribution
from optuna.trial import FrozenTrial, TrialState

from ddpg.configuration.spaces import Param, Space

STORAGE_NAME = "optuna.sqlite"
STATES = {"complete": TrialState.COMPLETE, "pruned": TrialState.PRUNED, "failed": TrialState.FAIL}

optuna.logging.set_verbosity(logging.WARNING)  # not a line per trial among ours


def storage_path(runs_dir: Path) -> Path:
    return Path(runs_dir) / STORAGE_NAME


def _storage(runs_dir: Path) -> optuna.storages.RDBStorage:
    return optuna.storages.RDBStorage(f"sqlite:///{storage_path(runs_dir).resolve()}",
                                      engine_kwargs={"connect_args": {"timeout": 60}})


def distribution(param: Param) -> BaseDistribution:
    if param.kind == "choice":
        return CategoricalDistribution(param.choices)
    if param.kind == "int":
        return IntDistribution(param.low, param.high, log=param.log, step=param.step or 1)
    return FloatDistribution(param.low, param.high, log=param.log, step=param.step)


def suggest(trial: optuna.Trial, param: Param) -> Any:
    """The trial's value of ``param``, asked define-by-run (as Ray Tune's searcher asks), from
    the same distribution as ``OptunaStudy.ask``'s."""
    d = distribution(param)
    if isinstance(d, CategoricalDistribution):
        return trial.suggest_categorical(param.field, d.choices)
    if isinstance(d, IntDistribution):
        return trial.suggest_int(param.field, d.low, d.high, step=d.step, log=d.log)
    return trial.suggest_float(param.field, d.low, d.high, step=d.step, log=d.log)


def _pruner(kind: str, space: Space) -> optuna.pruners.BasePruner:
    if kind == "none":
        return optuna.pruners.NopPruner()
    return optuna.pruners.MedianPruner(n_startup_trials=space.pruner.startup_trials,
                                       n_warmup_steps=space.pruner.warmup_episodes)


class OptunaStudy:
    """One study in the Optuna storage of a runs dir."""

    def __init__(self, study: optuna.Study, space: Space, storage: optuna.storages.RDBStorage):
        self.study, self.space, self.storage = study, space, storage
        self.distributions = {p.field: distribution(p) for p in space.params}

    @classmethod
    def create(cls, runs_dir: Path, study_id: str, space: Space, pruner: str, seed: int,
               first: dict[str, Any] | None = None) -> "OptunaStudy":
        """A new study; ``first``: the values its first trial trains (``base_first``)."""
        storage = _storage(runs_dir)
        study = optuna.create_study(storage=storage, study_name=study_id, direction="maximize",
                                    sampler=optuna.samplers.TPESampler(seed=seed), pruner=_pruner(pruner, space))
        if first is not None:
            study.enqueue_trial(first)
        return cls(study, space, storage)

    @classmethod
    def load(cls, runs_dir: Path, study_id: str, space: Space, pruner: str, seed: int) -> "OptunaStudy":
        """KeyError where the storage has no such study."""
        storage = _storage(runs_dir)
        count = len(storage.get_all_trials(storage.get_study_id_from_name(study_id), deepcopy=False))
        study = optuna.load_study(study_name=study_id, storage=storage, pruner=_pruner(pruner, space),
                                  sampler=optuna.samplers.TPESampler(seed=seed + count))
        return cls(study, space, storage)

    def ask(self) -> optuna.Trial:
        return self.study.ask(self.distributions)

    def unfinished(self) -> list[FrozenTrial]:
        """Trials asked for and never told: a stopped or killed driver's."""
        return self.study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))

    def reopen(self, trial: FrozenTrial) -> optuna.Trial:
        """A trial a previous driver asked for, to report to and tell again. Optuna's
        ask-and-tell has no public way back to a trial's handle after a restart; its
        constructor from the trial's id is what ``Study.ask`` itself uses."""
        return optuna.Trial(self.study, trial._trial_id)

    def handle(self, number: int) -> optuna.Trial:
        """An unfinished trial by its number (one Ray Tune's searcher asked for), to report to."""
        return self.reopen(next(t for t in self.unfinished() if t.number == number))

    def tell(self, number: int, state: str, value: float | None = None) -> None:
        self.study.tell(number, value if state == "complete" else None, state=STATES[state])

    def importances(self) -> dict[str, float] | None:
        """Each parameter's importance (PED-ANOVA, Optuna's default in 5.x, given explicitly so
        4.x needs no scikit-learn for fANOVA); None with fewer than 2 complete trials or where
        Optuna cannot tell (every complete trial with the same values, say)."""
        complete = self.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        if len(complete) < 2:
            return None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # 4.x marks the evaluator experimental
            try:
                found = optuna.importance.get_param_importances(
                    self.study, evaluator=optuna.importance.PedAnovaImportanceEvaluator())
            except (RuntimeError, ValueError, ZeroDivisionError):
                return None
        return {name: value for name, value in found.items() if math.isfinite(value)} or None
