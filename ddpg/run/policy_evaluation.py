"""A policy evaluated on its own: noise-free episodes on explicit env seeds, no training code.

A run's final evaluation (``final_eval`` events) and ``ddpg-tui eval`` both act through the
policy file's actor (``ddpg.checkpoints.policy_files``), episode ``i`` on env seed
``first_seed + i``, so the same seeds give the same returns to the float.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import torch

from ddpg.algorithm.networks import Actor
from ddpg.checkpoints.policy_files import PolicyInfo
from ddpg.envs.make import make_env

# Final evaluations start their env seeds here above the run's seed: neither the training env
# (seeded with the run's seed) nor the periodic evaluations (its seed + 1_000_003) use them.
FINAL_EVAL_SEED_OFFSET = 2_000_003
CONFIDENCE = 0.95


def final_eval_seed(run_seed: int) -> int:
    return run_seed + FINAL_EVAL_SEED_OFFSET


@dataclass(frozen=True)
class PolicyScore:
    """Returns of ``len(returns)`` episodes from env seed ``first_seed`` on, and their summary:
    the mean, the sample standard deviation and the mean's Student t interval."""

    returns: tuple[float, ...]
    first_seed: int
    mean: float
    sd: float
    low: float
    high: float


def score(returns: list[float], first_seed: int) -> PolicyScore:
    from scipy import stats

    n, mean = len(returns), float(np.mean(returns))
    if n < 2:
        return PolicyScore(tuple(returns), first_seed, mean, math.nan, -math.inf, math.inf)
    sd = float(np.std(returns, ddof=1))
    half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1)) * sd / math.sqrt(n)
    return PolicyScore(tuple(returns), first_seed, mean, sd, mean - half, mean + half)


def episode(actor: Actor, env, seed: int) -> Iterator[float | None]:
    """One noise-free episode of ``actor`` from ``env.reset(seed=seed)``: None once reset, then
    each step's reward, after the step (the actor's [-1, 1] scaled onto the env's bounds)."""
    low, high = env.action_space.low.astype(np.float64), env.action_space.high.astype(np.float64)
    obs, _ = env.reset(seed=seed)
    yield None
    over = False
    while not over:
        with torch.no_grad():
            action = actor(torch.as_tensor(obs, dtype=torch.float32)[None])[0].numpy()
        obs, reward, terminated, truncated, _ = env.step(low + (action + 1.0) * 0.5 * (high - low))
        over = terminated or truncated
        yield float(reward)


def evaluate_policy(actor: Actor, info: PolicyInfo, episodes: int, first_seed: int) -> PolicyScore:
    """``episodes`` noise-free episodes of ``actor`` on ``info``'s env, episode ``i`` reset
    with env seed ``first_seed + i``."""
    env = make_env(info.env_id, first_seed)
    try:
        returns = [sum(r for r in episode(actor, env, first_seed + i) if r is not None) for i in range(episodes)]
    finally:
        env.close()
    return score(returns, first_seed)
