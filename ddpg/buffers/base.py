"""The replay buffer: ring storage plus a sampler that decides which slots a batch takes."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from ddpg.buffers.storage import RingStorage


@dataclass(frozen=True, slots=True)
class Batch:
    """float32 tensors with first dimension B; ``reward`` and ``terminated`` (0./1.) are (B,)."""

    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    indices: np.ndarray  # int64 storage slots the rows came from

    def __len__(self) -> int:
        return len(self.indices)


class Sampler(Protocol):
    """Which stored slots can be sampled, and how. Hooks run after the storage write."""

    @property
    def threshold(self) -> float | None: ...

    def on_write(self, slot: int, reward: float, overwrote: bool) -> None: ...

    def on_episode_end(self) -> None: ...

    def sample_indices(self, n: int, rng: np.random.Generator) -> np.ndarray: ...

    def size(self) -> int: ...

    def fill(self) -> dict[str, int]: ...


class ReplayBuffer:
    """Stores every added transition in one FIFO ring; the sampler picks the batch slots.

    Batches are drawn i.i.d. (with replacement) with a numpy Generator seeded by ``seed``.
    """

    def __init__(self, storage: RingStorage, sampler: Sampler, seed: int | None = None) -> None:
        self._storage = storage
        self._sampler = sampler
        self._rng = np.random.default_rng(seed)

    @property
    def storage(self):
        """The ring of stored transitions (read it, do not write it)."""
        return self._storage

    @property
    def capacity(self) -> int:
        return self._storage.capacity

    @property
    def threshold(self) -> float | None:
        return self._sampler.threshold

    def add(self, obs, action, reward: float, next_obs, terminated: bool) -> None:
        reward = float(reward)
        if not math.isfinite(reward):
            raise ValueError(f"reward must be finite, got {reward}")
        slot, overwrote = self._storage.write(obs, action, reward, next_obs, terminated)
        self._sampler.on_write(slot, reward, overwrote)

    def end_episode(self) -> None:
        self._sampler.on_episode_end()

    def sample(self, batch_size: int) -> Batch:
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if self._sampler.size() == 0:
            raise ValueError(
                "cannot sample: the replay buffer holds no sampleable transitions yet "
                "(stratified buffers make an episode sampleable only after end_episode())"
            )
        slots = self._sampler.sample_indices(batch_size, self._rng)
        obs, action, reward, next_obs, terminated = self._storage.gather(slots)
        return Batch(
            torch.from_numpy(obs),
            torch.from_numpy(action),
            torch.from_numpy(reward),
            torch.from_numpy(next_obs),
            torch.from_numpy(terminated),
            slots,
        )

    def __len__(self) -> int:
        return self._sampler.size()

    def fill(self) -> dict[str, int]:
        return self._sampler.fill()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({type(self._sampler).__name__}, {len(self)}/{self.capacity})"
