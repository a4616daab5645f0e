"""The study driver: while a study runs, the only writer of the run store and of its Optuna study.

Locally (``LocalStudyDriver``) trials run one after another (so the seeded sampler proposes
each knowing every result before it). For each trial the driver asks Optuna for its parameters
(or takes up a trial a stopped driver left unfinished), creates its runs, one a seed, and
trains them on a sweep backend (``app.sweeps.driver.Backend``: the local process pool),
recording every event through each run's ``RunRecorder``. After each episode it reports the
trial's curve (``SeedMeanCurve``) to the pruner; a trial the pruner stops has its runs stopped
at their episode end and marked 'pruned'. Once the runs end it stores the trial's state and
value, then tells Optuna, so a driver killed in between is caught up on ``--resume``. On Ray
(``app.tuning.ray_driver``) trials run at once, and the same ``StudyDriver`` parts record them.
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
from app.sweeps.records import TrialRow
from app.tuning.objective import SeedMeanCurve, trial_value
from app.tuning.records import ENDED, StudyRecords, StudyRow, StudyTrial
from app.tuning.study import OptunaStudy
from ddpg.configuration.presets import describe_errors
from ddpg.configuration.spaces import Space, space_from_json, trial_configs
from ddpg.run.events import Episode, Event, Finished, RunStarted

PRUNED_STATUS = "pruned"  # the status of a pruned trial's runs that had not finished


@dataclass
class Session:
    """What one ``tune`` (or ``tune --resume``) did: the trials that ended, and the study's status."""

    ended: list[StudyTrial] = field(default_factory=list)
    status: str = "running"
    message: str | None = None


@dataclass
class AskedTrial:
    number: int
    handle: object  # the Optuna trial, to report to
    params: dict
    reported: int = 0  # the last episode reported already (a resumed trial's)


@dataclass
class TrainingTrial:
    """A trial whose runs train: their recorders, its curve, and why it stopped early."""

    trial: AskedTrial
    rows: list[TrialRow]  # its runs, by seed
    todo: list[TrialRow]  # those not finished
    curve: SeedMeanCurve
    recorders: dict[int, RunRecorder]
    pruned: list[tuple[int, float]] = field(default_factory=list)  # (episode, value) it was pruned at
    failed: list[str] = field(default_factory=list)


