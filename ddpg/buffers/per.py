"""Proportional prioritized replay (Schaul et al. 2015, section 3.3 and Algorithm 1).

Each stored slot i has a priority p_i and is drawn with

    P(i) = p_i^alpha / sum_j p_j^alpha          (sum over the stored slots)

i.i.d. with replacement (not the paper's stratified segments: i.i.d. keeps the draws
independent, which the statistical tests rely on), by the SumTree of ``PrioritySampler``
(ddpg.buffers.priority). ``update_priorities(slots, td_errors)`` sets p_i = |delta_i| + eps.
A new transition, and one that overwrites an evicted slot, gets the largest priority seen so
far (1 until a larger one is set), so it is replayed soon at least once.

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

from ddpg.buffers.level_tree import LevelTree
from ddpg.buffers.priority import PrioritySampler
from ddpg.buffers.state_checks import check, check_keys, integer, same_params

_INF = float("inf")


class MinTree(LevelTree):
    """Minimum over leaves that it reads through ``leaves(slots)`` instead of storing
    them (+inf past ``capacity``); internal nodes only, float32, which holds a minimum of float32
    leaves exactly."""

    combine = np.minimum
    climb = "climb_min"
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


class PerSampler(PrioritySampler):
    kind = "per"

    def __init__(self, capacity: int, alpha: float, beta0: float, beta_steps: int, eps: float) -> None:
        super().__init__(capacity, alpha)
        self._beta0, self._beta_steps, self._eps = float(beta0), beta_steps, float(eps)
        # The min tree reads the sum tree's leaves too and keeps its internal nodes alone,
        # which holds the sampler to 16 bytes a slot.
        self._min = MinTree(capacity, leaves=self._stored_leaf, leaf=self._stored_leaf_scalar)  # +inf if never written
        self._trees = (self._tree, self._min)
        self._adds = 0  # transitions added since creation: beta's clock

    def _stored_leaf(self, slots: np.ndarray) -> np.ndarray:
        return np.where(slots < self._count, self._leaf[slots], np.float32(_INF))

    def _stored_leaf_scalar(self, slot: int) -> float:
        return float(self._leaf[slot]) if slot < self._count else _INF

    @property
    def beta(self) -> float:
        """The importance-sampling exponent the next batch gets."""
        return self._beta0 + (1.0 - self._beta0) * min(1.0, self._adds / self._beta_steps)

    def priorities_of(self, td_errors: np.ndarray) -> np.ndarray:
        """p_i = |td_error_i| + eps."""
        return np.abs(td_errors) + self._eps

    def on_write(self, slot: int, reward: float, evicted: float | None) -> None:
        self._adds += 1
        super().on_write(slot, reward, evicted)

    def sample_weights(self, slots: np.ndarray) -> np.ndarray:
        """float32 importance weights (p_i^alpha / min_j p_j^alpha)^-beta of ``slots``."""
        ratio = self._tree.get(slots) / self._min.min()
        return np.power(ratio, -self.beta).astype(np.float32)

    def state_dict(self) -> dict:
        """The leaves p_i^alpha of the stored slots (both trees are rebuilt from them, node for
        node), the largest priority and beta's clock."""
        return {
            "alpha": self._alpha,
            "beta0": self._beta0,
            "beta_steps": self._beta_steps,
            "eps": self._eps,
            **self.leaves_state(),
            "adds": self._adds,
        }

    def load_state_dict(self, state: dict, storage) -> None:
        stored = storage.size
        where = "buffer state['sampler']"
        check_keys(state, self.state_dict().keys(), where)
        same_params(state, {"alpha": self._alpha, "beta0": self._beta0, "beta_steps": self._beta_steps,
                            "eps": self._eps}, where)
        leaves, max_priority = self.checked_leaves(state, stored, where)
        adds = integer(state, "adds", where, stored, 2**62)
        check(adds == stored or stored == self._capacity, where,
              f"{adds} transitions added but only {stored} stored in a buffer that is not full")
        self.take_leaves(leaves, max_priority)
        self._adds = adds
