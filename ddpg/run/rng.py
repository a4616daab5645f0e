"""Capture and restore every random stream a run uses, as JSON-able values.

numpy Generators hold 128-bit integers, which JSON keeps exactly; torch's state is a
uint8 tensor, stored beside the tensors of a checkpoint.
"""

from __future__ import annotations

import random
from typing import Any

import gymnasium as gym
import numpy as np
import torch


def generator_state(rng: np.random.Generator) -> dict[str, Any]:
    return rng.bit_generator.state


def set_generator_state(rng: np.random.Generator, state: dict[str, Any]) -> None:
    if not isinstance(state, dict) or state.get("bit_generator") != type(rng.bit_generator).__name__:
        raise ValueError("random state of another generator kind")
    rng.bit_generator.state = state


def env_streams(env: gym.Env) -> dict[str, np.random.Generator]:
    """The env's own generator (initial states, terrain) and its action space's (warm-up)."""
    return {"env": env.unwrapped.np_random, "action_space": env.action_space.np_random}


def capture(streams: dict[str, np.random.Generator]) -> dict[str, Any]:
    python_version, python_state, gauss = random.getstate()
    return {
        "numpy": {name: generator_state(rng) for name, rng in streams.items()},
        "python": [python_version, list(python_state), gauss],
    }


def restore(streams: dict[str, np.random.Generator], state: dict[str, Any]) -> None:
    saved = state["numpy"]
    missing = set(streams) - set(saved)
    if missing:
        raise ValueError(f"checkpoint lacks random streams {sorted(missing)}")
    for name, rng in streams.items():
        set_generator_state(rng, saved[name])
    version, python_state, gauss = state["python"]
    random.setstate((version, tuple(python_state), gauss))


def torch_state() -> torch.Tensor:
    return torch.get_rng_state()


def set_torch_state(state: torch.Tensor) -> None:
    if not isinstance(state, torch.Tensor) or state.dtype != torch.uint8:
        raise ValueError("torch random state must be a uint8 tensor")
    torch.set_rng_state(state)
