"""Replay buffers: ring storage plus one sampler per strategy (declared in ddpg.strategies;
``ddpg.strategies.make_buffer.make_buffer`` builds one from a strategy)."""

from ddpg.buffers.base import Batch, ReplayBuffer, Sampler

__all__ = ["Batch", "ReplayBuffer", "Sampler"]
