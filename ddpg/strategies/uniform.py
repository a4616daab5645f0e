"""Uniform sampling, the paper's baseline."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ddpg.strategies.base import StrategyModel


class UniformStrategy(StrategyModel):
    """The paper's baseline: i.i.d. uniform over the stored transitions."""

    kind: Literal["uniform"] = Field("uniform", description="sampling strategy")
    listing_order = 0

    def make_sampler(self, storage, run_steps):
        from ddpg.buffers.uniform import UniformSampler

        return UniformSampler(storage.capacity)


STRATEGY = UniformStrategy
