"""What the soak checks once everything it killed has been resumed: every run finished,
every episode stored once (read back with `ddpg-tui export`), the store's integrity, and
each run's returns equal to those of its uninterrupted twin."""

from __future__ import annotations

import csv
from pathlib import Path

from bench.cli_process import run_cli
from bench.faults import store_rows

EPISODE_LENGTH = 200  # Pendulum-v1's


class SoakFailure(Exception):
    """A promise the soak found broken."""


def exported_returns(runs_dir: Path, run_ids: list[str], episodes: int, csv_path: Path) -> dict[str, list[float]]:
    """Each run's returns in episode order, from `ddpg-tui export`; its episodes must be
    1, 2, ... ``episodes``, each once, episode N at N x 200 steps."""
    done = run_cli(["export", *run_ids, "--csv", str(csv_path)], runs_dir)
    if done.returncode != 0:
        raise SoakFailure(f"ddpg-tui export exited {done.returncode}: {done.stderr.strip()}")
    rows: dict[str, list[dict]] = {run_id: [] for run_id in run_ids}
    with csv_path.open(newline="") as f:
        for row in csv.DictReader(f):
            rows[row["run_id"]].append(row)
    returns = {}
    for run_id, stored in rows.items():
        numbers = [int(r["episode"]) for r in stored]
        if numbers != list(range(1, episodes + 1)):
            missing = sorted(set(range(1, episodes + 1)) - set(numbers))
            twice = sorted({n for n in numbers if numbers.count(n) > 1})
            extra = sorted(set(numbers) - set(range(1, episodes + 1)))
            raise SoakFailure(f"{run_id}: episodes 1..{episodes} not stored once each "
                              f"(missing {missing}, twice {twice}, beyond {extra})")
        if any(int(r["step"]) != int(r["episode"]) * EPISODE_LENGTH for r in stored):
            raise SoakFailure(f"{run_id}: an episode's step is not its number x {EPISODE_LENGTH}")
        returns[run_id] = [float(r["return"]) for r in stored]
    return returns


def check_finished(runs_dir: Path, run_ids: list[str]) -> None:
    status = {r["run_id"]: (r["status"], r["message"]) for r in store_rows(runs_dir, "SELECT * FROM runs")}
    for run_id in run_ids:
        if status.get(run_id, ("missing", None))[0] != "finished":
            raise SoakFailure(f"{run_id}: {status.get(run_id)}, not finished")


def check_integrity(runs_dir: Path) -> None:
    (row,) = store_rows(runs_dir, "PRAGMA integrity_check")
    if row[0] != "ok":
        raise SoakFailure(f"PRAGMA integrity_check of {runs_dir}: {row[0]}")


def check_returns(name: str, returns: list[float], uninterrupted: list[float]) -> None:
    if returns != uninterrupted:
        first = next(i for i, (a, b) in enumerate(zip(returns, uninterrupted)) if a != b) \
            if len(returns) == len(uninterrupted) else min(len(returns), len(uninterrupted))
        raise SoakFailure(f"{name}: returns differ from the uninterrupted run's from episode {first + 1}")
