"""Test-only envs for the CLI's subprocesses (the ``toy_envs`` fixture of tests/conftest.py
puts this folder on PYTHONPATH; a sweep's spawned trials inherit it):

- ``HugeObservation-v0``: 800 kB a transition, so the default 1M-transition buffer (800 GB)
  fits in no machine's memory;
- ``ExplodingPendulum-v0``: Pendulum whose simulator raises on its EXPLODE_AT-th step, so a
  run or a sweep's trial fails for real;
- ``GatedPendulum-v0``: Pendulum that holds at its GATE_AT-th step until the file named by
  ``$DDPG_TUI_TEST_GATE`` exists, so a test decides when a trial may go on;
- ``PenalizedPendulum-v0``: Pendulum whose every step costs PENALTY more, so each of its
  episodes returns less than any Pendulum episode can (at worst about -16.3 a step): a region
  of a search space that cannot win, whatever is learned.
"""

import os
import time

import gymnasium
import numpy as np
from gymnasium.envs.classic_control.pendulum import PendulumEnv

HUGE_OBSERVATION = 100_000
EXPLODE_AT = 300
GATE_AT = 250  # mid-way through the second 200-step episode
GATE_PATIENCE_S = 300  # an abandoned gate lets go at last: no trial waits forever
PENALTY = 100.0


class HugeObservationEnv(gymnasium.Env):
    observation_space = gymnasium.spaces.Box(-1.0, 1.0, (HUGE_OBSERVATION,), np.float32)
    action_space = gymnasium.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(HUGE_OBSERVATION, np.float32), {}

    def step(self, action):
        return np.zeros(HUGE_OBSERVATION, np.float32), 0.0, False, False, {}


class CountingPendulumEnv(PendulumEnv):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.steps_taken = 0

    def step(self, action):
        self.steps_taken += 1
        self.on_step(self.steps_taken)
        return super().step(action)

    def on_step(self, n: int) -> None:
        pass


class ExplodingPendulumEnv(CountingPendulumEnv):
    def on_step(self, n: int) -> None:
        if n >= EXPLODE_AT:
            raise RuntimeError(f"the simulator exploded at step {n}")


class GatedPendulumEnv(CountingPendulumEnv):
    def on_step(self, n: int) -> None:
        gate = os.environ.get("DDPG_TUI_TEST_GATE")
        deadline = time.monotonic() + GATE_PATIENCE_S
        while n == GATE_AT and gate and not os.path.exists(gate) and time.monotonic() < deadline:
            time.sleep(0.05)


class PenalizedPendulumEnv(PendulumEnv):
    def step(self, action):
        observation, reward, terminated, truncated, info = super().step(action)
        return observation, reward - PENALTY, terminated, truncated, info


gymnasium.register(id="HugeObservation-v0", entry_point=HugeObservationEnv, max_episode_steps=200)
gymnasium.register(id="ExplodingPendulum-v0", entry_point=ExplodingPendulumEnv, max_episode_steps=200)
gymnasium.register(id="GatedPendulum-v0", entry_point=GatedPendulumEnv, max_episode_steps=200)
gymnasium.register(id="PenalizedPendulum-v0", entry_point=PenalizedPendulumEnv, max_episode_steps=200)
