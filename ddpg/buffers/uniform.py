"""Uniform sampling: the paper's baseline."""

from __future__ import annotations

import numpy as np

from ddpg.buffers.state_checks import check_keys, integer


class UniformSampler:
    """i.i.d. uniform over the stored transitions, sampleable as soon as they are added."""

    kind = "uniform"
    threshold = None

    def __init__(self, capacity: int) -> None:
        self._capacity = capacity
        self._count = 0

    def on_write(self, slot: int, reward: float, evicted: float | None) -> None:
        if evicted is None:
            self._count += 1

    def on_episode_end(self) -> None:
        pass

    def sample_indices(self, n: int, rng: np.random.Generator) -> np.ndarray:
        # The ring fills slots 0.. in order, so the stored ones are exactly [0, count).
        return rng.integers(0, self._count, size=n, dtype=np.int64)

    def size(self) -> int:
        return self._count

    def fill(self) -> dict[str, int]:
        return {"all": self._count}

    def state_dict(self) -> dict:
        return {"count": self._count}

    def load_state_dict(self, state: dict, storage) -> None:
        stored = storage.size
        where = "buffer state['sampler']"
        check_keys(state, ("count",), where)
        self._count = integer(state, "count", where, stored, stored)