class StudyDriver:
    """What every backend's driver does: the session's bookkeeping (lock, target, status),
    creating a trial's runs, recording their events, reporting the trial's curve to Optuna,
    and storing and telling the trial's end. A subclass says how trials train (``_drive``)."""

    prune_rule = "the median of the complete trials at that episode"  # why a pruned trial was pruned

    def __init__(self, store: RunStore, study_id: str, *, on_trial: Callable[[StudyTrial], None],
                 tensorboard: Path | bool = True, err: Console | None = None):
        self.store, self.study_id, self.on_trial = store, study_id, on_trial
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
                    self._drive(stop, session)
                except KeyboardInterrupt:
                    session.status = "interrupted"
                    session.message = "aborted by a second interrupt; runs keep their last checkpoints"
                except Exception as exc:  # the backend itself broke: runs keep their checkpoints
                    session.status, session.message = "failed", f"{type(exc).__name__}: {exc}"
            self._interrupt_running_runs(session.message)
            if session.status == "running" and self._ended() >= self._target():
                session.status = "finished"
            elif session.status == "running":
                session.status = "interrupted"
                session.message = f"stopped; `ddpg-tui tune --resume {self.study_id}` continues it"
            self.records.set_status(self.study_id, session.status, session.message)
        return session

    def _drive(self, stop: Callable[[], bool], session: Session) -> None:
        """Train trials until the target is reached or ``stop()``, passing each as it ends to
        ``_trial_ended``."""
        raise NotImplementedError

    def _trial_ended(self, session: Session, trial: StudyTrial) -> None:
        session.ended.append(trial)
        self.on_trial(trial)

    # -- which trials ------------------------------------------------------------------------
    def _ended(self) -> int:
        return sum(t.state in ENDED for t in self.records.trials(self.study_id))

    def _target(self) -> int:
        return self.records.get(self.study_id).target

    def _unfinished(self) -> list[AskedTrial]:
        """The trials a stopped driver left unfinished, to continue first; one it had stored as
        ended but died before telling Optuna is told now instead."""
        stored = {t.trial: t for t in self.records.trials(self.study_id)}
        out = []
        for frozen in self.optuna.unfinished():
            known = stored.get(frozen.number)
            if known is not None and known.state in ENDED:
                self.optuna.tell(frozen.number, known.state, known.value)
                continue
            reported = max(frozen.intermediate_values, default=0)
            out.append(AskedTrial(frozen.number, self.optuna.reopen(frozen), dict(frozen.params), reported))
        return out

    # -- one trial -----------------------------------------------------------------------------
    def _begin(self, trial: AskedTrial) -> TrainingTrial | StudyTrial:
        """The trial's runs ready to train (created first where they are not in the store);
        the trial as it ended instead, where its values do not validate together."""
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
        return TrainingTrial(trial, rows, todo, curve, recorders)

    def _create_runs(self, trial: AskedTrial) -> str | None:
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

    def _record(self, running: TrainingTrial, seed: int, event: Event, *, prune: bool) -> None:
        """Record a run's event; report the trial's curve to Optuna as its seeds reach each
        episode, asking the pruner too where ``prune`` (else another decides: Ray's ASHA)."""
        running.recorders[seed](event)
        if isinstance(event, RunStarted):
            running.curve.restart(seed, self._returns(running.rows[seed].run_id))
        elif isinstance(event, Episode) and not running.pruned:
            for episode, value in running.curve.add(seed, event.return_):
                running.trial.handle.report(value, episode)
                if prune and running.trial.handle.should_prune():
                    running.pruned.append((episode, value))
                    break
        elif isinstance(event, Finished) and event.status == "failed":
            running.failed.append(f"seed {seed}: {event.message}")

    @staticmethod
    def _close(running: TrainingTrial) -> None:
        for recorder in running.recorders.values():
            recorder.close()

    def _outcome(self, running: TrainingTrial) -> StudyTrial | None:
        """The trial's end once its runs have stopped: pruned, failed, or complete with its
        value; None where they were stopped (the trial stays unfinished, its runs resumable)."""
        number = running.trial.number
        rows = self.records.trial_runs(self.study_id, number)
        if running.pruned:
            episode, value = running.pruned[0]
            message = f"pruned at episode {episode}: its mean rolling return {value:,.1f} was below {self.prune_rule}"
            for r in (r for r in rows if r.status != "finished"):
                self.store.set_status(r.run_id, PRUNED_STATUS, f"study {self.study_id} trial {number} {message}")
            return self._end(number, "pruned", message=message)
        if running.failed:
            return self._end(number, "failed", message="; ".join(running.failed))
        if any(r.status != "finished" for r in rows):
            return None
        try:
            estimate = trial_value(self.store, [r.run_id for r in rows], self.row.metric)
        except CompareError as exc:
            return self._end(number, "failed", message="; ".join(exc.lines))
        return self._end(number, "complete", estimate.iqm, estimate.iqm_ci)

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


class LocalStudyDriver(StudyDriver):
    """Trials one after another, each trial's runs at once on a sweep backend (the local
    process pool), pruned by Optuna's pruner."""

    def __init__(self, store: RunStore, study_id: str, backend: Backend, **kwargs):
        super().__init__(store, study_id, **kwargs)
        self.backend = backend

    def _drive(self, stop: Callable[[], bool], session: Session) -> None:
        for trial in self._trials(stop):
            ended = self._run_trial(trial, stop)
            if ended is None:
                break
            self._trial_ended(session, ended)

    def _trials(self, stop: Callable[[], bool]) -> Iterator[AskedTrial]:
        """First the trials a stopped driver left unfinished, then new ones up to the target."""
        yield from self._unfinished()
        while not stop() and self._ended() < self._target():
            handle = self.optuna.ask()
            yield AskedTrial(handle.number, handle, dict(handle.params))

    def _run_trial(self, trial: AskedTrial, stop: Callable[[], bool]) -> StudyTrial | None:
        """Train the trial's runs; the trial as it ended, or None where it was stopped."""
        running = self._begin(trial)
        if isinstance(running, StudyTrial):
            return running
        halt = lambda: stop() or bool(running.pruned) or bool(running.failed)  # noqa: E731
        done = len(running.rows) - len(running.todo)
        try:
            with SweepProgress(self.err, f"{self.study_id} trial {trial.number}", len(running.rows), done) as bar:
                for seed, event in self.backend(self.store, running.todo, halt):
                    self._record(running, seed, event, prune=True)
                    bar(seed, event)
        finally:
            self._close(running)
        return self._outcome(running)
