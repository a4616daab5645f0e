"""Stratified sampling: whole episodes go to a good or a bad part by their return.

An episode's transitions are written to the ring at once (so FIFO eviction covers the whole
capacity) but stay *staged*, neither sampleable nor counted, until ``end_episode()``. Then its
return G is compared with t = mean + x * std (ddof=0) of the previous ``window`` returns
(t = -inf with fewer than 2): G > t is good, otherwise bad; G then joins the history.

Each part is a dense pool of slots with swap-remove and a slot -> position map, so writes,
evictions and draws are O(1) per transition. A batch of B takes floor(ratio * B + 0.5) slots
i.i.d. uniformly from good and the rest from bad (all B from one part if the other is empty),
good ones first: the trainer does not care about row order.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import torch

from ddpg.buffers.state_checks import array, check, check_keys, integer, number, same_params

GOOD, BAD, STAGED, EMPTY = 0, 1, 2, -1


class StratifiedSampler:
    kind = "stratified"

    def __init__(self, capacity: int, x: float, ratio: float, window: int) -> None:
        self._capacity = capacity
        self._x = float(x)
        self._ratio = float(ratio)
        self._part = np.full(capacity, EMPTY, dtype=np.int8)  # GOOD, BAD, STAGED or EMPTY
        # int32 slots (capacities stay below 2**31) halve the bookkeeping next to the data.
        self._pools = (np.empty(capacity, np.int32), np.empty(capacity, np.int32))
        self._pool_sizes = [0, 0]
        self._position = np.zeros(capacity, np.int32)  # slot's index in its pool
        self._returns: deque[float] = deque(maxlen=window)
        self._episode_return = 0.0
        self._episode_length = 0
        self._last_slot = -1
        self.threshold: float | None = None  # t of the last finished episode

    def on_write(self, slot: int, reward: float, evicted: float | None) -> None:
        if evicted is not None:
            part = self._part[slot]
            if part == GOOD or part == BAD:
                self._remove(int(part), slot)
        self._part[slot] = STAGED
        self._episode_return += reward
        self._episode_length += 1
        self._last_slot = slot

    def _remove(self, part: int, slot: int) -> None:
        pool, position = self._pools[part], self._position
        last = self._pool_sizes[part] - 1
        i = position[slot]
        moved = pool[last]
        pool[i] = moved
        position[moved] = i
        self._pool_sizes[part] = last

    def on_episode_end(self) -> None:
        if self._episode_length == 0:
            return
        history = np.array(self._returns)
        t = -math.inf if history.size < 2 else float(history.mean() + self._x * history.std())
        part = GOOD if self._episode_return > t else BAD
        # Its surviving transitions are the last min(length, capacity) written slots; the
        # ring's own FIFO evicted the rest (their rewards are already in the return).
        survivors = min(self._episode_length, self._capacity)
        slots = (self._last_slot - survivors + 1 + np.arange(survivors)) % self._capacity
        start = self._pool_sizes[part]
        self._pools[part][start : start + survivors] = slots
        self._position[slots] = np.arange(start, start + survivors)
        self._part[slots] = part
        self._pool_sizes[part] = start + survivors

        self._returns.append(self._episode_return)
        self.threshold = t
        self._episode_return = 0.0
        self._episode_length = 0

    def sample_indices(self, n: int, rng: np.random.Generator) -> np.ndarray:
        n_good_stored, n_bad_stored = self._pool_sizes
        if n_bad_stored == 0:
            n_good = n
        elif n_good_stored == 0:
            n_good = 0
        else:
            n_good = math.floor(self._ratio * n + 0.5)
        good = self._pools[GOOD][rng.integers(0, max(n_good_stored, 1), size=n_good)]
        bad = self._pools[BAD][rng.integers(0, max(n_bad_stored, 1), size=n - n_good)]
        return np.concatenate((good, bad)).astype(np.int64)

    def size(self) -> int:
        return self._pool_sizes[GOOD] + self._pool_sizes[BAD]

    def fill(self) -> dict[str, int]:
        return {"good": self._pool_sizes[GOOD], "bad": self._pool_sizes[BAD]}

    def state_dict(self) -> dict:
        """Part labels of the written slots, both pools in order (draws index into them), the
        staged episode and the return history. Positions are rebuilt from the pools."""
        written = int(np.count_nonzero(self._part != EMPTY))  # slots fill from 0 up: [0, written)
        return {
            "x": self._x,
            "ratio": self._ratio,
            "window": self._returns.maxlen,
            "part": torch.from_numpy(self._part[:written]),
            "good": torch.from_numpy(self._pools[GOOD][: self._pool_sizes[GOOD]].astype(np.int64)),
            "bad": torch.from_numpy(self._pools[BAD][: self._pool_sizes[BAD]].astype(np.int64)),
            "returns": torch.tensor(list(self._returns), dtype=torch.float64),
            "episode_return": float(self._episode_return),
            "episode_length": self._episode_length,
            "last_slot": self._last_slot,
            "threshold": self.threshold,
        }

    def load_state_dict(self, state: dict, storage) -> None:
        stored = storage.size
        where = "buffer state['sampler']"
        check_keys(state, self.state_dict().keys(), where)
        window = self._returns.maxlen
        same_params(state, {"x": self._x, "ratio": self._ratio, "window": window}, where)
        part = np.full(self._capacity, EMPTY, dtype=np.int8)
        part[:stored] = array(state, "part", where, torch.int8, (stored,))
        check(bool(np.isin(part[:stored], (GOOD, BAD, STAGED)).all()), where, "bad part labels")
        pools = [array(state, name, where, torch.int64, (None,)) for name in ("good", "bad")]
        for label, pool in zip((GOOD, BAD), pools):  # each pool: its part's slots, once each
            check(np.array_equal(np.sort(pool), np.flatnonzero(part == label)), where,
                  f"the {('good', 'bad')[label]} pool does not match the part labels")
        returns = array(state, "returns", where, torch.float64, (None,))
        check(returns.size <= window and bool(np.isfinite(returns).all()), where,
              "returns: at most window finite values")
        episode_return = number(state, "episode_return", where)
        length = integer(state, "episode_length", where, 0, 2**62)
        last_slot = integer(state, "last_slot", where, -1, self._capacity - 1)
        survivors = min(length, self._capacity)
        staged = (last_slot - survivors + 1 + np.arange(survivors)) % self._capacity
        check(np.array_equal(np.sort(staged), np.flatnonzero(part == STAGED)), where,
              "the staged slots do not match episode_length and last_slot")
        threshold = None if state["threshold"] is None else number(state, "threshold", where, False)

        self._part = part
        self._pools = (np.empty(self._capacity, np.int32), np.empty(self._capacity, np.int32))
        self._position = np.zeros(self._capacity, np.int32)
        for label, pool in zip((GOOD, BAD), pools):
            self._pools[label][: pool.size] = pool
            self._position[pool] = np.arange(pool.size)
        self._pool_sizes = [pools[GOOD].size, pools[BAD].size]
        self._returns = deque(returns.tolist(), maxlen=window)
        self._episode_return, self._episode_length = episode_return, length
        self._last_slot = last_slot
        self.threshold = threshold
