"""The study driver: while a study runs, the only writer of the run store and of its Optuna study.

Trials run one after another (so the seeded sampler proposes each knowing every result before
it). For each trial the driver asks Optuna for its parameters (or takes up a trial a stopped
driver left unfinished), creates its runs, one a seed, and trains them on a sweep backend
(``app.sweeps.driver.Backend``: the local process pool, or whatever else runs a sweep's
trials), recording every event through each run's ``RunRecorder``. After each episode it
reports the trial's curve (``SeedMeanCurve``) to the pruner; a trial the pruner stops has
its runs stopped at their episode end and marked 'pruned'. Once the runs end it stores the
trial's state and value, then tells Optuna, so a driver killed in between is caught up on
``--resume``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from pydantic import ValidationError
from rich.console import Console

from app.compare import CompareError
from app.recording import RunRecorder, set_aside_checkpoints_ahead_of_the_store, starting_over
from app.signals import graceful_stop
from app.store import RunStore, StoreError
from app.sweeps.driver import Backend, SweepProgress, driver_lock
from app.tuning.objective import SeedMeanCurve, trial_value
from app.tuning.records import ENDED, StudyRecords, StudyRow, StudyTrial
from app.tuning.study import OptunaStudy
from ddpg.events import Episode, Finished, RunStarted
from ddpg.presets import describe_errors
from ddpg.spaces import Space, space_from_json, trial_configs

PRUNED_STATUS = "pruned"  # the status of a pruned trial's runs that had not finished


@dataclass
class Session:
    """What one ``tune`` (or ``tune --resume``) did: the trials that ended, and the study's status."""

    ended: list[StudyTrial] = field(default_factory=list)
    status: str = "running"
    message: str | None = None


@dataclass
class _Trial:
    number: int
    handle: object  # the Optuna trial, to report to
    params: dict
    reported: int = 0  # the last episode reported already (a resumed trial's)


