"""Loss-adjusted prioritized replay, LAP (Fujimoto, Meger & Precup 2020, "An Equivalence
between Loss Functions and Non-Uniform Sampling in Experience Replay", NeurIPS).

Each stored slot i has the priority p_i = max(|delta_i|, 1) and is drawn with

    P(i) = p_i^alpha / sum_j p_j^alpha          (sum over the stored slots)

i.i.d. with replacement, by the SumTree of ``PrioritySampler`` (ddpg.buffers.priority), with
new and overwriting transitions at the largest priority seen so far (1 at the start).
delta_i is the TD error the agent reports for the slot through ``update_priorities`` (TD3's
agent reports, per sample, the larger in magnitude of its two critics' errors).

The clip at 1 and the critic's Huber loss (kappa = 1, ``LapStrategy.critic_loss``) go
together: below 1 the slots are drawn alike and the loss is quadratic, above it the loss is
linear and the draws grow as |delta|^alpha, so the expected gradient is uniform sampling's on
a loss that is the squared error for small errors and grows as |delta|^(1+alpha) for large
ones. Nothing is left to correct: LAP has no importance weights (this sampler has no
``sample_weights``, so a batch's ``weights`` are None).
"""

from __future__ import annotations

import numpy as np

from ddpg.buffers.priority import PrioritySampler
from ddpg.buffers.state_checks import check, check_keys, same_params


class LapSampler(PrioritySampler):
    kind = "lap"

    def priorities_of(self, td_errors: np.ndarray) -> np.ndarray:
        """p_i = max(|td_error_i|, 1)."""
        return np.maximum(np.abs(td_errors), 1.0)

    def state_dict(self) -> dict:
        """The leaves p_i^alpha of the stored slots (the tree is rebuilt from them, node for
        node) and the largest priority."""
        return {"alpha": self._alpha, **self.leaves_state()}

    def load_state_dict(self, state: dict, storage) -> None:
        where = "buffer state['sampler']"
        check_keys(state, self.state_dict().keys(), where)
        same_params(state, {"alpha": self._alpha}, where)
        leaves, max_priority = self.checked_leaves(state, storage.size, where)
        # p >= 1 and alpha >= 0: no leaf LAP writes is below 1.
        check(bool((leaves >= 1.0).all()), where, "leaves must be at least 1 (priorities are clipped at 1)")
        self.take_leaves(leaves, max_priority)
