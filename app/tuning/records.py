"""Studies in the run store: a ``studies`` row per study, a ``study_trials`` row per trial (its
parameters, state and value) and a ``study_runs`` row per run of a trial.

A trial's runs are ordinary runs (``runs`` row, run folder, checkpoints), created with the
trial in one transaction and 'pending' until they start, as a sweep's trials are, so ``runs``,
``export``, ``compare`` and the dashboard see them like any other run. Optuna keeps its own
record of the study (``app.tuning.study``); this one is what the store's readers see.
"""

from __future__ import annotations

import json
import math
import secrets
import sqlite3
import time
from dataclasses import dataclass
from typing import Any

from app.store import RUN_ID_PATTERN, RunStore, StoreError
from app.sweeps.records import TrialRow
from ddpg.configuration.grids import Trial

SCHEMA = """
CREATE TABLE IF NOT EXISTS studies (
    study_id TEXT PRIMARY KEY,
    created_at REAL NOT NULL,
    updated_at REAL NOT NULL,
    status TEXT NOT NULL,
    space TEXT NOT NULL,
    space_json TEXT NOT NULL,
    base_json TEXT NOT NULL,
    overrides_json TEXT NOT NULL,
    metric TEXT NOT NULL,
    pruner TEXT NOT NULL,
    sampler_seed INTEGER NOT NULL,
    target INTEGER NOT NULL,
    message TEXT
);
CREATE TABLE IF NOT EXISTS study_trials (
    study_id TEXT NOT NULL REFERENCES studies(study_id),
    trial INTEGER NOT NULL,
    state TEXT NOT NULL,
    params_json TEXT NOT NULL,
    value REAL,
    ci_low REAL,
    ci_high REAL,
    message TEXT,
    updated_at REAL NOT NULL,
    PRIMARY KEY (study_id, trial)
);
CREATE TABLE IF NOT EXISTS study_runs (
    study_id TEXT NOT NULL,
    trial INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    run_id TEXT NOT NULL UNIQUE REFERENCES runs(run_id),
    PRIMARY KEY (study_id, trial, seed),
    FOREIGN KEY (study_id, trial) REFERENCES study_trials(study_id, trial)
);
"""

ENDED = ("complete", "pruned", "failed")  # a trial's states once it has ended; before: "running"


@dataclass(frozen=True)
class StudyRow:
    study_id: str
    created_at: float
    status: str
    space: str  # as given: a shipped space's name or a path
    space_json: str  # the validated space
    base_json: str  # the base preset's data with [set]: what every trial starts from
    overrides_json: str  # --set, --steps, --episodes: a list of overrides, for every trial
    metric: str
    pruner: str
    sampler_seed: int
    target: int  # trials to end before the study is finished
    message: str | None


@dataclass(frozen=True)
class StudyTrial:
    trial: int
    state: str
    params: dict[str, Any]
    value: float | None
    ci_low: float | None
    ci_high: float | None
    message: str | None
    run_ids: tuple[str, ...]


def new_study_id() -> str:
    return "study-" + time.strftime("%Y%m%d-%H%M%S") + "-" + secrets.token_hex(2)


def run_id_of(study_id: str, trial: int, seed: int) -> str:
    return f"{study_id}-{trial:04d}-s{seed}"


def has_study_tables(db: sqlite3.Connection) -> bool:
    """Whether the store has the study tables (a store no study was run in has not)."""
    return db.execute("SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name IN"
                      " ('studies', 'study_trials', 'study_runs')").fetchone()[0] == 3


def study_row(row: sqlite3.Row) -> StudyRow:
    return StudyRow(**{k: row[k] for k in StudyRow.__dataclass_fields__})


def find_study(db: sqlite3.Connection, study_id: str, where: object) -> StudyRow:
    """The study's row (shared with the read-only reader); StoreError naming the id, and the
    latest studies of the store at ``where``, for a bad or unknown id."""
    if not RUN_ID_PATTERN.match(study_id):
        raise StoreError(f"{study_id!r} is not a study id (`ddpg-tui studies` lists them)")
    tables = has_study_tables(db)
    row = db.execute("SELECT * FROM studies WHERE study_id = ?", (study_id,)).fetchone() if tables else None
    if row is None:
        known = [r[0] for r in db.execute("SELECT study_id FROM studies ORDER BY created_at DESC LIMIT 3")] \
            if tables else []
        hint = f" (latest: {', '.join(known)})" if known else " (it has no studies)"
        raise StoreError(f"no study {study_id!r} in {where}{hint}; `ddpg-tui studies` lists them")
    return study_row(row)


