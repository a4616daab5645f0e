"""Ids as people type them: a stored run, sweep or study named by its whole id or by a unique
start of it, as git takes a commit's. An ambiguous start exits 2 listing the ids it fits."""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Optional

from app.cli.exits import fail
from app.cli.options import runs_dir_option

TABLES = {"run": ("runs", "run_id"), "sweep": ("sweeps", "sweep_id"), "study": ("studies", "study_id")}
SHOWN = 10  # candidates an ambiguous start lists


def full_id(runs_dir: Optional[Path], kind: str, given: str) -> str:
    """The whole id that ``given`` starts, where exactly one stored ``kind`` id does; ``given``
    itself where it is whole, unknown or there is no store (the command's lookup then says
    what exists)."""
    return _resolved(kind, given, _starting_with(runs_dir_option(runs_dir), kind, given))


def full_ids(runs_dir: Optional[Path], kind: str, given: list[str]) -> list[str]:
    return [full_id(runs_dir, kind, g) for g in given]


def full_target(runs_dir: Optional[Path], given: str) -> str:
    """A compare target: a sweep's id or start, else a run's (a sweep's trials' run ids start
    with its id, so the sweep is asked first)."""
    sweeps = _starting_with(runs_dir_option(runs_dir), "sweep", given)
    return _resolved("sweep", given, sweeps) if sweeps else full_id(runs_dir, "run", given)


def _resolved(kind: str, given: str, matches: list[str]) -> str:
    if given in matches or not matches:
        return given
    if len(matches) == 1:
        return matches[0]
    count = len(matches) if len(matches) <= SHOWN else f"more than {SHOWN}"
    shown = ", ".join(matches[:SHOWN]) + (", …" if len(matches) > SHOWN else "")
    fail(f"ambiguous {kind} id", [f"{given!r} starts {count} {kind} ids: {shown}; give more of it"])


def _starting_with(root: Path, kind: str, given: str) -> list[str]:
    from app.store import StoreError
    from app.sweeps.read_only_store import ReadOnlyStore

    table, column = TABLES[kind]
    try:
        with ReadOnlyStore(root) as reader:
            rows = reader.db.execute(f"SELECT {column} FROM {table} WHERE substr({column}, 1, ?) = ?"
                                     f" ORDER BY {column} LIMIT {SHOWN + 1}", (len(given), given)).fetchall()
    except (StoreError, sqlite3.Error):  # no store, or no such table yet: the command's lookup says so
        return []
    return [r[0] for r in rows]
