"""Starting and resuming studies, for the CLI: the space and options are checked before
anything is written (no run store, no Optuna storage)."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.console import Console

from app.compare import Comparison
from app.store import RunStore, StoreError
from app.sweeps.driver import Backend, drive_sweep
from app.sweeps.records import SweepRecords
from app.sweeps.start import check_backend, make_backend
from app.tuning.confirm import Confirmation, compare_confirmation, confirmation_sweep
from app.tuning.driver import LocalStudyDriver, Session, StudyDriver
from app.tuning.records import StudyRecords, new_study_id
from app.tuning.report import TrialPrinter, best_trial, finished_record, print_result, write_best_preset
from app.tuning.study import OptunaStudy, storage_path
from ddpg.configuration.models import RunConfig
from ddpg.configuration.spaces import (Space, base_values, check_space, load_space, space_base, space_from_json,
                                       space_to_json)


@dataclass(frozen=True)
class Plan:
    """A study checked and ready to start."""

    space_name: str
    space: Space
    base: dict[str, Any]
    overrides: list[dict[str, Any]]
    metric: str
    pruner: str
    checked: list[RunConfig]  # the configs the space's checks built: for the machine's checks


def plan_study(space_name: str, overrides: list[dict[str, Any]], *, seeds: int | None, trials: int | None,
               seed: int | None, metric: str, pruner: str) -> Plan:
    """Raises SpaceError naming the parameter or field and the rule."""
    space = load_space(space_name)
    given = {"seeds": seeds, "trials": trials, "seed": seed}
    space = space.model_copy(update={k: v for k, v in given.items() if v is not None})
    base = space_base(space)
    checked = check_space(space, base, overrides)
    return Plan(space_name, space, base, overrides, metric, pruner, checked)


Driver = Callable[..., StudyDriver]  # (store, study_id, *, on_trial, tensorboard) -> a driver


def study_driver(kind: str, workers: int | None, address: str | None, population: int = 1) -> Driver:
    """How the study's trials train: ``local`` (the process pool) or ``ray`` (Ray Tune, on a
    Ray started or joined here, before anything is written). SweepError for a bad option."""
    if kind == "local":
        backend = make_backend("local", workers, address, population)
        return lambda store, study_id, **kwargs: LocalStudyDriver(store, study_id, backend, **kwargs)
    check_backend(kind, workers, address, population)
    import app.sweeps.ray_backend  # noqa: F401  (first: where Ray is missing, a SweepError says how to install it)
    from app.tuning.ray_driver import ray_study_driver

    return ray_study_driver(workers, address)


def start_study(runs_dir: Path, plan: Plan, make_driver: Driver, printer: TrialPrinter, *,
                tensorboard: Path | bool = True) -> Session:
    with RunStore(runs_dir) as store:
        study_id = new_study_id()
        first = base_values(plan.space, plan.base, plan.overrides) if plan.space.base_first else None
        optuna_study = OptunaStudy.create(runs_dir, study_id, plan.space, plan.pruner, plan.space.seed, first)
        StudyRecords(store).create(study_id, plan.space_name, space_to_json(plan.space), plan.base, plan.overrides,
                                   plan.metric, plan.pruner, plan.space.seed, plan.space.trials)
        printer.started(study_id, plan.space.trials, plan.space.seeds)
        return make_driver(store, study_id, on_trial=printer, tensorboard=tensorboard).run(optuna_study)


def resume_study(runs_dir: Path, study_id: str, make_driver: Driver, *, more: int | None, on_trial: Callable,
                 tensorboard: Path | bool = True) -> Session:
    """Continue the study's unfinished trial, then run trials up to its target, or ``more``
    trials beyond those ended. StoreError for an unknown study or one with nothing to do."""
    with RunStore(runs_dir, create=False) as store:
        driver = make_driver(store, study_id, on_trial=on_trial, tensorboard=tensorboard)
        if not storage_path(runs_dir).exists():  # opening it would create an empty one
            raise StoreError(f"study {study_id} is not in {storage_path(runs_dir)}: there is no such file")
        try:
            row = driver.row
            optuna_study = OptunaStudy.load(runs_dir, study_id, driver.space, row.pruner, row.sampler_seed)
        except KeyError:
            raise StoreError(f"study {study_id} is not in {storage_path(runs_dir)}") from None
        return driver.run(optuna_study, more=more)


def conclude(runs_dir: Path, study_id: str, *, best_preset: Path | None, json_out: bool, out: Console,
             err: Console) -> None:
    """After a session: the result (or the ``study_finished`` JSON line) and the best preset."""
    with RunStore(runs_dir, create=False) as store:
        records = StudyRecords(store)
        study, trials = records.get(study_id), records.trials(study_id)
        path = best_preset or Path(runs_dir) / f"{study_id}-best.toml"
        written = write_best_preset(store, study, trials, path)
    if json_out:
        print(json.dumps(finished_record(study, best_trial(trials))), flush=True)
    else:
        space = space_from_json(study.space_json)
        importances = OptunaStudy.load(runs_dir, study_id, space, study.pruner, study.sampler_seed).importances()
        print_result(out, study, trials, importances)
    if written is not None:
        err.print(f"best configuration: {written} (`ddpg-tui run --preset {written}` trains it)", markup=False)


def confirm_study(runs_dir: Path, confirmation_of: Callable[[RunStore], Confirmation], backend: Backend, *,
                  tensorboard: Path | bool, err: Console) -> tuple[str, dict[str, int], Comparison | None]:
    """Train the confirmation's sweep (continuing one asked for before) and compare it: the
    sweep, its trials' status counts, and the comparison once every run has finished.
    ``confirmation_of`` plans it against the open store (StoreError, CompareError)."""
    with RunStore(runs_dir, create=False) as store:
        confirmation = confirmation_of(store)
        for note in confirmation.notes:
            err.print(f"note: {note}", markup=False)
        sweep_id = confirmation_sweep(store, confirmation)
        err.print(f"confirming study {confirmation.study.study_id} trial {confirmation.best_trial} as sweep "
                  f"{sweep_id}: {', '.join(c.name for c in confirmation.contenders)} on seeds "
                  f"{confirmation.seeds[0]}..{confirmation.seeds[-1]}", markup=False, highlight=False)
        sweeps = SweepRecords(store)
        if sweeps.get(sweep_id).status == "finished":
            counts = sweeps.summary(sweep_id)
        else:
            counts = drive_sweep(store, sweep_id, backend, json_out=False, tensorboard=tensorboard)
        if counts.get("finished", 0) != sum(counts.values()):
            return sweep_id, counts, None
        return sweep_id, counts, compare_confirmation(store, sweep_id, confirmation.study.metric)
