"""Softmax sampling by reward deviation (the report's eqs. 4-5)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ddpg.strategies.base import StrategyModel, param


class SoftmaxStrategy(StrategyModel):
    """p_i = softmax(|r_i - mean(r)| / beta) over every stored transition (eqs. 4-5)."""

    kind: Literal["softmax"] = Field("softmax", description="sampling strategy")
    beta: float = param(1.0, gt=0, help="temperature; larger is closer to uniform", form="β")

    # The rewards are the storage's own column; the sampler adds a float64 sum tree of
    # internal nodes only: about one node per slot (ddpg.buffers.level_tree).
    bytes_per_slot = 8
    listing_order = 10

    def short_summary(self) -> str:
        return f"{self.kind} β={self.beta:g}"

    def make_sampler(self, storage, run_steps):
        from ddpg.buffers.softmax import SoftmaxSampler

        return SoftmaxSampler(storage, self.beta)


STRATEGY = SoftmaxStrategy
