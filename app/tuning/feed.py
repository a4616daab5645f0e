"""A study followed while its driver runs it: its trials (parameters, state, value), each
trial's progress through its runs' budgets, and the best value so far against the trial
number, re-read only where the store changed.

It reads through a ``ReadOnlyStore``'s read-only connection, so a watcher never writes the store
the driver fills. A poll costs one ``PRAGMA data_version`` while nothing was written;
otherwise, in one read transaction, the study's row, its trials and its runs' counters: a few
small rows a trial, so a study of hundreds of trials stays cheap to follow every second.
"""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass, field

from app.sweeps.read_only_store import Budget, ReadOnlyStore
from app.tuning.records import ENDED, StudyRow, StudyTrial, find_study, read_study_trials
from ddpg.configuration.spaces import space_from_json


@dataclass
class StudyChanges:
    study: bool = False  # the study's own row (status, target, message)
    trials: set[int] = field(default_factory=set)  # trials new, or whose row or progress changed

    def __bool__(self) -> bool:
        return self.study or bool(self.trials)


def best_so_far(trials: list[StudyTrial]) -> list[tuple[int, float]]:
    """(trial, the best value of the complete trials up to it) at every ended trial from the
    first complete one on, in trial order: the curve of a search's progress."""
    out: list[tuple[int, float]] = []
    best: float | None = None
    for t in sorted(trials, key=lambda t: t.trial):
        if t.state == "complete" and t.value is not None and (best is None or t.value > best):
            best = t.value
        if best is not None and t.state in ENDED:
            out.append((t.trial, best))
    return out


class StudyFeed:
    def __init__(self, reader: ReadOnlyStore, study_id: str):
        """Raises StoreError for a bad or unknown study id."""
        self.reader, self.study_id = reader, study_id
        self.study: StudyRow = find_study(reader.db, study_id, reader.path)
        self.params: list[str] = [p.field for p in space_from_json(self.study.space_json).params]
        self.trials: dict[int, StudyTrial] = {}
        self.progress: dict[int, float | None] = {}  # a trial's share of its runs' budgets done; None: no runs
        self._budgets: dict[str, Budget] = {}  # a run's budget, fixed when the run is created
        self.version = 0  # bumped whenever a trial's state or value changes, so a chart redraws only then

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for t in self.trials.values():
            out[t.state] = out.get(t.state, 0) + 1
        return out

    def best_so_far(self) -> list[tuple[int, float]]:
        return best_so_far(list(self.trials.values()))

    def values(self) -> list[tuple[int, float]]:
        """(trial, value) of every complete trial, in trial order."""
        return [(t.trial, t.value) for t in self.trials.values() if t.state == "complete" and t.value is not None]

    def poll(self) -> StudyChanges:
        changes = StudyChanges()
        if not self.reader.changed():
            return changes
        try:
            with self.reader.snapshot():
                study = find_study(self.reader.db, self.study_id, self.reader.path)
                trials = read_study_trials(self.reader.db, self.study_id)
                progress = self._read_progress()
        except sqlite3.Error:
            self.reader.forget()
            raise
        changes.study, self.study = study != self.study, study
        for t in trials:
            old = self.trials.get(t.trial)
            if old != t or self.progress.get(t.trial, -1.0) != progress.get(t.trial):
                changes.trials.add(t.trial)
            if old is None or (old.state, old.value) != (t.state, t.value):
                self.version += 1
            self.trials[t.trial] = t
            self.progress[t.trial] = progress.get(t.trial)
        return changes

    def _read_progress(self) -> dict[int, float]:
        """Each trial's mean share of its runs' budgets done (runs of a trial that could not be
        created: none, so no entry)."""
        db = self.reader.db
        rows = db.execute("SELECT s.trial, s.run_id, r.episodes, r.steps FROM study_runs s JOIN runs r USING (run_id)"
                          " WHERE s.study_id = ? ORDER BY s.trial, s.seed", (self.study_id,)).fetchall()
        new = [r["trial"] for r in rows if r["run_id"] not in self._budgets]
        if new:  # the configs of the trials created since the last poll
            for run_id, config_json in db.execute(
                    "SELECT s.run_id, r.config_json FROM study_runs s JOIN runs r USING (run_id)"
                    " WHERE s.study_id = ? AND s.trial >= ?", (self.study_id, min(new))):
                self._budgets.setdefault(run_id, Budget.of(config_json))
        shares: dict[int, list[float]] = {}
        for r in rows:
            shares.setdefault(r["trial"], []).append(self._budgets[r["run_id"]].fraction(r["episodes"], r["steps"]))
        return {trial: sum(s) / len(s) for trial, s in shares.items()}
