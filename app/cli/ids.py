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
    matches = _starting_with(runs_dir_option(runs_dir), kind, given)
    if given in matches or not matches:
        return given
    if len(matches) == 1:
        return matches[0]
    shown = ", ".join(matches[:SHOWN]) + (", …" if len(matches) > SHOWN else "")
    fail(f"ambiguous {kind} id", [f"{given!r} starts {len(matches) if len(matches) <= SHOWN else 'more than ' + str(SHOWN)} "
                                  f"{kind} ids: {shown}; give more of it"])


def full_ids(runs_dir: Optional[Path], kind: str, given: list[str]) -> list[str]:
    return [full_id(runs_dir, kind, g) for g in given]


def _starting_with(root: Path, kind: str, given: str) -> list[str]:
    table, column = TABLES[kind]
    path = root / "runs.sqlite"
    if not path.is_file():
        return []
    try:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=10)
        try:
            rows = db.execute(f"SELECT {column} FROM {table} WHERE substr({column}, 1, ?) = ? ORDER BY {column}"
                              f" LIMIT {SHOWN + 1}", (len(given), given)).fetchall()
        finally:
            db.close()
    except sqlite3.Error:  # no such table yet, or a store another error is reported for
        return []
    return [r[0] for r in rows]


def full_target(runs_dir: Optional[Path], given: str) -> str:
    """A compare target: a sweep's id or start, else a run's (a sweep's trials' run ids start
    with its id, so the sweep is asked first)."""
    is_sweep = bool(_starting_with(runs_dir_option(runs_dir), "sweep", given))
    return full_id(runs_dir, "sweep" if is_sweep else "run", given)
