"""What the prioritized samplers (PER, LAP) share: a priority p_i per stored slot, drawn with

    P(i) = p_i^alpha / sum_j p_j^alpha          (sum over the stored slots)

i.i.d. with replacement by a prefix-sum descent of a SumTree whose leaves are p_i^alpha
(float32, O(log capacity) per draw). A new transition, and one that overwrites an evicted slot,
gets the largest priority seen so far (1 until a larger one is set), so it is replayed soon at
least once. A subclass says how a TD error becomes a priority (``priorities_of``) and keeps
its own state around the leaves' (``leaves_state``, ``checked_leaves``, ``take_leaves``).
"""

from __future__ import annotations

import numpy as np
import torch

from ddpg.buffers.state_checks import array, check, number
from ddpg.buffers.sumtree import SumTree


class PrioritySampler:
    kind: str
    threshold = None

    def __init__(self, capacity: int, alpha: float) -> None:
        self._capacity = capacity
        self._alpha = float(alpha)
        # p_i^alpha per slot, rounded to float32 (0 for slots never written): the only copy
        # of the leaves. The trees read it and keep their internal nodes alone.
        self._leaf = np.zeros(capacity, dtype=np.float32)
        # The trees also read one leaf as a Python float, for the one slot each add() writes.
        self._tree = SumTree(capacity, leaves=lambda slots: self._leaf[slots].astype(np.float64),
                             leaf=lambda slot: float(self._leaf[slot]))
        self._trees: tuple = (self._tree,)  # every tree over the leaves; a subclass adds its own
        self._count = 0
        self._set_max_priority(1.0)

    def priorities_of(self, td_errors: np.ndarray) -> np.ndarray:
        """The priorities p_i (float64, > 0) of finite TD errors."""
        raise NotImplementedError

    def _set_max_priority(self, p: float) -> None:
        self._max_priority = p
        self._max_leaf = float(self._leaf_weights(np.array([p]))[0])

    def _leaf_weights(self, priorities: np.ndarray) -> np.ndarray:
        # One code path for every leaf, so a reloaded state reproduces them bit for bit.
        return np.power(priorities, self._alpha).astype(np.float32)

    def _refresh(self, slots) -> None:
        for tree in self._trees:
            tree.refresh(slots)

    @property
    def alpha(self) -> float:
        return self._alpha

    @property
    def max_priority(self) -> float:
        return self._max_priority

    def priorities(self) -> np.ndarray:
        """p_i^alpha of the stored slots [0, size) (a copy)."""
        return self._leaf[: self._count].astype(np.float64)

    def on_write(self, slot: int, reward: float, evicted: float | None) -> None:
        if evicted is None:
            self._count += 1
        self._leaf[slot] = self._max_leaf
        self._refresh([slot])

    def on_episode_end(self) -> None:
        pass

    def sample_indices(self, n: int, rng: np.random.Generator) -> np.ndarray:
        total = self._tree.total()
        slots = self._tree.find(rng.random(n) * total)
        # Rounding can end a descent on an empty leaf (past the stored slots); draw those again.
        empty = np.flatnonzero(self._tree.get(slots) <= 0.0)
        while empty.size:
            slots[empty] = self._tree.find(rng.random(empty.size) * total)
            empty = empty[self._tree.get(slots[empty]) <= 0.0]
        return slots

    def update_priorities(self, slots, td_errors) -> None:
        """p_i = ``priorities_of(td_error_i)`` for each slot (the last one wins for a repeated
        slot). Raises ValueError, changing nothing, for bad input."""
        slots = np.asarray(slots)
        if slots.dtype.kind not in "iu":
            raise ValueError(f"indices must be integers, got dtype {slots.dtype}")
        slots = slots.astype(np.int64).reshape(-1)
        td = np.asarray(td_errors, dtype=np.float64).reshape(-1)
        if td.shape != slots.shape:
            raise ValueError(f"{slots.size} indices but {td.size} TD errors")
        if slots.size == 0:
            return
        if slots.min() < 0 or slots.max() >= self._count:
            raise ValueError(f"indices must be stored slots in [0, {self._count})")
        if not np.isfinite(td).all():
            raise ValueError("TD errors must be finite")
        priorities = self.priorities_of(td)
        self._leaf[slots] = self._leaf_weights(priorities)  # a repeated slot: the last one wins
        self._refresh(slots)
        top = float(priorities.max())
        if top > self._max_priority:
            self._set_max_priority(top)

    def size(self) -> int:
        return self._count

    def fill(self) -> dict[str, int]:
        return {"all": self._count}

    # -- state ------------------------------------------------------------------------------
    def leaves_state(self) -> dict:
        """The leaves p_i^alpha of the stored slots (the trees are rebuilt from them, node for
        node) and the largest priority."""
        return {"leaves": torch.from_numpy(self.priorities()), "max_priority": self._max_priority}

    def checked_leaves(self, state: dict, stored: int, where: str) -> tuple[np.ndarray, float]:
        """A state's float32 leaves and max priority, checked (ValueError) but not taken."""
        leaves = array(state, "leaves", where, torch.float64, (stored,))
        max_priority = number(state, "max_priority", where)
        check(max_priority >= 1.0, where, f"max_priority {max_priority} is below its start (1)")
        max_leaf = float(self._leaf_weights(np.array([max_priority]))[0])
        # Leaves are float32 values (saved as float64 with nothing lost); the tolerance lets a
        # state whose leaves were float64 load, rounded.
        check(bool(np.isfinite(leaves).all() and (leaves > 0).all())
              and (stored == 0 or leaves.max() <= max_leaf * (1 + 1e-6)), where,
              "leaves must be finite, > 0 and at most max_priority^alpha")
        leaves = np.minimum(leaves, max_leaf).astype(np.float32)
        check(bool((leaves > 0).all()), where, "leaves must be > 0 in float32 (at least 1.2e-38)")
        return leaves, max_priority

    def take_leaves(self, leaves: np.ndarray, max_priority: float) -> None:
        """Take ``checked_leaves``'s result as the stored slots' leaves."""
        stored = leaves.size
        self._leaf[:stored] = leaves
        self._leaf[stored:] = 0.0
        self._count = stored
        for tree in self._trees:
            tree.refresh_all()
        self._set_max_priority(max_priority)
