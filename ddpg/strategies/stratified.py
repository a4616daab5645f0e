"""Stratified sampling of good and bad episodes (the report's eq. 6)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ddpg.strategies.base import StrategyModel


class StratifiedStrategy(StrategyModel):
    """Episodes go to a good or a bad part by their return against mean + x*std (eq. 6)."""

    kind: Literal["stratified"] = Field("stratified", description="sampling strategy")
    x: float = Field(0.5, ge=-10, le=10, description="threshold offset in rolling std units")
    ratio: float = Field(0.7, ge=0, le=1, description="share of each batch taken from the good part")
    window: int = Field(50, ge=2, le=100_000, description="episodes in the rolling threshold")

    # An int8 part label, and int32 slots in two pools and a position map.
    bytes_per_slot = 1 + 3 * 4
    form_fields = {"x": "x", "ratio": "ratio"}

    def make_sampler(self, storage, run_steps):
        from ddpg.buffers.stratified import StratifiedSampler

        return StratifiedSampler(storage.capacity, self.x, self.ratio, self.window)


STRATEGY = StratifiedStrategy
