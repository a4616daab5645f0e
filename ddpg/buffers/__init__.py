"""Replay buffers: ring storage plus one sampler per strategy (declared in ddpg.strategies;
``ddpg.replay.make_buffer`` builds one from a strategy)."""

from ddpg.buffers.base import Batch, ReplayBuffer, Sampler

__all__ = ["Batch", "ReplayBuffer", "Sampler"]
