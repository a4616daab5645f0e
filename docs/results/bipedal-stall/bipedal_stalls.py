"""Does stratified sampling stall BipedalWalker more often than uniform? The ``bipedal-stall``
sweep's runs, read from their store, each run's final policy rolled out again.

A *stall* is the report's "stays stationary without falling": an episode that runs to the
time limit (1,600 steps: it never fell) while its hull moved less than STALL_DISTANCE (the
course is about 88 long; a walking policy covers that in about 1,000 steps). A *fall* ends
the episode early short of the course's end.

Per run: the final return and distance (means of the last 10 training episodes, as
``compare`` takes them), the stall and fall shares of its last 50 training episodes, and over
10 noise-free episodes of its final checkpoint (seeds 0-9 of a fresh env) the mean return,
the mean distance and the stall share, written one row a run (the per-run columns of this
folder's runs.csv). Only the seeds that every configuration has finished are used. The
paired statistics are docs/results/regenerate.py's, from runs.csv.

    python docs/results/bipedal-stall/bipedal_stalls.py RUNS_DIR SWEEP_ID per-run.csv
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

import csv

from app.compare import groups_from_runs
from app.store import RunStore
from app.sweeps.records import SweepRecords
from ddpg.checkpoint import load_policy
from ddpg.config import stored_config
from ddpg.envs import EpisodeProgress, make_env

STALL_DISTANCE = 5.0
LAST_EPISODES = 50
FINAL_EPISODES = 10
POLICY_EPISODES = 10
COURSE_END = 80.0  # past this the walker has (nearly) finished the course


def training_metrics(rows, limit: int) -> dict[str, float]:
    last = rows[-LAST_EPISODES:]
    stalls = [r["length"] >= limit and abs(r["distance"]) < STALL_DISTANCE for r in last]
    falls = [r["length"] < limit and r["distance"] < COURSE_END for r in last]
    return {"final_return": float(np.mean([r["return"] for r in rows[-FINAL_EPISODES:]])),
            "final_distance": float(np.mean([r["distance"] for r in rows[-FINAL_EPISODES:]])),
            "stall_share": float(np.mean(stalls)), "fall_share": float(np.mean(falls))}


def policy_metrics(checkpoint: Path) -> dict[str, float]:
    """POLICY_EPISODES noise-free episodes of the checkpoint's policy."""
    actor, config = load_policy(checkpoint)
    env = make_env(config.env.id, 0)
    limit = env.spec.max_episode_steps
    low, high = env.action_space.low.astype(np.float64), env.action_space.high.astype(np.float64)
    returns, distances, stalls = [], [], []
    for seed in range(POLICY_EPISODES):
        obs, info = env.reset(seed=seed)
        progress, total, length, done = EpisodeProgress(), 0.0, 0, False
        progress.begin(info)
        while not done:
            with torch.no_grad():
                action = actor(torch.as_tensor(obs, dtype=torch.float32)[None])[0].numpy()
            obs, reward, terminated, truncated, info = env.step(low + (action + 1.0) * 0.5 * (high - low))
            progress.step(info)
            total, length, done = total + float(reward), length + 1, terminated or truncated
        returns.append(total)
        distances.append(progress.distance)
        stalls.append(length >= limit and abs(progress.distance) < STALL_DISTANCE)
    env.close()
    return {"policy_return": float(np.mean(returns)), "policy_distance": float(np.mean(distances)),
            "policy_stall_share": float(np.mean(stalls))}


def main(runs_dir: str, sweep_id: str, out: str) -> None:
    """The seeds every configuration has finished are paired; the other trials are left out."""
    with RunStore(runs_dir) as store:
        finished = [t for t in SweepRecords(store).trials(sweep_id) if t.status == "finished"]
        groups = groups_from_runs(store, [t.run_id for t in finished])
        seed_of = {t.run_id: t.seed for t in finished}
        seeds = sorted(set.intersection(*({seed_of[r] for r in ids} for ids in groups.values())))
        per_run: dict[str, dict[int, dict[str, float]]] = {}
        for name, ids in groups.items():
            per_run[name] = {}
            for run_id in (r for r in ids if seed_of[r] in seeds):
                config = stored_config(store.get_run(run_id).config_json)
                limit = make_env(config.env.id, 0).spec.max_episode_steps
                metrics = training_metrics(store.episodes(run_id), limit)
                metrics.update(policy_metrics(store.run_dir(run_id) / "latest.pt"))
                per_run[name][seed_of[run_id]] = metrics
                print(f"{name:40} seed {seed_of[run_id]} {run_id}  " + "  ".join(f"{k} {v:.2f}" for k, v in metrics.items()))
    with open(out, "w", newline="") as f:
        writer = csv.writer(f)
        columns = list(next(iter(next(iter(per_run.values())).values())))
        writer.writerow(["configuration", "seed", *columns])
        for name, by_seed in per_run.items():
            for seed in seeds:
                writer.writerow([name, seed, *(repr(by_seed[seed][c]) for c in columns)])


if __name__ == "__main__":
    main(*sys.argv[1:4])
