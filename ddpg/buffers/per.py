"""Proportional prioritized replay (Schaul et al. 2015, section 3.3 and Algorithm 1).

Each stored slot i has a priority p_i and is drawn with

    P(i) = p_i^alpha / sum_j p_j^alpha          (sum over the stored slots)

i.i.d. with replacement (not the paper's stratified segments: i.i.d. keeps the draws
independent, which the statistical tests rely on), by a prefix-sum descent of a SumTree whose
leaves are p_i^alpha (float32): O(log capacity) per draw. ``update_priorities(slots, td_errors)`` sets
p_i = |delta_i| + eps. A new transition, and one that overwrites an evicted slot, gets the
largest priority seen so far (1 until a larger one is set), so it is replayed soon at least once.

Importance weights, for the critic loss:

    w_i = (N P(i))^-beta / max_j (N P(j))^-beta = (p_i^alpha / min_j p_j^alpha)^-beta

with N the stored count and j over the stored slots (not only the batch): a min tree over the
same leaves keeps min_j p_j^alpha in O(log capacity) per update. So w is in (0, 1], 1 for
the least likely stored slot, and a batch's weights do not depend on what else it drew.

beta anneals linearly with the transitions added (one per env step in the trainer):
beta = beta0 + (1 - beta0) * min(1, adds / beta_steps), evaluated when the batch is drawn.
"""

from __future__ import annotations

import numpy as np
import torch

from ddpg.buffers.level_tree import LevelTree
from ddpg.buffers.state_checks import array, check, check_keys, integer, number, same_params
from ddpg.buffers.sumtree import SumTree

_INF = float("inf")


class MinTree(LevelTree):
    """Minimum over leaves that it reads through ``leaves(slots)`` instead of storing
    them (+inf past ``capacity``); internal nodes only, float32, which holds a minimum of float32
    leaves exactly."""

    combine = np.minimum
    combine_scalar = min
    identity = _INF
    dtype = np.float32

    def __init__(self, capacity: int, leaves, top_nodes: int | None = None, leaf=None) -> None:
        super().__init__(capacity, leaves=leaves, top_nodes=top_nodes, leaf=leaf)
        self._min = _INF

    def min(self) -> float:
        if self._top_dirty:
            self._min = float(self.top_values().min())
            self._top_dirty = False
        return self._min


