"""Read-only access to a run store, for watchers (the dashboard, ``ddpg-tui sweeps``, ``studies``, completion).

The connection is opened with ``mode=ro``, so a watcher can never write the store that a
headless sweep driver, its only writer, is filling; and it does not create the sweep tables
in a store that has none (``SweepRecords`` would).
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from app.store import DB_NAME, RUN_ID_PATTERN, StoreError
from app.sweeps.records import SweepRow, TrialRow, read_trials


@dataclass(frozen=True)
class SweepSummary:
    sweep: SweepRow
    finished: int
    total: int


@dataclass(frozen=True)
class TrialState:
    """What changes while a trial trains: the columns of ``runs`` a watcher polls."""

    trial: int
    status: str
    episodes: int
    steps: int
    last_return: float | None
    final_eval: float | None


@dataclass(frozen=True)
class Budget:
    """A trial's budget, in steps or in episodes, as its config sets it."""

    steps: int | None
    episodes: int | None

    @classmethod
    def of(cls, config_json: str) -> "Budget":
        train = json.loads(config_json)["train"]
        return cls(train.get("steps"), train.get("episodes"))

    def fraction(self, episodes: int, steps: int) -> float:
        """Share of the budget done, 0..1, in the budget's unit."""
        if self.steps:
            return min(1.0, steps / self.steps)
        return min(1.0, episodes / max(self.episodes or 1, 1))


class ReadOnlyStore:
    def __init__(self, runs_dir: Path | str):
        path = Path(runs_dir) / DB_NAME
        if not path.exists():
            raise StoreError(f"no run store at {path}")
        self.path = path
        try:
            self.db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=10.0,
                                      isolation_level=None)
        except sqlite3.Error as exc:
            raise StoreError(f"cannot read {path}: {exc}") from None
        self.db.row_factory = sqlite3.Row
        self._data_version: int | None = None

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> "ReadOnlyStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def changed(self) -> bool:
        """Whether another connection committed since the last call (true on the first):
        ``PRAGMA data_version`` costs no table read, so an idle sweep costs nothing to watch."""
        version = self.db.execute("PRAGMA data_version").fetchone()[0]
        changed, self._data_version = version != self._data_version, version
        return changed

    def forget(self) -> None:
        """Make the next ``changed()`` true (a read that failed is tried again)."""
        self._data_version = None

    @contextmanager
    def snapshot(self) -> Iterator[None]:
        """One read transaction: the queries inside see the same state of the store."""
        self.db.execute("BEGIN")
        try:
            yield
        finally:
            self.db.execute("COMMIT")

    def has_sweeps(self) -> bool:
        return self.db.execute(
            "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name IN ('sweeps', 'trials')"
        ).fetchone()[0] == 2

    def sweeps(self) -> list[SweepSummary]:
        """Every sweep, oldest first, with its trials finished and in all."""
        if not self.has_sweeps():
            return []
        rows = self.db.execute(
            "SELECT s.*, count(t.trial) AS total, coalesce(sum(r.status = 'finished'), 0) AS finished"
            " FROM sweeps s LEFT JOIN trials t USING (sweep_id) LEFT JOIN runs r USING (run_id)"
            " GROUP BY s.sweep_id ORDER BY s.created_at").fetchall()
        return [SweepSummary(_sweep_row(r), r["finished"], r["total"]) for r in rows]

    def get(self, sweep_id: str) -> SweepRow:
        """The sweep's row; StoreError (naming the latest sweeps) for an unknown id."""
        if not RUN_ID_PATTERN.match(sweep_id):
            raise StoreError(f"{sweep_id!r} is not a sweep id (`ddpg-tui sweeps` lists them)")
        row = None
        if self.has_sweeps():
            row = self.db.execute("SELECT * FROM sweeps WHERE sweep_id = ?", (sweep_id,)).fetchone()
        if row is None:
            known = [s.sweep.sweep_id for s in reversed(self.sweeps())][:3]
            hint = f" (latest: {', '.join(known)})" if known else " (it has no sweeps)"
            raise StoreError(f"no sweep {sweep_id!r} in {self.path}{hint}; `ddpg-tui sweeps` lists them")
        return _sweep_row(row)

    def trials(self, sweep_id: str) -> list[TrialRow]:
        """Every trial with its config; a sweep's trials are fixed when it is created."""
        return read_trials(self.db, sweep_id)

    def states(self, sweep_id: str) -> list[TrialState]:
        """The polled columns of every trial (no config: a few bytes a trial)."""
        rows = self.db.execute(
            "SELECT t.trial, r.status, r.episodes, r.steps, r.last_return, r.final_eval"
            " FROM trials t JOIN runs r USING (run_id) WHERE t.sweep_id = ? ORDER BY t.trial",
            (sweep_id,)).fetchall()
        return [TrialState(*r) for r in rows]

    def returns(self, run_id: str, after: int, upto: int) -> list[float]:
        """Episode returns of episodes after..upto (1-based, inclusive of upto), in order."""
        return [r[0] for r in self.db.execute(
            "SELECT return FROM episodes WHERE run_id = ? AND episode > ? AND episode <= ? ORDER BY episode",
            (run_id, after, upto))]

    def all_returns(self, sweep_id: str) -> dict[str, list[float]]:
        """Every trial's episode returns in one query (the first load of a large sweep)."""
        out: dict[str, list[float]] = {}
        for run_id, value in self.db.execute(
                "SELECT e.run_id, e.return FROM trials t JOIN episodes e USING (run_id)"
                " WHERE t.sweep_id = ? ORDER BY e.run_id, e.episode", (sweep_id,)):
            out.setdefault(run_id, []).append(value)
        return out


def _sweep_row(row: sqlite3.Row) -> SweepRow:
    return SweepRow(**{k: row[k] for k in SweepRow.__dataclass_fields__})
