"""Proportional prioritized replay (Schaul et al. 2015)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ddpg.strategies.base import StrategyModel, param

DEFAULT_BETA_STEPS = 100_000  # the annealing horizon when neither beta_steps nor the budget gives one


class PerStrategy(StrategyModel):
    """Proportional prioritized replay (Schaul et al. 2015): P(i) = p_i^alpha / sum_j p_j^alpha
    with p_i = |TD error_i| + eps, new transitions at the largest priority seen so far, and
    importance weights (N P(i))^-beta / max_j (N P(j))^-beta on the critic loss.

    beta anneals linearly with the transitions added (env steps): beta0 at the start, 1 after
    ``beta_steps``. ``beta_steps`` None means the run's budget: ``train.steps``, or with an
    ``episodes`` budget ``episodes`` times the env's time limit, or DEFAULT_BETA_STEPS when
    that is unknown (``RunConfig.step_budget``)."""

    kind: Literal["per"] = Field("per", description="sampling strategy")
    alpha: float = param(0.6, ge=0, le=1, help="priority exponent; 0 is uniform")
    beta0: float = param(0.4, ge=0, le=1, help="initial importance-sampling exponent")
    beta_steps: int | None = param(
        None, ge=1, le=1_000_000_000, help="env steps over which beta anneals to 1 (None: the run's budget)"
    )
    eps: float = param(1e-6, gt=0, le=1, help="added to |TD error|, so no priority is 0")

    # A float32 leaf per slot, and the internal nodes of a float64 sum tree and a float32 min
    # tree (about one node each per slot: ddpg.buffers.level_tree).
    bytes_per_slot = 4 + 8 + 4
    listing_order = 30

    def summary(self) -> str:
        return f"per alpha={self.alpha:g} beta0={self.beta0:g}"

    def make_sampler(self, storage, run_steps):
        from ddpg.buffers.per import PerSampler

        beta_steps = self.beta_steps or run_steps or DEFAULT_BETA_STEPS
        return PerSampler(storage.capacity, self.alpha, self.beta0, beta_steps, self.eps)


STRATEGY = PerStrategy