class StudyDriver:
    def __init__(self, store: RunStore, study_id: str, backend: Backend, *, on_trial: Callable[[StudyTrial], None],
                 tensorboard: Path | bool = True, err: Console | None = None):
        self.store, self.study_id, self.backend, self.on_trial = store, study_id, backend, on_trial
        self.tensorboard, self.err = tensorboard, err or Console(stderr=True)
        self.records = StudyRecords(store)
        self.row: StudyRow = self.records.get(study_id)
        self.space: Space = space_from_json(self.row.space_json)
        self.base, self.overrides = json.loads(self.row.base_json), json.loads(self.row.overrides_json)

    def run(self, optuna_study: OptunaStudy, more: int | None = None) -> Session:
        """Run trials until the study has ended its target of them, or is stopped; ``more``
        raises the target to that many trials beyond those ended. StoreError where another
        driver runs the study, or where it has nothing left to do."""
        session = Session()
        self.optuna = optuna_study
        with driver_lock(self.store, self.study_id, "study"):
            if more is not None:
                self.records.set_target(self.study_id, self._ended() + more)
            elif self._ended() >= self.row.target and not self.optuna.unfinished():
                raise StoreError(f"study {self.study_id} has ended its {self.row.target} trials; "
                                 "--trials N adds N more")
            self.records.set_status(self.study_id, "running")
            with graceful_stop() as stop:
                try:
                    for trial in self._trials(stop):
                        ended = self._run_trial(trial, stop)
                        if ended is None:
                            break
                        session.ended.append(ended)
                        self.on_trial(ended)
                except KeyboardInterrupt:
                    session.status = "interrupted"
                    session.message = "aborted by a second interrupt; runs keep their last checkpoints"
                except Exception as exc:  # the backend itself broke: runs keep their checkpoints
                    session.status, session.message = "failed", f"{type(exc).__name__}: {exc}"
            self._interrupt_running_runs(session.message)
            if session.status == "running" and self._ended() >= self.records.get(self.study_id).target:
                session.status = "finished"
            elif session.status == "running":
                session.status = "interrupted"
                session.message = f"stopped; `ddpg-tui tune --resume {self.study_id}` continues it"
            self.records.set_status(self.study_id, session.status, session.message)
        return session

    # -- which trials ------------------------------------------------------------------------
    def _ended(self) -> int:
        return sum(t.state in ENDED for t in self.records.trials(self.study_id))

    def _trials(self, stop: Callable[[], bool]) -> Iterator[_Trial]:
        """First the trials a stopped driver left unfinished, then new ones up to the target."""
        stored = {t.trial: t for t in self.records.trials(self.study_id)}
        for frozen in self.optuna.unfinished():
            known = stored.get(frozen.number)
            if known is not None and known.state in ENDED:  # stored, but the driver died before telling
                self.optuna.tell(frozen.number, known.state, known.value)
                continue
            reported = max(frozen.intermediate_values, default=0)
            yield _Trial(frozen.number, self.optuna.reopen(frozen), dict(frozen.params), reported)
        while not stop() and self._ended() < self.records.get(self.study_id).target:
            handle = self.optuna.ask()
            yield _Trial(handle.number, handle, dict(handle.params))

    # -- one trial -----------------------------------------------------------------------------
    def _run_trial(self, trial: _Trial, stop: Callable[[], bool]) -> StudyTrial | None:
        """Train the trial's runs; the trial as it ended, or None where it was stopped."""
        if not self.records.trial_runs(self.study_id, trial.number):
            invalid = self._create_runs(trial)
            if invalid is not None:
                return self._end(trial.number, "failed", message=invalid)
        rows = self.records.trial_runs(self.study_id, trial.number)
        todo = [r for r in rows if r.status != "finished"]
        for run_id in set_aside_checkpoints_ahead_of_the_store(self.store, [r.run_id for r in todo]):
            self.err.print(starting_over(run_id, "trial's run"), markup=False)
        curve = SeedMeanCurve(len(rows), trial.reported)
        for r in rows:
            curve.restart(r.trial, self._returns(r.run_id))
        recorders = {r.trial: RunRecorder(self.store, r.run_id, tensorboard=self.tensorboard,
                                          tags={"study_id": self.study_id, "trial": trial.number, "seed": r.seed})
                     for r in todo}
        pruned: list[tuple[int, float]] = []
        failed: list[str] = []
        halt = lambda: stop() or bool(pruned) or bool(failed)  # noqa: E731
        try:
            with SweepProgress(self.err, f"{self.study_id} trial {trial.number}", rows, len(rows) - len(todo)) as bar:
                for seed, event in self.backend(self.store, todo, halt):
                    recorders[seed](event)
                    bar(seed, event)
                    if isinstance(event, RunStarted):
                        curve.restart(seed, self._returns(rows[seed].run_id))
                    elif isinstance(event, Episode) and not pruned:
                        pruned += self._report(trial, curve.add(seed, event.return_))
                    elif isinstance(event, Finished) and event.status == "failed":
                        failed.append(f"seed {seed}: {event.message}")
        finally:
            for recorder in recorders.values():
                recorder.close()
        return self._outcome(trial, pruned, failed)

    def _create_runs(self, trial: _Trial) -> str | None:
        """The trial and its runs in the store; why not, where its values do not validate
        together (each was checked alone, at the ends of its range)."""
        try:
            runs = trial_configs(self.space, self.base, self.overrides, trial.params, f"trial {trial.number}")
        except ValidationError as exc:
            self.records.add_trial(self.study_id, trial.number, trial.params, [])
            return "its parameters do not validate: " + "; ".join(describe_errors(exc))
        self.records.add_trial(self.study_id, trial.number, trial.params, runs)
        return None

    def _returns(self, run_id: str) -> list[float]:
        return [row["return"] for row in self.store.episodes(run_id)]

    def _report(self, trial: _Trial, due: list[tuple[int, float]]) -> list[tuple[int, float]]:
        """Report each (episode, value) to the pruner; the first it prunes at, if any."""
        for episode, value in due:
            trial.handle.report(value, episode)
            if trial.handle.should_prune():
                return [(episode, value)]
        return []

    def _outcome(self, trial: _Trial, pruned: list[tuple[int, float]], failed: list[str]) -> StudyTrial | None:
        rows = self.records.trial_runs(self.study_id, trial.number)
        if pruned:
            episode, value = pruned[0]
            message = (f"pruned at episode {episode}: its mean rolling return {value:,.1f} was below the median "
                       "of the complete trials at that episode")
            for r in (r for r in rows if r.status != "finished"):
                self.store.set_status(r.run_id, PRUNED_STATUS, f"study {self.study_id} trial {trial.number} {message}")
            return self._end(trial.number, "pruned", message=message)
        if failed:
            return self._end(trial.number, "failed", message="; ".join(failed))
        if any(r.status != "finished" for r in rows):
            return None  # stopped: the trial stays unfinished, its runs resumable
        try:
            estimate = trial_value(self.store, [r.run_id for r in rows], self.row.metric)
        except CompareError as exc:
            return self._end(trial.number, "failed", message="; ".join(exc.lines))
        return self._end(trial.number, "complete", estimate.iqm, estimate.iqm_ci)

    def _end(self, number: int, state: str, value: float | None = None, ci: tuple[float, float] | None = None,
             message: str | None = None) -> StudyTrial:
        self.records.end_trial(self.study_id, number, state, value, ci, message)
        self.optuna.tell(number, state, value)
        return next(t for t in self.records.trials(self.study_id) if t.trial == number)

    def _interrupt_running_runs(self, message: str | None) -> None:
        """Runs a broken backend left running: interrupted, resumable."""
        for t in self.records.trials(self.study_id):
            for run_id in t.run_ids:
                if self.store.get_run(run_id).status == "running":
                    self.store.set_status(run_id, "interrupted", message or "the study driver stopped")
