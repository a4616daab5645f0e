"""make_buffer: a strategy (its validated model, or a dict to validate) to a ready ReplayBuffer.

It sits above ``ddpg.buffers`` and ``ddpg.strategies``: a strategy knows its sampler, the
buffers know no strategy."""

from __future__ import annotations

from typing import Any

from pydantic import TypeAdapter

from ddpg import strategies
from ddpg.buffers.base import ReplayBuffer
from ddpg.buffers.storage import RingStorage
from ddpg.strategies.base import StrategyModel


def make_buffer(
    strategy: dict[str, Any] | StrategyModel,
    capacity: int,
    obs_dim: int,
    act_dim: int,
    seed: int | None = None,
    *,
    run_steps: int | None = None,
) -> ReplayBuffer:
    """Raises pydantic.ValidationError for an invalid strategy, ValueError for bad sizes.

    A model (a RunConfig's ``buffer.strategy``) is used as it is, validated already; anything
    else is validated here, once. ``run_steps``: the run's length in env steps
    (``RunConfig.step_budget``); ``per`` anneals beta over it when its ``beta_steps`` is None
    (DEFAULT_BETA_STEPS when this is None too).
    """
    if not isinstance(strategy, StrategyModel):
        strategy = TypeAdapter(strategies.union()).validate_python(strategy)
    for name, value in (("capacity", capacity), ("obs_dim", obs_dim), ("act_dim", act_dim)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive int, got {value!r}")
    if run_steps is not None and (isinstance(run_steps, bool) or not isinstance(run_steps, int) or run_steps < 1):
        raise ValueError(f"run_steps must be a positive int or None, got {run_steps!r}")
    storage = RingStorage(capacity, obs_dim, act_dim)
    return ReplayBuffer(storage, strategy.make_sampler(storage, run_steps), seed)
