"""A small sweep in a run store, written as the sweep driver writes one (SweepRecords rows,
then each trial's Episode, Eval and Finished events), from fixed numbers: no training, no
clock in what the tests look at."""

from __future__ import annotations

import math
from pathlib import Path
from unittest import mock

from app.store import RunStore
from app.sweeps.records import SweepRecords
from ddpg.configuration.grids import grid_to_json, parse_grid, trials
from ddpg.run.events import Episode, Eval, Finished

SWEEP_ID = "sweep-20260101-000000-test"
LENGTH = 200  # steps per episode, as Pendulum's
GRID = {
    "description": "two strategies, for tests",
    "base": "pendulum-uniform",
    "seeds": 3,
    "set": {"train.steps": 20 * LENGTH, "train.episodes": None, "buffer.size": 5000},
    "axes": [{"field": "buffer.strategy", "values": [{"kind": "uniform"}, {"kind": "softmax", "beta": 0.5}],
              "labels": ["uniform", "softmax"]}],
}
# trial -> (status, episodes stored): configuration-major, seeds 0, 1, 2
PLAN = {0: ("finished", 20), 1: ("finished", 20), 2: ("running", 12),
        3: ("finished", 20), 4: ("failed", 7), 5: ("pending", 0)}


def trial_return(trial: int, episode: int) -> float:
    return round(-1400 + 900 * (1 - math.exp(-episode / 6)) + 60 * math.sin(1.3 * episode + trial) + 25 * trial, 2)


def record_episodes(store: RunStore, run_id: str, trial: int, first: int, last: int) -> None:
    for ep in range(first, last + 1):
        store.record(run_id, Episode(ep, ep * LENGTH, trial_return(trial, ep), LENGTH, {"all": ep * LENGTH},
                                     None, 400.0))
        if ep % 10 == 0:
            value = trial_return(trial, ep) + 50
            store.record(run_id, Eval(ep * LENGTH, ep, value, 10.0, -40.0, -42.0, (value,)))


def make_sweep(runs_dir: Path, plan: dict[int, tuple[str, int]] = PLAN, sweep_id: str = SWEEP_ID) -> str:
    with RunStore(runs_dir) as store, mock.patch("app.sweeps.records.new_sweep_id", return_value=sweep_id):
        records = SweepRecords(store)
        grid = parse_grid(GRID)
        records.create("tests/small.toml", grid_to_json(grid), trials(grid))
        for t in records.trials(sweep_id):
            status, episodes = plan[t.trial]
            if status == "pending":
                continue
            store.set_status(t.run_id, "running")
            record_episodes(store, t.run_id, t.trial, 1, episodes)
            if status != "running":
                message = "diverged (test)" if status == "failed" else None
                store.record(t.run_id, Finished(status, episodes * LENGTH, episodes, message))
    return sweep_id


def run_id_of(trial: int, sweep_id: str = SWEEP_ID) -> str:
    return f"{sweep_id}-{trial:04d}"
