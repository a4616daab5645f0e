"""Replay buffers: ring storage plus one sampler per strategy (declared in ddpg.strategies)."""

from ddpg.buffers.base import Batch, ReplayBuffer, Sampler
from ddpg.buffers.factory import make_buffer

__all__ = ["Batch", "ReplayBuffer", "Sampler", "make_buffer"]
