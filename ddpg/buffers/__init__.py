"""Replay buffers with pluggable sampling strategies (uniform, softmax, stratified, per)."""

from ddpg.buffers.base import Batch, ReplayBuffer, Sampler
from ddpg.buffers.factory import make_buffer

__all__ = ["Batch", "ReplayBuffer", "Sampler", "make_buffer"]
