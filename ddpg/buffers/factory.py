"""make_buffer: a strategy (dict or pydantic model) to a ready ReplayBuffer."""

from __future__ import annotations

from typing import Any

from pydantic import TypeAdapter

from ddpg.buffers.base import ReplayBuffer
from ddpg.buffers.per import PerSampler
from ddpg.buffers.softmax import SoftmaxSampler
from ddpg.buffers.storage import RingStorage
from ddpg.buffers.stratified import StratifiedSampler
from ddpg.buffers.uniform import UniformSampler
from ddpg.config import (
    DEFAULT_BETA_STEPS,
    PerStrategy,
    SoftmaxStrategy,
    Strategy,
    StratifiedStrategy,
    UniformStrategy,
)

_STRATEGY = TypeAdapter(Strategy)


def make_buffer(
    strategy: dict[str, Any] | UniformStrategy | SoftmaxStrategy | StratifiedStrategy | PerStrategy,
    capacity: int,
    obs_dim: int,
    act_dim: int,
    seed: int | None = None,
    *,
    run_steps: int | None = None,
) -> ReplayBuffer:
    """Raises pydantic.ValidationError for an invalid strategy, ValueError for bad sizes.

    ``run_steps``: the run's length in env steps (``RunConfig.step_budget``); ``per`` anneals
    beta over it when its ``beta_steps`` is None (DEFAULT_BETA_STEPS when this is None too).
    """
    strategy = _STRATEGY.validate_python(strategy)
    for name, value in (("capacity", capacity), ("obs_dim", obs_dim), ("act_dim", act_dim)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive int, got {value!r}")
    storage = RingStorage(capacity, obs_dim, act_dim)
    if isinstance(strategy, SoftmaxStrategy):
        sampler = SoftmaxSampler(storage, strategy.beta)
    elif isinstance(strategy, StratifiedStrategy):
        sampler = StratifiedSampler(capacity, strategy.x, strategy.ratio, strategy.window)
    elif isinstance(strategy, PerStrategy):
        if run_steps is not None and (isinstance(run_steps, bool) or not isinstance(run_steps, int)
                                      or run_steps < 1):
            raise ValueError(f"run_steps must be a positive int or None, got {run_steps!r}")
        beta_steps = strategy.beta_steps or run_steps or DEFAULT_BETA_STEPS
        sampler = PerSampler(capacity, strategy.alpha, strategy.beta0, beta_steps, strategy.eps)
    else:
        sampler = UniformSampler(capacity)
    return ReplayBuffer(storage, sampler, seed)
