"""Loss-adjusted prioritized replay (Fujimoto, Meger & Precup 2020)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ddpg.strategies.base import StrategyModel, param


class LapStrategy(StrategyModel):
    """Loss-adjusted prioritized replay (Fujimoto, Meger & Precup 2020): P(i) = p_i^alpha /
    sum_j p_j^alpha with p_i = max(|TD error_i|, 1), new transitions at the largest priority
    seen so far, no importance weights, and the critic trained with the Huber loss (kappa = 1)
    instead of the squared error. The TD error is the one the agent reports per sample (TD3's:
    the larger in magnitude of its two critics')."""

    kind: Literal["lap"] = Field("lap", description="sampling strategy")
    alpha: float = param(0.4, ge=0, le=1, help="exponent of the priority max(|TD error|, 1); 0 is uniform",
                         form="α")

    # A float32 leaf per slot and the internal nodes of a float64 sum tree (about one node per
    # slot: ddpg.buffers.level_tree).
    bytes_per_slot = 4 + 8
    critic_loss = "huber"
    listing_order = 40

    def short_summary(self) -> str:
        return f"{self.kind} α={self.alpha:g}"

    def make_sampler(self, storage, run_steps):
        from ddpg.buffers.lap import LapSampler

        return LapSampler(storage.capacity, self.alpha)


STRATEGY = LapStrategy
