"""A test-only strategy kept outside ddpg/strategies/, to show that a new strategy is one module.

In-process tests ``register(ToyStrategy)``; subprocesses (the CLI, the bench) import it through
the registry's plugin hook: this folder on PYTHONPATH and ``DDPG_TUI_STRATEGIES=toy_strategy``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from ddpg.buffers.state_checks import check_keys, integer
from ddpg.strategies.base import StrategyModel, param


class ToySampler:
    """Uniform over the newest ``share`` of the stored transitions."""

    kind = "toy"
    threshold = None

    def __init__(self, capacity: int, share: float) -> None:
        self._capacity, self._share = capacity, share
        self._count, self._last = 0, -1

    def on_write(self, slot: int, reward: float, evicted: float | None) -> None:
        self._count += evicted is None
        self._last = slot

    def on_episode_end(self) -> None:
        pass

    def sample_indices(self, n: int, rng: np.random.Generator) -> np.ndarray:
        newest = max(1, int(self._share * self._count))
        return (self._last - rng.integers(0, newest, size=n, dtype=np.int64)) % self._capacity

    def size(self) -> int:
        return self._count

    def fill(self) -> dict[str, int]:
        return {"all": self._count}

    def state_dict(self) -> dict:
        return {"count": self._count, "last": self._last}

    def load_state_dict(self, state: dict, storage) -> None:
        where = "buffer state['sampler']"
        check_keys(state, ("count", "last"), where)
        count = integer(state, "count", where, storage.size, storage.size)
        self._count, self._last = count, integer(state, "last", where, -1, self._capacity - 1)


class ToyStrategy(StrategyModel):
    """Replay only the newest transitions."""

    kind: Literal["toy"] = Field("toy", description="sampling strategy")
    share: float = param(0.5, gt=0, le=1, help="newest share of the buffer sampled", form="share")

    bytes_per_slot = 0

    def make_sampler(self, storage, run_steps):
        return ToySampler(storage.capacity, self.share)


STRATEGY = ToyStrategy
