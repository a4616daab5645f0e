"""Evaluation runs the deterministic policy mu(s), without exploration noise, and the noise
is reset at the start of every training episode. Both are observed on a toy env whose reward
is a function of the action taken, so noise in an action shows in the return, and whose
observation is the step count, so mu(s) is known at every step."""

import gymnasium as gym
import numpy as np
import pytest

from ddpg.configuration.models import RunConfig
from ddpg.run.trainer import Trainer

HORIZON, AIM = 5, 0.5


class ActionRewardEnv(gym.Env):
    """reward = -(a - AIM)^2 for the action a it is given; obs (t, 1); terminates after HORIZON
    steps (a true end, so an evaluation steps nothing past it). It records the actions it got."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self):
        self.t, self.actions = 0, []

    def _obs(self):
        return np.array([self.t, 1.0], np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        a = float(np.asarray(action, np.float64)[0])
        self.actions.append(a)
        self.t += 1
        return self._obs(), -((a - AIM) ** 2), self.t >= HORIZON, False, {}


gym.register("TestActionReward-v0", entry_point=ActionRewardEnv)


def config(kind: str, sigma: float, batch_size: int = 16, **train) -> RunConfig:
    return RunConfig.model_validate({
        "env": {"id": "TestActionReward-v0"},
        "agent": {"hidden": [8], "batch_size": batch_size, "noise": {"kind": kind, "sigma": sigma, "theta": 0.15, "dt": 1.0}},
        "buffer": {"size": 1_000},
        "train": {"steps": 50, "warmup_steps": 0, "eval_every": 10_000, "eval_episodes": 3, "log_every": 10, **train},
    })


def noiseless_return(trainer: Trainer) -> float:
    """The return of mu(s) on the toy env, computed here: the observation at step t is (t, 1)."""
    actions = [trainer._to_env(trainer.agent.act(np.array([t, 1.0], np.float32)))[0] for t in range(HORIZON)]
    return float(sum(-((a - AIM) ** 2) for a in actions))


def noisy_return(trainer: Trainer) -> float:
    """The return the same policy gets with the trainer's exploration noise: what an
    evaluation that leaked noise would see (the env is sensitive to it)."""
    env = trainer.eval_env
    obs, _ = env.reset()
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(trainer._to_env(trainer.explore_from(trainer.agent.act(obs))))
        total, done = total + float(reward), terminated or truncated
    return total


@pytest.mark.parametrize("kind", ["gaussian", "ou"])
def test_evaluation_returns_do_not_depend_on_the_exploration_noise(kind):
    quiet, shaken = Trainer(config(kind, 0.5)), Trainer(config(kind, 0.5))
    # The same networks; the second's noise stream is elsewhere, and its OU state too.
    shaken.rng.normal(size=1_000)
    if kind == "ou":
        shaken.noise.load_state([0.7])
    streams = [t.rng.bit_generator.state for t in (quiet, shaken)]
    noise_states = [t.noise.state() for t in (quiet, shaken)]

    a, b = quiet.evaluate(), shaken.evaluate()
    expected = noiseless_return(quiet)
    assert a.returns == pytest.approx((expected,) * 3, abs=1e-6)  # mu(s) at every step, each episode
    assert b.returns == a.returns
    # Evaluating neither draws from the exploration stream nor moves the noise's state.
    assert [t.rng.bit_generator.state for t in (quiet, shaken)] == streams
    assert [t.noise.state() for t in (quiet, shaken)] == noise_states

    # Sanity: the env does see noise in the action; a noisy rollout returns something else.
    assert abs(noisy_return(quiet) - expected) > 0.05


def test_the_noise_is_reset_at_every_episodes_start():
    """Training with warm-up 0 and too few transitions for an update, every action is
    mu(s) + noise with mu fixed, so the noise added at each step is read off the actions the
    env got. It is the OU chain of the trainer's stream (seed 0) started from 0 at each
    episode's first step: x_1 = sigma sqrt(dt) eps, not the previous episode's last value
    carried on."""
    sigma, theta, dt = 0.05, 0.15, 1.0
    trainer = Trainer(config("ou", sigma, batch_size=64, steps=4 * HORIZON))
    mu = np.array([trainer.agent.act(np.array([t, 1.0], np.float32))[0] for t in range(HORIZON)])
    list(trainer.run())
    assert len(trainer.buffer) < trainer.batch_size  # no update ran: mu stayed fixed
    got = np.array(trainer.env.unwrapped.actions) - np.tile(mu, 4)
    assert np.abs(np.array(trainer.env.unwrapped.actions)).max() < 1.0  # nothing clipped

    eps = np.random.default_rng(0).normal(size=4 * HORIZON)  # the trainer's noise stream
    with_reset, carried_on, x, y = [], [], 0.0, 0.0
    for step, e in enumerate(eps):
        if step % HORIZON == 0:
            x = 0.0
        x = x - theta * x * dt + sigma * np.sqrt(dt) * e
        y = y - theta * y * dt + sigma * np.sqrt(dt) * e
        with_reset.append(x)
        carried_on.append(y)
    np.testing.assert_allclose(got, with_reset, atol=1e-6)
    # Sanity: without the resets the noise of the later episodes would be another (by up to
    # 0.15 here, where the noise's stationary sd is 0.095).
    assert np.abs(np.array(carried_on) - np.array(with_reset))[HORIZON:].max() > 0.05
