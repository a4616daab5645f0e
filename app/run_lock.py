"""A run's lock (``train.lock`` in its folder): one process trains a run at a time.

A training process holds its runs' locks until it exits, so an orphan of a killed driver
that is still finishing a run keeps whoever trains that run next waiting.
"""

from __future__ import annotations

import fcntl
from pathlib import Path

LOCK_NAME = "train.lock"

_held: list = []


def hold_run_lock(run_dir: Path) -> None:
    """Wait until no other process trains this run, then hold its lock until this one exits."""
    _held.append(_lock(run_dir))


def wait_until_untrained(run_dir: Path) -> None:
    """Return once no process (an orphan of a killed driver, say) trains this run."""
    _lock(run_dir).close()


def _lock(run_dir: Path):
    run_dir.mkdir(parents=True, exist_ok=True)
    handle = open(run_dir / LOCK_NAME, "a+")
    fcntl.flock(handle, fcntl.LOCK_EX)
    return handle
