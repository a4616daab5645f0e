"""Roll out a checkpointed policy, or a run's best or final policy file, without exploration
noise and yield the env's frames."""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ddpg.checkpoints.files import checkpoint_actor
from ddpg.checkpoints.policy_files import policy_actor
from ddpg.envs.gl_platform import choose_platform
from ddpg.envs.make import make_env, uses_mujoco
from ddpg.run.policy_evaluation import episode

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
    actor, config = checkpoint_actor(checkpoint)
    return actor_frames(actor, config.env.id, episodes=episodes, seed=seed, max_steps=max_steps)


def policy_file_frames(path: Path, *, episodes: int = 1, seed: int = 0,
                       max_steps: int | None = None) -> Iterator[Frame]:
    """Frames of a run's ``best_policy.pt`` or ``final_policy.pt``, played as ``policy_frames``
    plays a checkpoint. Raises CheckpointError and NoRenderer as it does."""
    actor, info = policy_actor(path)
    return actor_frames(actor, info.env_id, episodes=episodes, seed=seed, max_steps=max_steps)


def actor_frames(actor: torch.nn.Module, env_id: str, *, episodes: int = 1, seed: int = 0,
                 max_steps: int | None = None) -> Iterator[Frame]:
    """Frames of ``actor``'s noise-free episodes on ``env_id``, episode i on env seed ``seed + i``."""
    env = make_env(env_id, seed, render_mode="rgb_array")
    try:
        for number in range(1, episodes + 1):
            total, step = 0.0, 0
            for reward in episode(actor, env, seed + number - 1):
                if reward is not None:
                    total, step = total + reward, step + 1
                yield Frame(env.render(), number, step, total)
                if max_steps is not None and step >= max_steps:
                    break
    finally:
        env.close()
