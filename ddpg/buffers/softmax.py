"""Softmax sampling: p_i = exp(|r_i - mu| / beta) / sum_j exp(|r_j - mu| / beta), exactly.

``mu`` is the mean reward of the transitions stored now, so every weight changes with every
write; recomputing them per batch costs O(capacity). Instead we sample by rejection from the
same softmax around a centre ``c`` fixed when the tree was last built (``mu`` then):

    L_i = exp((|r_i - c| - D) / beta),   D >= max |r_i - c|,

so the leaves L_i sit in (0, 1] in a sum tree, updated only for written slots. With
``delta = |mu - c|``, a proposal i drawn with probability L_i / sum(L) is accepted with

    a_i = exp((|r_i - mu| - |r_i - c| - delta) / beta),

which is at most 1 (triangle inequality) and at least exp(-2 delta / beta). The accepted slots
are i.i.d. with probability proportional to L_i a_i = exp((|r_i - mu| - D - delta) / beta),
that is to exp(|r_i - mu| / beta): p, exactly. The tree is rebuilt around the current mean
once ``delta`` exceeds _RECENTER * beta, so at least exp(-2 _RECENTER) of the proposals are
accepted; the mean moves by O(1 / size) a write, so in a large buffer that is rare.

The rewards are the storage's own float32 column (no copy), and the tree stores no leaves: it
computes L_i from the rewards when a descent reaches them, so the sampler adds only the tree's
internal nodes (8 bytes per slot) to the storage's memory. Tree nodes are brought up to date
lazily, for the slots written since the last sample.
The one approximation is float64 underflow: a leaf far below the largest one (under ~1e-260
of it, see _DRIFT) becomes 0. Such a slot's probability is smaller still (p_i / L_i varies by
at most exp(2 delta / beta) over the slots), far below anything float64 resolves.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ddpg.buffers.state_checks import array, check, check_keys, flag, integer, number, same_params
from ddpg.buffers.storage import RingStorage
from ddpg.buffers.sumtree import SumTree

# On a rebuild D sits MARGIN*beta beyond the reward farthest from the centre, so the largest
# leaf is e^-MARGIN and a new reward must beat that distance by MARGIN*beta to force a rebuild.
_MARGIN = 32.0
# Once an extreme reward has been evicted D can sit far beyond the stored rewards and every
# leaf shrinks toward underflow. Rebuild when log(sum of the leaves) < -_DRIFT: up to then the
# largest leaf is >= e^-(DRIFT + ln capacity), so a leaf that underflows (< e^-745) is below
# e^-(745 - 128 - 19) ~ 1e-260 of the largest one.
_DRIFT = 128.0
# Rebuild around the current mean once it is this many betas from the centre: every proposal
# is then accepted with probability at least e^-0.1 (0.905).
_RECENTER = 0.05


class SoftmaxSampler:
    kind = "softmax"
    threshold = None

    def __init__(self, storage: RingStorage, beta: float) -> None:
        self._storage = storage
        self._capacity = capacity = storage.capacity
        self._beta = float(beta)
        self._tree = SumTree(capacity, leaves=self._leaf_weights, leaf=self._leaf_weight)
        self._count = 0
        self._reward_sum = 0.0
        self._writes_since_resum = 0
        self._center = 0.0  # c
        self._reach = -math.inf  # D: no reward lies within it until the first rebuild
        self._dirty: list[int] = []  # slots written since the tree was last brought up to date
        self._dirty_limit = max(64, capacity // 8)  # past this a full rebuild is cheaper
        self._stale = True  # True: rebuild the tree before the next sample
        self._accept_rate = 1.0  # running estimate, sizes each round of proposals

    def on_write(self, slot: int, reward: float, evicted: float | None) -> None:
        reward = float(self._storage.reward[slot])  # as stored: float32
        if evicted is not None:
            self._reward_sum -= evicted
        else:
            self._count += 1
        self._reward_sum += reward
        self._writes_since_resum += 1
        if self._writes_since_resum >= self._capacity:
            # The running sum drifts by rounding; an exact sum every `capacity` writes is O(1)
            # amortized.
            self._reward_sum = float(self._stored_rewards().sum(dtype=np.float64))
            self._writes_since_resum = 0
        if self._stale:
            return
        if abs(reward - self._center) > self._reach:
            self._stale = True
            self._dirty.clear()
        else:
            self._dirty.append(slot)
            if len(self._dirty) > self._dirty_limit:
                self._stale = True
                self._dirty.clear()

    def on_episode_end(self) -> None:
        pass

    def size(self) -> int:
        return self._count

    def fill(self) -> dict[str, int]:
        return {"all": self._count}

    def mean_reward(self) -> float:
        return self._reward_sum / self._count if self._count else 0.0

    def _stored_rewards(self) -> np.ndarray:
        return self._storage.reward[: self._count]

    def _leaf_weights(self, slots: np.ndarray) -> np.ndarray:
        """L_i of ``slots``; slots not yet stored weigh 0."""
        rewards = self._storage.reward[slots].astype(np.float64)
        weights = np.exp((np.abs(rewards - self._center) - self._reach) / self._beta)
        weights[slots >= self._count] = 0.0
        return weights

    def _leaf_weight(self, slot: int) -> float:
        """``_leaf_weights`` of one slot, in Python floats: a refresh of the one slot a step
        writes without numpy's cost per call. math.exp and numpy's exp agreed bit for bit on
        10^6 random float64 arguments where this was written (x86-64, numpy 2.4); where a
        build's differ, a node and the leaves under it disagree in the last bit, which moves
        one draw's boundary by ~1e-16 of its weight."""
        if slot >= self._count:
            return 0.0
        reward = float(self._storage.reward[slot])
        return math.exp((abs(reward - self._center) - self._reach) / self._beta)

    def _rebuild(self) -> None:
        rewards = self._stored_rewards()
        self._reward_sum = float(rewards.sum(dtype=np.float64))
        self._writes_since_resum = 0
        self._center = center = self.mean_reward()
        self._reach = max(float(rewards.max()) - center, center - float(rewards.min())) + _MARGIN * self._beta
        self._tree.refresh_all()
        self._dirty.clear()
        self._stale = False

    def _bring_tree_up_to_date(self) -> None:
        if not self._stale and self._dirty:
            self._tree.refresh(self._dirty)
            self._dirty.clear()
            if self._tree.total() < math.exp(-_DRIFT):
                self._stale = True
        if not self._stale and abs(self.mean_reward() - self._center) > _RECENTER * self._beta:
            self._stale = True
        if self._stale:
            self._rebuild()

    def sample_indices(self, n: int, rng: np.random.Generator) -> np.ndarray:
        self._bring_tree_up_to_date()
        beta, mu, center = self._beta, self.mean_reward(), self._center
        delta, total = abs(mu - center), self._tree.total()
        accepted: list[np.ndarray] = []
        need = n
        while need > 0:
            # Enough proposals that one round nearly always suffices: a round costs ~5 numpy
            # calls per tree level, an extra proposal only a little memory traffic.
            m = int((need + 3.0 * math.sqrt(need) + 4.0) / self._accept_rate) + 1
            slots = self._tree.find(rng.random(m) * total)
            rewards = self._storage.reward[slots].astype(np.float64)
            from_centre = np.abs(rewards - center)
            # Rounding may land on a zero leaf: one not stored yet, or one that underflows.
            keep = np.exp((from_centre - self._reach) / beta) > 0.0
            keep &= slots < self._count
            if delta > 0.0:  # else the proposal is p itself
                keep &= rng.random(m) < np.exp((np.abs(rewards - mu) - from_centre - delta) / beta)
            got = slots[keep]
            self._accept_rate = min(1.0, max(0.5, 0.8 * self._accept_rate + 0.2 * got.size / m))
            accepted.append(got[:need])
            need -= accepted[-1].size
        return accepted[0] if len(accepted) == 1 else np.concatenate(accepted)

    def state_dict(self) -> dict:
        """Everything but the rewards (the storage saves them) and the tree. Its nodes are sums
        of the leaves of the stored rewards around the saved centre and reach, except for dirty
        slots, which the next sample refreshes anyway: so loading rebuilds the tree from the
        storage's rewards, exactly."""
        return {
            "beta": self._beta,
            "reward_sum": float(self._reward_sum),
            "writes_since_resum": self._writes_since_resum,
            "center": self._center,
            "reach": self._reach,
            "dirty": torch.tensor(self._dirty, dtype=torch.int64),
            "stale": self._stale,
            "accept_rate": self._accept_rate,
        }

    def load_state_dict(self, state: dict, storage: RingStorage) -> None:
        where = "buffer state['sampler']"
        if isinstance(state, dict) and _TWO_ANCHOR_KEYS <= set(state):
            state = _from_two_anchors(state)
        check_keys(state, self.state_dict().keys(), where)
        same_params(state, {"beta": self._beta}, where)
        stored = storage.size
        rewards = storage.reward[:stored].astype(np.float64)
        reward_sum = number(state, "reward_sum", where)
        writes = integer(state, "writes_since_resum", where, 0, self._capacity - 1)
        center = number(state, "center", where)
        reach = number(state, "reach", where, finite=False)
        dirty = array(state, "dirty", where, torch.int64, (None,))
        stale = flag(state, "stale", where)
        accept_rate = number(state, "accept_rate", where)
        check(0.5 <= accept_rate <= 1.0, where, f"accept_rate {accept_rate} outside [0.5, 1]")
        if stale:  # the tree is rebuilt before the next sample
            check(dirty.size == 0, where, "a stale sampler has no dirty slots")
        else:  # every stored reward lies within reach of the centre, as the tree's leaves assume
            distance = np.abs(rewards - center)
            check(stored > 0 and math.isfinite(reach) and distance.max() <= reach,
                  where, "reach must be finite and cover the stored rewards' distance from the centre")
            check(dirty.size <= self._dirty_limit
                  and (dirty.size == 0 or (0 <= dirty.min() and dirty.max() < stored)),
                  where, "dirty slots out of range")
            check(np.exp((distance - reach) / self._beta).sum() > 0,
                  where, "reach too far beyond the rewards: the tree would hold no weight")
        self._storage, self._count = storage, stored
        self._reward_sum, self._writes_since_resum = reward_sum, writes
        self._center, self._reach = center, reach
        self._dirty, self._stale, self._accept_rate = dirty.tolist(), stale, accept_rate
        if not stale:
            self._tree.refresh_all()


# The state of the sampler before its single centred tree (two anchored channels): loading it
# keeps the counts and rebuilds the tree, which draws from the same distribution.
_TWO_ANCHOR_KEYS = {"anchor_high", "anchor_low"}


def _from_two_anchors(state: dict) -> dict:
    state = {k: v for k, v in state.items() if k not in _TWO_ANCHOR_KEYS}
    state.update(center=0.0, reach=-math.inf, dirty=torch.zeros(0, dtype=torch.int64), stale=True)
    return state
