"""K independent DDPG agents trained in one process: one env, buffer, strategy, noise and
random streams each, and one batched update for all of them (``ddpg.algorithm.fused``, ``fused_td3``).

Each member is a ``Trainer`` whose agent is a view into the shared ``FusedDDPG``, so a
member behaves, checkpoints and resumes like a single run; with K = 1 it *is* one.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import torch

from ddpg.algorithm.fused import MemberAgent
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Event
from ddpg.run.population_rules import check_population
from ddpg.run.trainer import Trainer, run_loop


class Population:
    """K trainers stepped together by ``run_loop``, with one batched update: their ``Learner``."""

    def __init__(self, configs: list[RunConfig], checkpoint_dirs: list[Path | None] | None = None):
        check_population(configs)
        dirs = checkpoint_dirs or [None] * len(configs)
        # Each Trainer seeds torch with its member's seed before building its networks, so
        # member k starts from the weights its own single run would start from.
        self.members = [Trainer(c, d) for c, d in zip(configs, dirs)]
        parts = [m.agent.fused for m in self.members]
        self.fused = type(parts[0]).concat(parts)  # FusedDDPG or FusedTD3: one algorithm (check_population)
        for k, member in enumerate(self.members):
            member.agent = MemberAgent(self.fused, k)

    def run(self, should_stop: Callable[[], bool] | None = None) -> Iterator[tuple[int, Event]]:
        """Yields (member index, event) pairs; every member ends with its own Finished."""
        return run_loop(self.members, self, should_stop)

    def policy(self) -> np.ndarray:
        return self.fused.act(np.stack([m.obs for m in self.members]))

    def learn(self) -> None:
        batches = [m.buffer.sample(m.batch_size) for m in self.members]
        stack = lambda name: torch.stack([getattr(b, name) for b in batches])  # noqa: E731
        weights = None
        if any(b.weights is not None for b in batches):
            weights = torch.stack([b.weights if b.weights is not None else torch.ones_like(b.reward)
                                   for b in batches])
        stats = self.fused.update(stack("obs"), stack("action"), stack("reward"), stack("next_obs"),
                                  stack("terminated"), weights)
        for k, (m, batch) in enumerate(zip(self.members, batches)):
            m.record_update(batch, stats.member(k))


def train_population(
    configs: list[RunConfig],
    *,
    should_stop: Callable[[], bool] | None = None,
    checkpoint_dirs: list[Path | None] | None = None,
) -> Iterator[tuple[int, Event]]:
    return Population(configs, checkpoint_dirs).run(should_stop)
