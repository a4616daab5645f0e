"""Roll out a checkpointed policy without exploration noise and yield the env's frames."""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ddpg.checkpoints.files import load_policy
from ddpg.envs.gl_platform import choose_platform
from ddpg.envs.make import make_env, uses_mujoco

# Envs draw with pygame; without these it looks for a display and prints to stderr, which
# would scribble over a terminal dashboard.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")


def renderer_for(env_id: str) -> str | None:
    """How frames of the env are drawn here: the OpenGL platform a MuJoCo env renders with
    ('EGL', 'OSMesa'; chosen now, ``ddpg.envs.gl_platform``), or None for an env that draws
    without OpenGL (pygame's, Box2D's and the classic ones). Raises NoRenderer."""
    return choose_platform() if uses_mujoco(env_id) else None


@dataclass(frozen=True)
class Frame:
    rgb: np.ndarray  # (H, W, 3) uint8
    episode: int
    step: int
    episode_return: float


def policy_frames(checkpoint: Path, *, episodes: int = 1, seed: int = 0,
                  max_steps: int | None = None) -> Iterator[Frame]:
    """Frames of ``episodes`` noise-free episodes of the checkpoint's policy (the paper's
    evaluation protocol), the first before any action. Raises CheckpointError, and
    NoRenderer for a MuJoCo env where no OpenGL platform starts."""
    actor, config = load_policy(checkpoint)
    env = make_env(config.env.id, seed, render_mode="rgb_array")
    low, high = env.action_space.low.astype(np.float64), env.action_space.high.astype(np.float64)
    try:
        for episode in range(1, episodes + 1):
            obs, _ = env.reset(seed=seed + episode - 1)
            total, step, done = 0.0, 0, False
            yield Frame(env.render(), episode, step, total)
            while not done and (max_steps is None or step < max_steps):
                with torch.no_grad():
                    action = actor(torch.as_tensor(obs, dtype=torch.float32)[None])[0].numpy()
                obs, reward, terminated, truncated, _ = env.step(low + (action + 1.0) * 0.5 * (high - low))
                total += float(reward)
                step += 1
                done = terminated or truncated
                yield Frame(env.render(), episode, step, total)
    finally:
        env.close()
