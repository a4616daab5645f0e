"""make_buffer: a strategy (dict or pydantic model) to a ready ReplayBuffer."""

from __future__ import annotations

from typing import Any

from pydantic import TypeAdapter

from ddpg.buffers.base import ReplayBuffer
from ddpg.buffers.softmax import SoftmaxSampler
from ddpg.buffers.storage import RingStorage
from ddpg.buffers.stratified import StratifiedSampler
from ddpg.buffers.uniform import UniformSampler
from ddpg.config import SoftmaxStrategy, Strategy, StratifiedStrategy, UniformStrategy

_STRATEGY = TypeAdapter(Strategy)


def make_buffer(
    strategy: dict[str, Any] | UniformStrategy | SoftmaxStrategy | StratifiedStrategy,
    capacity: int,
    obs_dim: int,
    act_dim: int,
    seed: int | None = None,
) -> ReplayBuffer:
    """Raises pydantic.ValidationError for an invalid strategy, ValueError for bad sizes."""
    strategy = _STRATEGY.validate_python(strategy)
    for name, value in (("capacity", capacity), ("obs_dim", obs_dim), ("act_dim", act_dim)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive int, got {value!r}")
    if isinstance(strategy, SoftmaxStrategy):
        sampler = SoftmaxSampler(capacity, strategy.beta)
    elif isinstance(strategy, StratifiedStrategy):
        sampler = StratifiedSampler(capacity, strategy.x, strategy.ratio, strategy.window)
    else:
        sampler = UniformSampler(capacity)
    return ReplayBuffer(RingStorage(capacity, obs_dim, act_dim), sampler, seed)