class PerSampler:
    kind = "per"
    threshold = None

    def __init__(self, capacity: int, alpha: float, beta0: float, beta_steps: int, eps: float) -> None:
        self._capacity = capacity
        self._alpha, self._beta0, self._beta_steps, self._eps = float(alpha), float(beta0), beta_steps, float(eps)
        # p_i^alpha per slot, rounded to float32 (0 for slots never written): the only copy
        # of the leaves. Both trees read it and keep their internal nodes alone, which holds
        # the sampler to 16 bytes a slot.
        self._leaf = np.zeros(capacity, dtype=np.float32)
        # Both trees also read one leaf as a Python float, for the one slot each add() writes.
        self._tree = SumTree(capacity, leaves=lambda slots: self._leaf[slots].astype(np.float64),
                             leaf=lambda slot: float(self._leaf[slot]))
        self._min = MinTree(capacity, leaves=self._stored_leaf, leaf=self._stored_leaf_scalar)  # +inf if never written
        self._count = 0
        self._adds = 0  # transitions added since creation: beta's clock
        self._set_max_priority(1.0)

    def _set_max_priority(self, p: float) -> None:
        self._max_priority = p
        self._max_leaf = float(self._leaf_weights(np.array([p]))[0])

    def _leaf_weights(self, priorities: np.ndarray) -> np.ndarray:
        # One code path for every leaf, so a reloaded state reproduces them bit for bit.
        return np.power(priorities, self._alpha).astype(np.float32)

    def _stored_leaf(self, slots: np.ndarray) -> np.ndarray:
        return np.where(slots < self._count, self._leaf[slots], np.float32(_INF))

    def _stored_leaf_scalar(self, slot: int) -> float:
        return float(self._leaf[slot]) if slot < self._count else _INF

    @property
    def alpha(self) -> float:
        return self._alpha

    @property
    def beta(self) -> float:
        """The importance-sampling exponent the next batch gets."""
        return self._beta0 + (1.0 - self._beta0) * min(1.0, self._adds / self._beta_steps)

    @property
    def max_priority(self) -> float:
        return self._max_priority

    def priorities(self) -> np.ndarray:
        """p_i^alpha of the stored slots [0, size) (a copy)."""
        return self._leaf[: self._count].astype(np.float64)

    def on_write(self, slot: int, reward: float, evicted: float | None) -> None:
        if evicted is None:
            self._count += 1
        self._adds += 1
        self._leaf[slot] = self._max_leaf
        self._tree.refresh([slot])
        self._min.refresh([slot])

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

    def sample_weights(self, slots: np.ndarray) -> np.ndarray:
        """float32 importance weights (p_i^alpha / min_j p_j^alpha)^-beta of ``slots``."""
        ratio = self._tree.get(slots) / self._min.min()
        return np.power(ratio, -self.beta).astype(np.float32)

    def update_priorities(self, slots, td_errors) -> None:
        """p_i = |td_error_i| + eps for each slot (the last one wins for a repeated slot)."""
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
        priorities = np.abs(td) + self._eps
        self._leaf[slots] = self._leaf_weights(priorities)  # a repeated slot: the last one wins
        self._tree.refresh(slots)
        self._min.refresh(slots)
        top = float(priorities.max())
        if top > self._max_priority:
            self._set_max_priority(top)

    def size(self) -> int:
        return self._count

    def fill(self) -> dict[str, int]:
        return {"all": self._count}

    def state_dict(self) -> dict:
        """The leaves p_i^alpha of the stored slots (both trees are rebuilt from them, node for
        node), the largest priority and beta's clock."""
        return {
            "alpha": self._alpha,
            "beta0": self._beta0,
            "beta_steps": self._beta_steps,
            "eps": self._eps,
            "leaves": torch.from_numpy(self.priorities()),
            "max_priority": self._max_priority,
            "adds": self._adds,
        }

    def load_state_dict(self, state: dict, storage) -> None:
        stored = storage.size
        where = "buffer state['sampler']"
        check_keys(state, self.state_dict().keys(), where)
        same_params(state, {"alpha": self._alpha, "beta0": self._beta0, "beta_steps": self._beta_steps,
                            "eps": self._eps}, where)
        leaves = array(state, "leaves", where, torch.float64, (stored,))
        max_priority = number(state, "max_priority", where)
        check(max_priority >= 1.0, where, f"max_priority {max_priority} is below its start (1)")
        adds = integer(state, "adds", where, stored, 2**62)
        check(adds == stored or stored == self._capacity, where,
              f"{adds} transitions added but only {stored} stored in a buffer that is not full")
        max_leaf = float(self._leaf_weights(np.array([max_priority]))[0])
        # Leaves are float32 values (saved as float64 with nothing lost); the tolerance lets a
        # state whose leaves were float64 load, rounded.
        check(bool(np.isfinite(leaves).all() and (leaves > 0).all())
              and (stored == 0 or leaves.max() <= max_leaf * (1 + 1e-6)), where,
              "leaves must be finite, > 0 and at most max_priority^alpha")
        leaves = np.minimum(leaves, max_leaf).astype(np.float32)
        check(bool((leaves > 0).all()), where, "leaves must be > 0 in float32 (at least 1.2e-38)")
        self._leaf[:stored] = leaves
        self._leaf[stored:] = 0.0
        self._count, self._adds = stored, adds
        self._tree.refresh_all()
        self._min.refresh_all()
        self._set_max_priority(max_priority)
