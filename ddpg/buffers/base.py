"""The replay buffer: ring storage plus a sampler that decides which slots a batch takes."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from ddpg.buffers.state_checks import check, check_keys
from ddpg.buffers.storage import RingStorage

_FORMAT = 1  # version of the state_dict() layout
_STATE_KEYS = ("format", "kind", "capacity", "obs_dim", "act_dim", "storage", "sampler", "rng")


@dataclass(frozen=True, slots=True)
class Batch:
    """float32 tensors with first dimension B; ``reward`` and ``terminated`` (0./1.) are (B,)."""

    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    indices: np.ndarray  # int64 storage slots the rows came from
    # (B,) float32 importance-sampling weights for the loss; None: unweighted (every strategy
    # but ``per``).
    weights: torch.Tensor | None = None

    def __len__(self) -> int:
        return len(self.indices)


class Sampler(Protocol):
    """Which stored slots can be sampled, and how. Hooks run after the storage write.

    Optional, for prioritized samplers (ReplayBuffer looks them up with getattr):
    ``sample_weights(slots) -> float32 ndarray`` and ``update_priorities(slots, td_errors)``.
    """

    kind: str  # the strategy's name, recorded in state dicts

    @property
    def threshold(self) -> float | None: ...

    def on_write(self, slot: int, reward: float, evicted: float | None) -> None:
        """After the storage wrote ``reward`` to ``slot``; ``evicted``: the reward it
        overwrote, None if the slot was empty."""

    def on_episode_end(self) -> None: ...

    def sample_indices(self, n: int, rng: np.random.Generator) -> np.ndarray: ...

    def size(self) -> int: ...

    def fill(self) -> dict[str, int]:
        """Transitions per buffer part, keyed by the parts its strategy declares
        (``StrategyModel.buffer_parts``; ``{"all": n}`` by default)."""

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict, storage: RingStorage) -> None:
        """Check ``state`` against the storage loaded with it, then take both (or raise
        ValueError and change nothing)."""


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
        slot, evicted = self._storage.write(obs, action, reward, next_obs, terminated)
        self._sampler.on_write(slot, reward, evicted)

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
        sample_weights = getattr(self._sampler, "sample_weights", None)
        return Batch(
            torch.from_numpy(obs),
            torch.from_numpy(action),
            torch.from_numpy(reward),
            torch.from_numpy(next_obs),
            torch.from_numpy(terminated),
            slots,
            None if sample_weights is None else torch.from_numpy(sample_weights(slots)),
        )

    @property
    def prioritized(self) -> bool:
        """True when batches carry importance weights and ``update_priorities`` matters."""
        return hasattr(self._sampler, "update_priorities")

    def update_priorities(self, indices: np.ndarray, td_errors) -> None:
        """Give the slots ``indices`` (a batch's ``indices``) the priorities |td_errors| + eps.
        ``td_errors``: B numbers (numpy array, list or tensor, any device, detached or not).
        A no-op for strategies without priorities. Raises ValueError, changing nothing, for
        a length mismatch, an index outside the stored slots or a non-finite TD error."""
        update = getattr(self._sampler, "update_priorities", None)
        if update is None:
            return
        if isinstance(td_errors, torch.Tensor):
            td_errors = td_errors.detach().to("cpu", torch.float64).numpy()
        if isinstance(indices, torch.Tensor):
            indices = indices.numpy(force=True)
        update(indices, td_errors)

    def __len__(self) -> int:
        return self._sampler.size()

    def fill(self) -> dict[str, int]:
        return self._sampler.fill()

    def state_dict(self) -> dict:
        """The complete state, for ``torch.save`` and ``torch.load(weights_only=True)``: tensors
        (only the filled slots), plain numbers, strings and dicts. A buffer that loads it then
        behaves exactly like this one. The tensors share this buffer's memory, so save them
        before the next ``add()``."""
        return {
            "format": _FORMAT,
            "kind": self._sampler.kind,
            "capacity": self.capacity,
            "obs_dim": self._storage.obs.shape[1],
            "act_dim": self._storage.action.shape[1],
            "storage": self._storage.state_dict(),
            "sampler": self._sampler.state_dict(),
            "rng": json.dumps(self._rng.bit_generator.state),  # json keeps 128-bit ints
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore a ``state_dict()`` of a buffer of the same strategy, parameters and sizes.
        Raises ValueError, leaving this buffer unchanged, if ``state`` does not fit."""
        where = "buffer state"
        check_keys(state, _STATE_KEYS, where)
        check(type(state["format"]) is int and state["format"] == _FORMAT, where,
              f"format {state['format']!r} is not the one this code reads ({_FORMAT})")
        saved, kind = state["kind"], self._sampler.kind
        check(isinstance(saved, str) and saved == kind, where,
              f"saved from a {saved!r} buffer, this one is {kind!r}")
        obs_dim, act_dim = self._storage.obs.shape[1], self._storage.action.shape[1]
        for name, mine in (("capacity", self.capacity), ("obs_dim", obs_dim), ("act_dim", act_dim)):
            saved = state[name]
            check(type(saved) is int and saved == mine, where,
                  f"saved with {name}={saved!r}, this buffer has {mine}")
        rng = np.random.default_rng()
        try:
            rng.bit_generator.state = json.loads(state["rng"])
        except (TypeError, ValueError, KeyError, OverflowError, RecursionError) as e:
            raise ValueError(f"{where}: rng is not a numpy PCG64 state ({e})") from None
        storage = RingStorage(self.capacity, obs_dim, act_dim)  # lazily zeroed
        storage.load_state_dict(state["storage"])
        self._sampler.load_state_dict(state["sampler"], storage)  # checks all, then sets
        self._storage, self._rng = storage, rng

    def __repr__(self) -> str:
        return f"{type(self).__name__}({type(self._sampler).__name__}, {len(self)}/{self.capacity})"
