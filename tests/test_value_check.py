"""The Q-versus-observed check at evaluation: only states whose observed discounted return a
time limit does not cut short, so a critic that knows the value matches what is observed."""

import math

import gymnasium as gym
import numpy as np
import pytest

from ddpg.configuration.models import RunConfig
from ddpg.run.trainer import Trainer, _tail_steps, _value_states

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


def evaluate(env_id: str, gamma: float, monkeypatch, value: float | None = None):
    """An evaluation of 2 episodes by a critic fixed to ``value`` (the infinite-horizon value)."""
    config = RunConfig.model_validate({"env": {"id": env_id}, "agent": {"gamma": gamma, "hidden": [8]},
                                       "train": {"eval_episodes": 2, "steps": 1}})
    trainer = Trainer(config)
    value = REWARD / (1 - gamma) if value is None else value
    monkeypatch.setattr(trainer.agent, "q_values", lambda obs: np.full(len(obs), value, np.float32))
    return trainer.evaluate()


@pytest.mark.parametrize("gamma", [0.9, 0.98, 0.99])
def test_past_a_time_limit_the_policy_steps_on_until_the_tail_is_negligible(gamma, monkeypatch):
    ev = evaluate("TestConstantTruncated-v0", gamma, monkeypatch)
    tail = _tail_steps(gamma)
    assert gamma ** tail <= 0.01 < gamma ** (tail - 1)
    assert ev.value_states == 2 * LIMIT  # every state: the tail observed leaves <= 1% unseen
    assert ev.returns == (REWARD * LIMIT,) * 2  # the steps past the limit are not the return
    assert ev.q_estimate == pytest.approx(REWARD / (1 - gamma))
    assert ev.discounted_return == pytest.approx(ev.q_estimate, rel=0.01)
    to_go = [REWARD * (1 - gamma ** (LIMIT + tail - t)) / (1 - gamma) for t in range(LIMIT)]
    assert ev.discounted_return == pytest.approx(np.mean(to_go))


def test_without_the_tail_the_observed_return_would_miss_a_quarter_on_pendulums_horizon():
    gamma, horizon = 0.98, 200  # Pendulum's
    cut_short = np.mean([(1 - gamma ** (horizon - t)) for t in range(horizon)])
    assert cut_short < 0.8  # what the check compared before: about 24% short of the value


def test_states_whose_unseen_tail_weighs_more_than_one_percent_do_not_count():
    gamma = 0.9
    kept = _value_states(LIMIT, LIMIT, gamma, ended=False)
    assert kept.tolist() == [gamma ** (LIMIT - t) <= 0.01 for t in range(LIMIT)]
    assert 0 < kept.sum() < LIMIT


def test_a_terminated_episode_counts_every_state(monkeypatch):
    gamma = 0.9
    ev = evaluate("TestConstantTerminated-v0", gamma, monkeypatch)
    assert ev.value_states == 2 * LIMIT
    to_go = [REWARD * (1 - gamma ** (LIMIT - t)) / (1 - gamma) for t in range(LIMIT)]
    assert ev.discounted_return == pytest.approx(np.mean(to_go))


def test_with_no_state_to_compare_the_observed_value_is_nan(monkeypatch):
    # gamma 1: no tail of at most MAX_TAIL_STEPS makes what is left weigh <= 1%
    ev = evaluate("TestConstantTruncated-v0", 1.0, monkeypatch, value=-500.0)
    assert ev.value_states == 0 and math.isnan(ev.discounted_return)
    assert ev.q_estimate == pytest.approx(-500.0)
    assert ev.to_dict()["discounted_return"] is None and ev.to_dict()["value_states"] == 0
