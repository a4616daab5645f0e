"""Sweeps in the run store: a ``sweeps`` row per sweep and a ``trials`` row per trial.

Every trial is also an ordinary run (``runs`` row, run folder, checkpoints), created with
the sweep in one transaction and marked 'pending' until it starts, so ``runs``, ``export``,
``compare`` and the dashboard see a sweep's trials like any other run.
"""

from __future__ import annotations

import secrets
import time
from dataclasses import dataclass

from app.store import RunStore, StoreError, check_run_id
from ddpg.configuration.grids import Trial

SCHEMA = """
CREATE TABLE IF NOT EXISTS sweeps (
    sweep_id TEXT PRIMARY KEY,
    created_at REAL NOT NULL,
    updated_at REAL NOT NULL,
    status TEXT NOT NULL,
    grid TEXT NOT NULL,
    grid_json TEXT NOT NULL,
    message TEXT
);
CREATE TABLE IF NOT EXISTS trials (
    sweep_id TEXT NOT NULL REFERENCES sweeps(sweep_id),
    trial INTEGER NOT NULL,
    configuration TEXT NOT NULL,
    seed INTEGER NOT NULL,
    run_id TEXT NOT NULL UNIQUE REFERENCES runs(run_id),
    PRIMARY KEY (sweep_id, trial)
);
"""


@dataclass(frozen=True)
class TrialRow:
    trial: int
    configuration: str
    seed: int
    run_id: str
    status: str  # the run's
    episodes: int
    steps: int
    last_return: float | None
    final_eval: float | None
    config_json: str


@dataclass(frozen=True)
class SweepRow:
    sweep_id: str
    created_at: float
    status: str
    grid: str
    grid_json: str
    message: str | None


def read_trials(db, sweep_id: str) -> list[TrialRow]:
    """Every trial of the sweep with its run's columns (shared with the read-only watcher)."""
    rows = db.execute(
        "SELECT t.trial, t.configuration, t.seed, t.run_id, r.status, r.episodes, r.steps,"
        " r.last_return, r.final_eval, r.config_json FROM trials t JOIN runs r USING (run_id)"
        " WHERE t.sweep_id = ? ORDER BY t.trial", (sweep_id,)).fetchall()
    return [TrialRow(**{k: r[k] for k in TrialRow.__dataclass_fields__}) for r in rows]


def new_sweep_id() -> str:
    return "sweep-" + time.strftime("%Y%m%d-%H%M%S") + "-" + secrets.token_hex(2)


class SweepRecords:
    """Sweep rows of one RunStore (same database, same single writer)."""

    def __init__(self, store: RunStore):
        self.store, self.db = store, store.db
        self.db.executescript(SCHEMA)

    def create(self, grid: str, grid_json: str, trials: list[Trial]) -> str:
        """The sweep, and every trial as a pending run with its folder; one transaction."""
        sweep_id = new_sweep_id()
        now = time.time()
        run_ids = [f"{sweep_id}-{t.index:04d}" for t in trials]
        for run_id in run_ids:
            self.store.run_dir(run_id).mkdir(parents=True, exist_ok=True)
        with self.store.transaction():
            self.db.execute("INSERT INTO sweeps VALUES (?, ?, ?, 'running', ?, ?, NULL)",
                            (sweep_id, now, now, grid, grid_json))
            for trial, run_id in zip(trials, run_ids):
                self.store.insert_run(run_id, trial.config, "pending", now)
                self.db.execute("INSERT INTO trials VALUES (?, ?, ?, ?, ?)",
                                (sweep_id, trial.index, trial.configuration, trial.seed, run_id))
        return sweep_id

    def get(self, sweep_id: str) -> SweepRow:
        row = self.db.execute("SELECT * FROM sweeps WHERE sweep_id = ?", (check_run_id(sweep_id),)).fetchone()
        if row is None:
            known = [r[0] for r in self.db.execute("SELECT sweep_id FROM sweeps ORDER BY created_at DESC LIMIT 3")]
            hint = f" (latest: {', '.join(known)})" if known else ""
            raise StoreError(f"no sweep {sweep_id!r} in {self.store.path}{hint}; `ddpg-tui sweeps` lists them")
        return SweepRow(**{k: row[k] for k in SweepRow.__dataclass_fields__})

    def trials(self, sweep_id: str) -> list[TrialRow]:
        return read_trials(self.db, sweep_id)

    def finished_groups(self, sweep_id: str) -> tuple[dict[str, list[str]], list[str]]:
        """``groups`` of the finished trials only, and the run ids of the others."""
        groups: dict[str, list[str]] = {}
        unfinished = []
        for t in self.trials(sweep_id):
            if t.status == "finished":
                groups.setdefault(t.configuration, []).append(t.run_id)
            else:
                unfinished.append(t.run_id)
        return groups, unfinished

    def set_status(self, sweep_id: str, status: str, message: str | None = None) -> None:
        with self.store.transaction():
            self.db.execute("UPDATE sweeps SET status = ?, message = ?, updated_at = ? WHERE sweep_id = ?",
                            (status, message, time.time(), sweep_id))

    def summary(self, sweep_id: str) -> dict[str, int]:
        counts: dict[str, int] = {}
        for t in self.trials(sweep_id):
            counts[t.status] = counts.get(t.status, 0) + 1
        return counts
