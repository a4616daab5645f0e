"""Softmax sampling: p_i = exp(|r_i - mu| / beta) / sum_j exp(|r_j - mu| / beta), exactly.

``mu`` is the mean reward of the transitions stored now, so every weight changes with every
write; recomputing them per batch costs O(capacity). Instead we sample by rejection from

    g(r) = exp((r - mu)/beta) + exp((mu - r)/beta),
    exp(|r - mu|/beta) <= g(r) <= 2 exp(|r - mu|/beta),

a two-component mixture whose within-component weights do not depend on mu:

    A_i = exp((r_i - a)/beta),  B_i = exp((b - r_i)/beta),  anchors a >= max r >= min r >= b,

so A and B sit in (0, 1] in a two-channel sum tree, updated only for written slots. The mixture
weights are wA = exp((a - mu)/beta) * sum(A) and wB = exp((mu - b)/beta) * sum(B) (taken in log
space). A proposal i is accepted with probability exp(|r_i - mu|/beta) / g(r_i)
= 1 / (1 + exp(-2|r_i - mu|/beta)) >= 1/2, which makes the accepted slots i.i.d. from p.

The rewards are the storage's own float32 column (no copy), and the tree stores no leaves: it
computes A_i and B_i from the rewards when a descent reaches them, so the sampler adds only
the tree's internal nodes (2 x 8 bytes per slot) to the storage's memory. Tree nodes are
brought up to date lazily, for the slots written since the last sample.
The one approximation is float64 underflow: a leaf far below its channel's largest one
(under ~1e-260 of it, see _DRIFT) becomes 0. Such a slot's probability is smaller still,
far below anything float64 resolves.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ddpg.buffers.state_checks import array, check, check_keys, flag, integer, number, same_params
from ddpg.buffers.storage import RingStorage
from ddpg.buffers.sumtree import SumTree

_HIGH, _LOW = 0, 1  # tree channels: A (anchored above the rewards) and B (anchored below)

# On a rebuild the anchors sit MARGIN*beta beyond the extreme rewards, so the largest leaf
# is e^-MARGIN and a new reward must beat the old extreme by MARGIN*beta to force a rebuild.
_MARGIN = 32.0
# Once an extreme reward has been evicted the anchor can sit far beyond the stored rewards
# and every leaf shrinks toward underflow. Rebuild when log(sum of a channel) < -_DRIFT: up
# to then the largest leaf is >= e^-(DRIFT + ln capacity), so a leaf that underflows (< e^-745)
# is below e^-(745 - 128 - 19) ~ 1e-260 of the largest one.
_DRIFT = 128.0


class SoftmaxSampler:
    kind = "softmax"
    threshold = None

    def __init__(self, storage: RingStorage, beta: float) -> None:
        self._storage = storage
        self._capacity = capacity = storage.capacity
        self._beta = float(beta)
        self._tree = SumTree(capacity, channels=2, leaves=self._leaf_weights, leaf=self._leaf_weight)
        self._count = 0
        self._reward_sum = 0.0
        self._writes_since_resum = 0
        self._anchor_high = -math.inf  # a
        self._anchor_low = math.inf  # b
        self._dirty: list[int] = []  # slots written since the tree was last brought up to date
        self._dirty_limit = max(64, capacity // 8)  # past this a full rebuild is cheaper
        self._stale = True  # True: rebuild anchors and tree before the next sample
        self._accept_rate = 0.5  # running estimate, sizes each round of proposals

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
        if reward > self._anchor_high or reward < self._anchor_low:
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

    def _leaf_weights(self, slots: np.ndarray, channel) -> np.ndarray:
        """A_i (channel _HIGH) or B_i (_LOW) of ``slots``; ``channel`` may be an array. Slots
        not yet stored weigh 0."""
        rewards = self._storage.reward[slots].astype(np.float64)
        beta, high, low = self._beta, self._anchor_high, self._anchor_low
        if np.ndim(channel) == 0:
            weights = np.exp((rewards - high) / beta if channel == _HIGH else (low - rewards) / beta)
        else:
            weights = np.exp(np.where(channel == _HIGH, rewards - high, low - rewards) / beta)
        weights[slots >= self._count] = 0.0
        return weights

    def _leaf_weight(self, slot: int, channel: int) -> float:
        """``_leaf_weights`` of one slot, in Python floats: a refresh of the one slot a step
        writes without numpy's cost per call. math.exp and numpy's exp agreed bit for bit on
        10^6 random float64 arguments where this was written (x86-64, numpy 2.4); where a
        build's differ, a node and the leaves under it disagree in the last bit, which moves
        one draw's boundary by ~1e-16 of its weight."""
        if slot >= self._count:
            return 0.0
        reward = float(self._storage.reward[slot])
        if channel == _HIGH:
            return math.exp((reward - self._anchor_high) / self._beta)
        return math.exp((self._anchor_low - reward) / self._beta)

    def _rebuild(self) -> None:
        rewards = self._stored_rewards()
        margin = _MARGIN * self._beta
        self._anchor_high = float(rewards.max()) + margin
        self._anchor_low = float(rewards.min()) - margin
        self._tree.refresh_all(_HIGH)
        self._tree.refresh_all(_LOW)
        self._reward_sum = float(rewards.sum(dtype=np.float64))
        self._writes_since_resum = 0
        self._dirty.clear()
        self._stale = False

    def _bring_tree_up_to_date(self) -> None:
        if not self._stale and self._dirty:
            slots = np.array(self._dirty, dtype=np.int64)
            self._dirty.clear()
            self._tree.refresh(slots, _HIGH)
            self._tree.refresh(slots, _LOW)
            floor = math.exp(-_DRIFT)
            if self._tree.total(_HIGH) < floor or self._tree.total(_LOW) < floor:
                self._stale = True
        if self._stale:
            self._rebuild()

    def sample_indices(self, n: int, rng: np.random.Generator) -> np.ndarray:
        self._bring_tree_up_to_date()
        beta, mu = self._beta, self.mean_reward()
        totals = np.array([self._tree.total(_HIGH), self._tree.total(_LOW)])
        log_w_high = (self._anchor_high - mu) / beta + math.log(totals[_HIGH])
        log_w_low = (mu - self._anchor_low) / beta + math.log(totals[_LOW])
        p_low = _logistic(log_w_low - log_w_high)

        accepted: list[np.ndarray] = []
        need = n
        while need > 0:
            # Enough proposals that one round nearly always suffices: a round costs ~6 numpy
            # calls per tree level, an extra proposal only a little memory traffic.
            m = int((need + 3.0 * math.sqrt(need) + 4.0) / self._accept_rate) + 1
            if 0.0 < p_low < 1.0:
                channel = (rng.random(m) < p_low).astype(np.int64)
                prefix = rng.random(m) * totals.take(channel)
            else:  # one component holds all the mass (e.g. tiny beta): skip the coin flips
                channel = _LOW if p_low == 1.0 else _HIGH
                prefix = rng.random(m) * totals[channel]
            slots = self._tree.find(prefix, channel)
            excess = np.abs(self._storage.reward[slots].astype(np.float64) - mu) / beta  # |r - mu| / beta
            keep = rng.random(m) * (1.0 + np.exp(-2.0 * excess)) < 1.0
            keep &= self._tree.get(slots, channel) > 0.0  # rounding may land on a zero leaf
            got = slots[keep]
            self._accept_rate = min(1.0, max(0.5, 0.8 * self._accept_rate + 0.2 * got.size / m))
            accepted.append(got[:need])
            need -= accepted[-1].size
        return accepted[0] if len(accepted) == 1 else np.concatenate(accepted)

    def state_dict(self) -> dict:
        """Everything but the rewards (the storage saves them) and the tree. Its nodes are sums
        of the weights of the stored rewards under the current anchors, except for dirty
        slots, which the next sample refreshes anyway: so loading rebuilds the tree from the
        storage's rewards and the saved anchors, exactly."""
        return {
            "beta": self._beta,
            "reward_sum": float(self._reward_sum),
            "writes_since_resum": self._writes_since_resum,
            "anchor_high": self._anchor_high,
            "anchor_low": self._anchor_low,
            "dirty": torch.tensor(self._dirty, dtype=torch.int64),
            "stale": self._stale,
            "accept_rate": self._accept_rate,
        }

    def load_state_dict(self, state: dict, storage: RingStorage) -> None:
        where = "buffer state['sampler']"
        check_keys(state, self.state_dict().keys(), where)
        same_params(state, {"beta": self._beta}, where)
        beta = self._beta
        stored = storage.size
        rewards = storage.reward[:stored].astype(np.float64)
        reward_sum = number(state, "reward_sum", where)
        writes = integer(state, "writes_since_resum", where, 0, self._capacity - 1)
        high = number(state, "anchor_high", where, finite=False)
        low = number(state, "anchor_low", where, finite=False)
        dirty = array(state, "dirty", where, torch.int64, (None,))
        stale = flag(state, "stale", where)
        accept_rate = number(state, "accept_rate", where)
        check(0.5 <= accept_rate <= 1.0, where, f"accept_rate {accept_rate} outside [0.5, 1]")
        if stale:  # the tree is rebuilt before the next sample
            check(dirty.size == 0, where, "a stale sampler has no dirty slots")
        else:  # every stored reward lies within the anchors, as the tree's leaves assume
            check(stored > 0 and math.isfinite(high) and math.isfinite(low)
                  and low <= rewards.min() and rewards.max() <= high,
                  where, "anchors must be finite and enclose the stored rewards")
            check(dirty.size <= self._dirty_limit
                  and (dirty.size == 0 or (0 <= dirty.min() and dirty.max() < stored)),
                  where, "dirty slots out of range")
            check(np.exp((rewards - high) / beta).sum() > 0 and np.exp((low - rewards) / beta).sum() > 0,
                  where, "anchors too far from the rewards: the tree would hold no weight")
        self._storage, self._count = storage, stored
        self._reward_sum, self._writes_since_resum = reward_sum, writes
        self._anchor_high, self._anchor_low = high, low
        self._dirty, self._stale, self._accept_rate = dirty.tolist(), stale, accept_rate
        if not stale:
            self._tree.refresh_all(_HIGH)
            self._tree.refresh_all(_LOW)


def _logistic(z: float) -> float:
    """1 / (1 + e^-z) without overflow."""
    if z >= 0:
        return 1.0 / (1.0 + math.exp(-z))
    e = math.exp(z)
    return e / (1.0 + e)
