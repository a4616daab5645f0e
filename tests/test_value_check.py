"""The Q-versus-observed check at evaluation: only states whose observed discounted return a
time limit does not cut short, so a critic that knows the value matches what is observed."""

import math

import gymnasium as gym
import numpy as np
import pytest

from ddpg.config import RunConfig
from ddpg.trainer import Trainer

REWARD, LIMIT = -2.0, 100


class ConstantRewardEnv(gym.Env):
    """The same reward every step; terminates after ``horizon`` steps if one is given."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, horizon=None):
        self.horizon, self.t = horizon, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.t += 1
        return np.array([self.t], np.float32), REWARD, self.t == self.horizon, False, {}


gym.register("TestConstantTruncated-v0", entry_point=ConstantRewardEnv, max_episode_steps=LIMIT)
gym.register("TestConstantTerminated-v0", entry_point=ConstantRewardEnv, kwargs={"horizon": LIMIT})


def evaluate(env_id: str, gamma: float, monkeypatch):
    """An evaluation of 2 episodes by a critic fixed to the infinite-horizon value."""
    config = RunConfig.model_validate({"env": {"id": env_id}, "agent": {"gamma": gamma, "hidden": [8]},
                                       "train": {"eval_episodes": 2, "steps": 1}})
    trainer = Trainer(config)
    monkeypatch.setattr(trainer.agent, "q_values",
                        lambda obs: np.full(len(obs), REWARD / (1 - gamma), np.float32))
    return trainer.evaluate()


def test_truncated_episodes_compare_only_states_with_a_negligible_cut_off_tail(monkeypatch):
    gamma = 0.9
    ev = evaluate("TestConstantTruncated-v0", gamma, monkeypatch)
    kept = [t for t in range(LIMIT) if gamma ** (LIMIT - t) <= 0.01]
    assert 0 < len(kept) < LIMIT
    assert ev.value_states == 2 * len(kept)
    assert ev.q_estimate == pytest.approx(REWARD / (1 - gamma))
    assert ev.discounted_return == pytest.approx(ev.q_estimate, rel=0.01)
    to_go = [REWARD * (1 - gamma ** (LIMIT - t)) / (1 - gamma) for t in kept]
    assert ev.discounted_return == pytest.approx(np.mean(to_go))


def test_a_terminated_episode_counts_every_state(monkeypatch):
    gamma = 0.9
    ev = evaluate("TestConstantTerminated-v0", gamma, monkeypatch)
    assert ev.value_states == 2 * LIMIT
    to_go = [REWARD * (1 - gamma ** (LIMIT - t)) / (1 - gamma) for t in range(LIMIT)]
    assert ev.discounted_return == pytest.approx(np.mean(to_go))


def test_with_no_state_to_compare_the_observed_value_is_nan(monkeypatch):
    gamma = 0.99  # 0.99^100 > 1%: every state of a 100-step episode misses too much
    ev = evaluate("TestConstantTruncated-v0", gamma, monkeypatch)
    assert ev.value_states == 0 and math.isnan(ev.discounted_return)
    assert ev.q_estimate == pytest.approx(REWARD / (1 - gamma))
    assert ev.to_dict()["discounted_return"] is None and ev.to_dict()["value_states"] == 0