def read_study_trials(db: sqlite3.Connection, study_id: str) -> list[StudyTrial]:
    """Every trial of the study, in order, with its runs' ids (shared with the read-only reader)."""
    runs: dict[int, list[str]] = {}
    for trial, run_id in db.execute("SELECT trial, run_id FROM study_runs WHERE study_id = ? ORDER BY trial, seed",
                                    (study_id,)):
        runs.setdefault(trial, []).append(run_id)
    rows = db.execute("SELECT * FROM study_trials WHERE study_id = ? ORDER BY trial", (study_id,)).fetchall()
    return [StudyTrial(r["trial"], r["state"], json.loads(r["params_json"]), r["value"], r["ci_low"], r["ci_high"],
                       r["message"], tuple(runs.get(r["trial"], ()))) for r in rows]


class StudyRecords:
    """Study rows of one RunStore (same database, same single writer)."""

    def __init__(self, store: RunStore):
        self.store, self.db = store, store.db
        self.db.executescript(SCHEMA)

    def create(self, study_id: str, space: str, space_json: str, base: dict[str, Any],
               overrides: list[dict[str, Any]], metric: str, pruner: str, sampler_seed: int, target: int) -> None:
        now = time.time()
        with self.store.transaction():
            self.db.execute("INSERT INTO studies VALUES (?, ?, ?, 'running', ?, ?, ?, ?, ?, ?, ?, ?, NULL)",
                            (study_id, now, now, space, space_json, json.dumps(base), json.dumps(overrides),
                             metric, pruner, sampler_seed, target))

    def get(self, study_id: str) -> StudyRow:
        return find_study(self.db, study_id, self.store.path)

    def add_trial(self, study_id: str, trial: int, params: dict[str, Any], runs: list[Trial]) -> None:
        """The trial, and each of its runs as a pending run with its folder; one transaction."""
        now = time.time()
        run_ids = [run_id_of(study_id, trial, run.seed) for run in runs]
        for run_id in run_ids:
            self.store.run_dir(run_id).mkdir(parents=True, exist_ok=True)
        with self.store.transaction():
            self.db.execute("INSERT INTO study_trials (study_id, trial, state, params_json, updated_at)"
                            " VALUES (?, ?, 'running', ?, ?)", (study_id, trial, json.dumps(params), now))
            for run, run_id in zip(runs, run_ids):
                self.store.insert_run(run_id, run.config, "pending", now)
                self.db.execute("INSERT INTO study_runs VALUES (?, ?, ?, ?)", (study_id, trial, run.seed, run_id))

    def trials(self, study_id: str) -> list[StudyTrial]:
        return read_study_trials(self.db, study_id)

    def trial_runs(self, study_id: str, trial: int) -> list[TrialRow]:
        """The trial's runs as the sweeps' process pool takes them: indexed by seed."""
        rows = self.db.execute(
            "SELECT s.seed AS trial, 'trial ' || s.trial AS configuration, s.seed, s.run_id, r.status, r.episodes,"
            " r.steps, r.last_return, r.final_eval, r.config_json FROM study_runs s JOIN runs r USING (run_id)"
            " WHERE s.study_id = ? AND s.trial = ? ORDER BY s.seed", (study_id, trial)).fetchall()
        return [TrialRow(**{k: r[k] for k in TrialRow.__dataclass_fields__}) for r in rows]

    def end_trial(self, study_id: str, trial: int, state: str, value: float | None = None,
                  ci: tuple[float, float] | None = None, message: str | None = None) -> None:
        low, high = (None, None) if ci is None else (v if math.isfinite(v) else None for v in ci)
        with self.store.transaction():
            self.db.execute("UPDATE study_trials SET state = ?, value = ?, ci_low = ?, ci_high = ?, message = ?,"
                            " updated_at = ? WHERE study_id = ? AND trial = ?",
                            (state, value, low, high, message, time.time(), study_id, trial))

    def set_status(self, study_id: str, status: str, message: str | None = None) -> None:
        with self.store.transaction():
            self.db.execute("UPDATE studies SET status = ?, message = ?, updated_at = ? WHERE study_id = ?",
                            (status, message, time.time(), study_id))

    def set_target(self, study_id: str, target: int) -> None:
        with self.store.transaction():
            self.db.execute("UPDATE studies SET target = ?, updated_at = ? WHERE study_id = ?",
                            (target, time.time(), study_id))
