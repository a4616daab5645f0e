"""Checks made before allocating: does the replay buffer fit in this machine's memory?"""

from __future__ import annotations

import os

import numpy as np

from ddpg.configuration.models import RunConfig
from ddpg.envs.make import create_env


class InsufficientMemory(ValueError):
    pass


def env_dims(env_id: str) -> tuple[int, int]:
    env = create_env(env_id)
    try:
        return int(np.prod(env.observation_space.shape)), int(np.prod(env.action_space.shape))
    finally:
        env.close()


def buffer_bytes(config: RunConfig) -> int:
    obs_dim, act_dim = env_dims(config.env.id)
    per_slot = 4 * (2 * obs_dim + act_dim + 2) + config.buffer.strategy.bytes_per_slot
    return config.buffer.size * per_slot


def available_bytes() -> int | None:
    """MemAvailable from /proc/meminfo (Linux); None where it cannot be read."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError):
        return None


# The networks, the interpreter and the OS need room too.
HEADROOM = 0.8


def check_buffer_fits(config: RunConfig) -> None:
    """Raise InsufficientMemory when a full buffer would not fit in the memory free now."""
    need, have = buffer_bytes(config), available_bytes()
    if have is not None and need > HEADROOM * have:
        raise InsufficientMemory(
            f"buffer.size: {config.buffer.size:,} transitions of {config.env.id} need "
            f"{need / 2**30:,.1f} GiB when full; {have / 2**30:,.1f} GiB of memory is available"
            f" (at most {HEADROOM:.0%} of it may go to the buffer)"
        )
