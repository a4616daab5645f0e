"""The run store: one SQLite database (WAL) under the runs dir.

It holds each run's config and status and the rows of its event stream. The process that
drives training is the only writer; readers (``runs``, ``export``, the dashboard) may open
it at any time.
"""

from __future__ import annotations

import csv
import json
import re
import secrets
import sqlite3
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Iterable

from ddpg import strategies
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Checkpoint, Episode, Eval, Event, FinalEval, Finished, PolicySaved, Update

DB_NAME = "runs.sqlite"
RUN_ID_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")
STORED_EVENTS = (Episode, Eval, Update, Checkpoint, PolicySaved, FinalEval, Finished)  # the events that write rows

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    run_id TEXT PRIMARY KEY,
    created_at REAL NOT NULL,
    updated_at REAL NOT NULL,
    status TEXT NOT NULL,
    env_id TEXT NOT NULL,
    strategy TEXT NOT NULL,
    config_json TEXT NOT NULL,
    episodes INTEGER NOT NULL DEFAULT 0,
    steps INTEGER NOT NULL DEFAULT 0,
    last_return REAL,
    best_eval REAL,
    final_eval REAL,
    checkpoint_step INTEGER,
    message TEXT,
    precision TEXT,
    provenance_json TEXT,
    best_step INTEGER
);
CREATE TABLE IF NOT EXISTS episodes (
    run_id TEXT NOT NULL REFERENCES runs(run_id),
    episode INTEGER NOT NULL,
    step INTEGER NOT NULL,
    return REAL NOT NULL,
    length INTEGER NOT NULL,
    fill_json TEXT NOT NULL,
    threshold REAL,
    steps_per_second REAL,
    distance REAL,
    PRIMARY KEY (run_id, episode)
);
CREATE TABLE IF NOT EXISTS evals (
    run_id TEXT NOT NULL REFERENCES runs(run_id),
    step INTEGER NOT NULL,
    episode INTEGER NOT NULL,
    mean_return REAL,
    std_return REAL,
    q_estimate REAL,
    discounted_return REAL,
    returns_json TEXT NOT NULL,
    value_states INTEGER,
    PRIMARY KEY (run_id, step)
);
CREATE TABLE IF NOT EXISTS final_evals (
    run_id TEXT NOT NULL REFERENCES runs(run_id),
    policy TEXT NOT NULL,
    step INTEGER NOT NULL,
    episodes INTEGER NOT NULL,
    mean_return REAL,
    std_return REAL,
    low REAL,
    high REAL,
    returns_json TEXT NOT NULL,
    first_seed INTEGER NOT NULL,
    PRIMARY KEY (run_id, policy)
);
CREATE TABLE IF NOT EXISTS updates (
    run_id TEXT NOT NULL REFERENCES runs(run_id),
    step INTEGER NOT NULL,
    updates INTEGER NOT NULL,
    critic_loss REAL,
    actor_loss REAL,
    mean_q REAL,
    PRIMARY KEY (run_id, step)
);
"""


class StoreError(Exception):
    """A run dir that cannot be used, or a run that does not exist; the message is for the user."""


@dataclass(frozen=True)
class RunRow:
    run_id: str
    created_at: float
    status: str
    env_id: str
    strategy: str
    episodes: int
    steps: int
    last_return: float | None
    best_eval: float | None
    final_eval: float | None
    checkpoint_step: int | None
    message: str | None
    config_json: str
    # The hidden-layer product precision the run trained with ("mixed": resumed under
    # another), and what else its machine resolved (ddpg.run.provenance); None: not recorded.
    precision: str | None = None
    provenance_json: str | None = None
    best_step: int | None = None  # the step of the evaluation whose policy is best_policy.pt

    def to_dict(self) -> dict[str, Any]:
        out = {k: v for k, v in self.__dict__.items() if k not in ("config_json", "provenance_json")}
        out["config"] = json.loads(self.config_json)
        out["provenance"] = json.loads(self.provenance_json) if self.provenance_json else None
        return out


def check_run_id(run_id: str) -> str:
    if not RUN_ID_PATTERN.match(run_id):
        raise StoreError(f"{run_id!r} is not a run id (letters, digits, '-' and '_', at most 64)")
    return run_id


def new_run_id() -> str:
    return time.strftime("%Y%m%d-%H%M%S") + "-" + secrets.token_hex(3)


class RunStore:
    def __init__(self, runs_dir: Path | str, *, create: bool = True):
        self.runs_dir = Path(runs_dir)
        self.path = self.runs_dir / DB_NAME
        if not create and not self.path.exists():
            raise StoreError(f"no run store at {self.path}")
        try:
            self.runs_dir.mkdir(parents=True, exist_ok=True)
            self.db = self._open()
        except (OSError, sqlite3.Error) as exc:
            raise StoreError(f"cannot use runs dir {self.runs_dir}: {exc}") from None
        self.db.row_factory = sqlite3.Row

    def _open(self, patience_s: float = 60.0) -> sqlite3.Connection:
        """Connect and set up. Switching a new file to WAL can fail at once with 'database
        is locked' while another process sets it up too (SQLite does not wait on the busy
        timeout there), so set-up is retried until ``patience_s`` runs out."""
        deadline = time.monotonic() + patience_s
        while True:
            db = sqlite3.connect(self.path, timeout=patience_s, isolation_level=None)
            try:
                db.execute(f"PRAGMA busy_timeout = {int(patience_s * 1000)}")
                db.execute("PRAGMA journal_mode = WAL")
                db.execute("PRAGMA synchronous = NORMAL")
                db.executescript(_SCHEMA)
                _migrate(db)
                return db
            except sqlite3.OperationalError as exc:
                db.close()
                if "locked" not in str(exc) or time.monotonic() > deadline:
                    raise
                time.sleep(0.05)
            except BaseException:
                db.close()
                raise

    def close(self) -> None:
        self.db.close()

    @contextmanager
    def transaction(self):
        """BEGIN IMMEDIATE takes the write lock up front, so concurrent writers queue on the
        busy timeout instead of failing with 'database is locked' on a lock upgrade."""
        self.db.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        self.db.execute("COMMIT")

    def __enter__(self) -> "RunStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run_dir(self, run_id: str) -> Path:
        """The run's own folder (checkpoints); the id is checked, so it stays inside runs_dir."""
        return self.runs_dir / check_run_id(run_id)

    def make_run_dir(self, run_id: str) -> Path:
        """Create the run's folder now, so an unwritable one is reported before training."""
        path = self.run_dir(run_id)
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            self.set_status(run_id, "failed", f"cannot create {path}: {exc}")
            raise StoreError(f"cannot create the run folder {path}: {exc}") from None
        return path

    # -- writing ---------------------------------------------------------------------------
    def create_run(self, config: RunConfig, run_id: str | None = None, *, status: str = "running") -> str:
        """A new run row (``status`` 'pending' for a sweep's trial not started yet)."""
        run_id = check_run_id(run_id or new_run_id())
        now = time.time()
        with self.transaction():
            self.insert_run(run_id, config, status, now)
        return run_id

    def insert_run(self, run_id: str, config: RunConfig, status: str, now: float) -> None:
        """The INSERT of ``create_run``, for callers already inside ``transaction()``."""
        self.db.execute(
            "INSERT INTO runs (run_id, created_at, updated_at, status, env_id, strategy, config_json)"
            " VALUES (?, ?, ?, ?, ?, ?, ?)",
            (run_id, now, now, status, config.env.id, config.strategy_summary(), config.model_dump_json()),
        )

    def rewind(self, run_id: str, step: int, episode: int) -> None:
        """Drop the rows a crashed or stopped run wrote after its checkpoint at (step, episode),
        so the resumed run writes each of them exactly once; the run is running again."""
        with self.transaction():
            self.db.execute("DELETE FROM episodes WHERE run_id = ? AND episode > ?", (run_id, episode))
            self.db.execute("DELETE FROM evals WHERE run_id = ? AND step > ?", (run_id, step))
            self.db.execute("DELETE FROM updates WHERE run_id = ? AND step > ?", (run_id, step))
            self.db.execute("DELETE FROM final_evals WHERE run_id = ?", (run_id,))  # the run is not over
            last = self.db.execute(
                "SELECT return FROM episodes WHERE run_id = ? ORDER BY episode DESC LIMIT 1", (run_id,)
            ).fetchone()
            evals = self.db.execute(
                "SELECT max(mean_return), (SELECT mean_return FROM evals WHERE run_id = ?1"
                " ORDER BY step DESC LIMIT 1), (SELECT step FROM evals WHERE run_id = ?1"
                " ORDER BY mean_return DESC, step LIMIT 1) FROM evals WHERE run_id = ?1", (run_id,)
            ).fetchone()
            self.db.execute(
                "UPDATE runs SET status = 'running', message = NULL, episodes = ?, steps = ?,"
                " last_return = ?, best_eval = ?, final_eval = ?, best_step = ?, updated_at = ? WHERE run_id = ?",
                (episode, step, last[0] if last else None, evals[0], evals[1], evals[2], time.time(), run_id),
            )

    def set_provenance(self, run_id: str, recorded: dict[str, Any]) -> None:
        """What the run's machine resolved it to at a (re)start; a resume that trains with
        another precision than before marks the run's precision "mixed"."""
        with self.transaction():
            self.db.execute(
                "UPDATE runs SET precision = CASE WHEN precision IS NULL OR precision = ?1 THEN ?1"
                " ELSE 'mixed' END, provenance_json = ?2, updated_at = ?3 WHERE run_id = ?4",
                (recorded.get("precision"), json.dumps(recorded, sort_keys=True), time.time(), run_id),
            )

    def set_status(self, run_id: str, status: str, message: str | None = None) -> None:
        with self.transaction():
            self.db.execute(
                "UPDATE runs SET status = ?, message = ?, updated_at = ? WHERE run_id = ?",
                (status, message, time.time(), run_id),
            )

    def record(self, run_id: str, event: Event) -> None:
        """Store one event of the training stream; rows are keyed so a replay overwrites."""
        if isinstance(event, STORED_EVENTS):  # others (RunStarted) take no write lock
            with self.transaction():
                self._write(run_id, event)

    def record_all(self, run_id: str, events: Iterable[Event]) -> None:
        """Store many events of one run as ``record`` stores each, in one transaction: all or none."""
        with self.transaction():
            for event in events:
                self._write(run_id, event)

    def _write(self, run_id: str, event: Event) -> None:
        if isinstance(event, Episode):
            self.db.execute(
                "INSERT OR REPLACE INTO episodes (run_id, episode, step, return, length, fill_json,"
                " threshold, steps_per_second, distance) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (run_id, event.episode, event.step, event.return_, event.length,
                 json.dumps(event.fill), _finite(event.threshold), event.steps_per_second,
                 _finite(event.distance)),
            )
            self.db.execute(
                "UPDATE runs SET episodes = ?, steps = ?, last_return = ?, updated_at = ? WHERE run_id = ?",
                (event.episode, event.step, event.return_, time.time(), run_id),
            )
        elif isinstance(event, Eval):
            self.db.execute(
                "INSERT OR REPLACE INTO evals (run_id, step, episode, mean_return, std_return,"
                " q_estimate, discounted_return, returns_json, value_states)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (run_id, event.step, event.episode, event.mean_return, event.std_return,
                 event.q_estimate, event.discounted_return,
                 json.dumps(list(event.returns)), event.value_states),
            )
            self.db.execute(
                "UPDATE runs SET final_eval = ?, best_eval = max(coalesce(best_eval, ?), ?),"
                " updated_at = ? WHERE run_id = ?",
                (event.mean_return, event.mean_return, event.mean_return, time.time(), run_id),
            )
        elif isinstance(event, Update):
            self.db.execute(
                "INSERT OR REPLACE INTO updates VALUES (?, ?, ?, ?, ?, ?)",
                (run_id, event.step, event.updates, event.critic_loss, event.actor_loss, event.mean_q),
            )
        elif isinstance(event, FinalEval):
            self.db.execute(
                "INSERT OR REPLACE INTO final_evals VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (run_id, event.policy, event.step, event.episodes, event.mean_return, _finite(event.std_return),
                 _finite(event.low), _finite(event.high), json.dumps(list(event.returns)), event.first_seed),
            )
        elif isinstance(event, PolicySaved):
            if event.kind == "best":
                self.db.execute("UPDATE runs SET best_step = ?, updated_at = ? WHERE run_id = ?",
                                (event.step, time.time(), run_id))
        elif isinstance(event, Checkpoint):
            self.db.execute(
                "UPDATE runs SET checkpoint_step = ?, updated_at = ? WHERE run_id = ?",
                (event.step, time.time(), run_id),
            )
        elif isinstance(event, Finished):
            self.db.execute(
                "UPDATE runs SET status = ?, message = ?, steps = max(steps, ?), updated_at = ?"
                " WHERE run_id = ?",
                (event.status, event.message, event.step, time.time(), run_id),
            )

    # -- reading ---------------------------------------------------------------------------
    def runs(self) -> list[RunRow]:
        """Every run, oldest first."""
        rows = self.db.execute("SELECT * FROM runs ORDER BY created_at, run_id").fetchall()
        return [_run_row(r) for r in rows]

    def newest_runs(self, limit: int | None = None, older_than: RunRow | None = None) -> list[RunRow]:
        """The newest ``limit`` runs (None: all), newest first; with ``older_than``, those
        created before that run: the next page after it. Read along the created_at index."""
        where, params = "", []
        if older_than is not None:
            where, params = "WHERE (created_at, run_id) < (?, ?)", [older_than.created_at, older_than.run_id]
        rows = self.db.execute(f"SELECT * FROM runs {where} ORDER BY created_at DESC, run_id DESC LIMIT ?",
                               (*params, -1 if limit is None else limit)).fetchall()
        return [_run_row(r) for r in rows]

    def count_runs(self) -> int:
        return self.db.execute("SELECT count(*) FROM runs").fetchone()[0]

    def last_change(self) -> tuple[int, float | None]:
        """How many runs there are and when any last changed: what a listing compares to see
        that nothing changed, without reading a run (both from an index)."""
        return tuple(self.db.execute("SELECT count(*), max(updated_at) FROM runs").fetchone())

    def runs_changed_since(self, when: float) -> list[RunRow]:
        """The runs written at or after ``when`` (a ``last_change`` time), along the updated_at index."""
        rows = self.db.execute("SELECT * FROM runs WHERE updated_at >= ? ORDER BY updated_at", (when,)).fetchall()
        return [_run_row(r) for r in rows]

    def get_run(self, run_id: str) -> RunRow:
        row = self.db.execute("SELECT * FROM runs WHERE run_id = ?", (check_run_id(run_id),)).fetchone()
        if row is None:
            raise StoreError(f"no run {run_id!r} in {self.path}; `ddpg-tui runs` lists them")
        return _run_row(row)

    def episodes(self, run_id: str) -> list[sqlite3.Row]:
        return self.db.execute(
            "SELECT * FROM episodes WHERE run_id = ? ORDER BY episode", (run_id,)
        ).fetchall()

    def episode_columns(self, run_ids: list[str], column: str) -> dict[str, list]:
        """One column of many runs' episodes (``return`` or ``distance``), each run's in episode
        order: a query per ``IN_CHUNK`` runs, not one per run. A run without episodes maps to []."""
        if column not in ("return", "distance"):
            raise ValueError(f"episode column {column!r}: return or distance")
        out: dict[str, list] = {run_id: [] for run_id in run_ids}
        unique = list(out)
        for start in range(0, len(unique), IN_CHUNK):
            chunk = unique[start:start + IN_CHUNK]
            for run_id, value in self.db.execute(
                    f'SELECT run_id, "{column}" FROM episodes WHERE run_id IN ({", ".join("?" * len(chunk))})'
                    " ORDER BY run_id, episode", chunk):
                out[run_id].append(value)
        return out

    def evals(self, run_id: str) -> list[sqlite3.Row]:
        return self.db.execute("SELECT * FROM evals WHERE run_id = ? ORDER BY step", (run_id,)).fetchall()

    def final_evals(self, run_id: str) -> dict[str, sqlite3.Row]:
        """The run's final evaluations by policy ("final", "best"); none before it finished."""
        rows = self.db.execute("SELECT * FROM final_evals WHERE run_id = ?", (run_id,)).fetchall()
        return {row["policy"]: row for row in rows}

    def final_eval_summaries(self, run_ids: list[str]) -> dict[str, dict[str, dict[str, Any]]]:
        """The final evaluations of many runs at once, by run and policy, without the returns."""
        out: dict[str, dict[str, dict[str, Any]]] = {}
        for chunk in (run_ids[i:i + 500] for i in range(0, len(run_ids), 500)):
            marks = ",".join("?" * len(chunk))
            for row in self.db.execute(f"SELECT * FROM final_evals WHERE run_id IN ({marks})", chunk):
                out.setdefault(row["run_id"], {})[row["policy"]] = {
                    key: row[key] for key in row.keys() if key not in ("run_id", "policy", "returns_json")}
        return out

    def updates(self, run_id: str) -> list[sqlite3.Row]:
        return self.db.execute("SELECT * FROM updates WHERE run_id = ? ORDER BY step", (run_id,)).fetchall()

    def recorded_episodes(self, run_id: str) -> int:
        """How many of the run's episodes 1, 2, ... are stored without a gap (0 with a gap)."""
        row = self.db.execute("SELECT count(*), coalesce(max(episode), 0) FROM episodes WHERE run_id = ?",
                              (run_id,)).fetchone()
        return row[0] if row[0] == row[1] else 0

    def integrity_ok(self) -> bool:
        return self.db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"


