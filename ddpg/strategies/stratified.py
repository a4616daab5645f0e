"""Stratified sampling of good and bad episodes (the report's eq. 6)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ddpg.strategies.base import BufferLevel, BufferPart, StrategyModel, param


class StratifiedStrategy(StrategyModel):
    """Episodes go to a good or a bad part by their return against mean + x*std (eq. 6)."""

    kind: Literal["stratified"] = Field("stratified", description="sampling strategy")
    x: float = param(0.5, ge=-10, le=10, help="threshold offset in rolling std units", form="x")
    ratio: float = param(0.7, ge=0, le=1, help="share of each batch taken from the good part", form="ratio")
    window: int = param(50, ge=2, le=100_000, help="episodes in the rolling threshold")

    # An int8 part label, and int32 slots in two pools and a position map.
    bytes_per_slot = 1 + 3 * 4
    buffer_parts = (BufferPart("good", "good", "positive"), BufferPart("bad", "bad", "negative"))
    buffer_level = BufferLevel("threshold", "t")
    listing_order = 20

    def short_summary(self) -> str:
        return f"strat x={self.x:g} r={self.ratio:g}"

    def make_sampler(self, storage, run_steps):
        from ddpg.buffers.stratified import StratifiedSampler

        return StratifiedSampler(storage.capacity, self.x, self.ratio, self.window)


STRATEGY = StratifiedStrategy
