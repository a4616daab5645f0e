"""Faults on purpose, for the soak and the fault tests: which process trains a run, kill -9,
waiting for an event in the run store (never a guessed sleep)."""

from __future__ import annotations

import os
import signal
import sqlite3
import time
from collections.abc import Callable
from contextlib import closing
from pathlib import Path
from typing import TypeVar

from app.run_lock import LOCK_NAME

T = TypeVar("T")


def trainer_pids(run_dir: Path) -> list[int]:
    """The processes that hold the run's ``train.lock`` open: whoever trains it now (a local
    training child, a Ray worker, an orphan of a killed driver still finishing)."""
    target = str((run_dir / LOCK_NAME).resolve())
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            if any(os.readlink(fd) == target for fd in (proc / "fd").iterdir()):
                pids.append(int(proc.name))
        except OSError:  # gone meanwhile, or not ours to read
            continue
    return pids


def parent_pid(pid: int) -> int | None:
    try:
        stat = (Path("/proc") / str(pid) / "stat").read_text()
    except OSError:
        return None
    return int(stat.rpartition(")")[2].split()[1])  # after "(name)": state, then ppid


def kill9(pid: int) -> bool:
    """kill -9; False when the process was already gone."""
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        return False
    return True


def wait_until(predicate: Callable[[], T], what: str, timeout: float = 240.0, poll: float = 0.2) -> T:
    """``predicate()``'s first truthy value; TimeoutError naming ``what`` after ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(poll)


def store_rows(runs_dir: Path, query: str, params: tuple = ()) -> list[sqlite3.Row]:
    """Rows of a read-only query on the run store; none while the store or its tables do not
    exist yet (a driver starting up)."""
    path = runs_dir / "runs.sqlite"
    if not path.exists():
        return []
    try:
        with closing(sqlite3.connect(path, timeout=30)) as db:
            db.row_factory = sqlite3.Row
            return db.execute(query, params).fetchall()
    except sqlite3.OperationalError:  # no such table yet
        return []


TRIALS = ("SELECT t.sweep_id, t.trial, t.configuration, t.seed, t.run_id, r.status, r.episodes, r.message"
          " FROM trials t JOIN runs r USING (run_id) ORDER BY t.sweep_id, t.trial")


def trial_rows(runs_dir: Path) -> list[sqlite3.Row]:
    """Every sweep trial in the store with its run's status and stored episodes."""
    return store_rows(runs_dir, TRIALS)