# Columns added after a table first shipped: (table, column, declaration). A store made
# before them gets them on open; their old rows read NULL.
_ADDED_COLUMNS = [("evals", "value_states", "INTEGER"), ("runs", "precision", "TEXT"),
                  ("runs", "provenance_json", "TEXT"), ("episodes", "distance", "REAL"),
                  ("runs", "best_step", "INTEGER")]


# Indexes, created on open, so a store made before one gets it too. The primary keys already
# index episodes, evals and updates by (run_id, ...); these serve listings of the newest runs
# (``newest_runs``) and the dashboard's look for what changed (``last_change``).
INDEXES = {"runs_by_created": "runs (created_at, run_id)", "runs_by_updated": "runs (updated_at)"}
IN_CHUNK = 500  # run ids in one ``IN (...)``: well under SQLite's limit on a query's parameters


def _migrate(db: sqlite3.Connection) -> None:
    for table, column, declaration in _ADDED_COLUMNS:
        if column in {row[1] for row in db.execute(f"PRAGMA table_info({table})")}:
            continue
        try:
            db.execute(f"ALTER TABLE {table} ADD COLUMN {column} {declaration}")
        except sqlite3.OperationalError as exc:  # another process added it first
            if "duplicate column" not in str(exc):
                raise
    for name, on in INDEXES.items():
        db.execute(f"CREATE INDEX IF NOT EXISTS {name} ON {on}")


def _finite(value: float | None) -> float | None:
    return None if value is None or value != value or abs(value) == float("inf") else value


def _run_row(row: sqlite3.Row) -> RunRow:
    return RunRow(**{k: row[k] for k in RunRow.__dataclass_fields__})


def episode_columns() -> list[str]:
    """The episode export's header: a ``fill_<part>`` column for each buffer part a registered
    strategy declares (``ddpg.strategies.part_names``), empty in the rows of runs without it."""
    return ["run_id", "env_id", "strategy", "episode", "step", "return", "length",
            *(f"fill_{part}" for part in strategies.part_names()), "threshold", "distance"]


EVAL_COLUMNS = ["run_id", "env_id", "strategy", "step", "episode", "mean_return", "std_return",
                "q_estimate", "discounted_return", "value_states"]


def export_csv(store: RunStore, run_ids: list[str], out: IO[str], *, evals: bool = False) -> int:
    """Write the episode (or evaluation) rows of the runs as CSV; returns the row count."""
    runs = [store.get_run(r) for r in run_ids]  # every id checked before anything is written
    writer = csv.writer(out)
    parts = strategies.part_names()
    writer.writerow(EVAL_COLUMNS if evals else episode_columns())
    count = 0
    for run in runs:
        head = [run.run_id, run.env_id, run.strategy]
        if evals:
            for r in store.evals(run.run_id):
                writer.writerow(head + [r["step"], r["episode"], r["mean_return"], r["std_return"],
                                        r["q_estimate"], r["discounted_return"], r["value_states"]])
                count += 1
            continue
        for r in store.episodes(run.run_id):
            fill = json.loads(r["fill_json"])
            writer.writerow(head + [r["episode"], r["step"], r["return"], r["length"],
                                    *(fill.get(part, "") for part in parts),
                                    "" if r["threshold"] is None else r["threshold"],
                                    "" if r["distance"] is None else r["distance"]])
            count += 1
    return count

