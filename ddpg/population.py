"""K independent DDPG agents trained in one process: one env, buffer, strategy, noise and
random streams each, and one batched update for all of them (``ddpg.fused``).

Each member is a ``Trainer`` whose agent is a view into the shared ``FusedDDPG``, so a
member behaves, checkpoints and resumes like a single run; with K = 1 it *is* one.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import torch

from ddpg.agent import UpdateStats
from ddpg.config import RunConfig
from ddpg.events import Event, Finished
from ddpg.fused import FusedAgent, FusedDDPG
from ddpg.trainer import Trainer


class MemberAgent(FusedAgent):
    """Member k of a population, with the single agent's interface (act, save, load)."""

    def __init__(self, population: FusedDDPG, k: int):
        self.config, self.population, self.k = population.configs[k], population, k
        self.fused = population.member(k)  # acts and evaluates; updates come from Population

    def update(self, batch):
        raise RuntimeError("population members are updated together by Population")

    def state_dict(self) -> dict:
        return self.population.member_state_dict(self.k)

    def load_state_dict(self, state: dict) -> None:
        self.population.load_member_state_dict(self.k, state)


# What members stack or step together, so must share.
_SHARED = {
    "env.id": lambda c: c.env.id,
    "agent.hidden": lambda c: tuple(c.agent.hidden),
    "agent.batch_size": lambda c: c.agent.batch_size,
    "agent.target_networks": lambda c: c.agent.target_networks,
    "agent.matmul": lambda c: c.agent.matmul,
    "agent.device": lambda c: c.agent.device,
    "train.warmup_steps": lambda c: c.train.warmup_steps,
    "train.steps": lambda c: c.train.steps,
}


def population_key(config: RunConfig) -> tuple | None:
    """Runs with equal keys can train as one population; None: this one cannot join any."""
    if config.train.steps is None or config.agent.resolved_implementation != "fused":
        return None
    return tuple(get(config) for get in _SHARED.values())


def check_population(configs: list[RunConfig]) -> None:
    first = configs[0]
    for name, get in _SHARED.items():
        if any(get(c) != get(first) for c in configs):
            raise ValueError(f"population members must share {name}")
    if first.train.steps is None:
        raise ValueError("a population needs a steps budget (train.steps), not episodes")
    if first.agent.resolved_implementation != "fused":
        raise ValueError("a population needs the fused update (no batch normalization)")


class Population:
    def __init__(self, configs: list[RunConfig], checkpoint_dirs: list[Path | None] | None = None):
        check_population(configs)
        dirs = checkpoint_dirs or [None] * len(configs)
        # Each Trainer seeds torch with its member's seed before building its networks, so
        # member k starts from the weights its own single run would start from.
        self.members = [Trainer(c, d) for c, d in zip(configs, dirs)]
        self.fused = FusedDDPG.concat([m.agent.fused for m in self.members])
        for k, member in enumerate(self.members):
            member.agent = MemberAgent(self.fused, k)

    def run(self, should_stop: Callable[[], bool] | None = None) -> Iterator[tuple[int, Event]]:
        """Yields (member index, event) pairs; every member ends with its own Finished."""
        stop = should_stop or (lambda: False)
        for k, member in enumerate(self.members):
            for event in member.run_started():
                yield k, event
        try:
            yield from self._loop(stop)
        except Exception as exc:  # one broken member fails them all: they share an update
            for k, member in enumerate(self.members):
                yield k, Finished("failed", member.step, member.episode, f"{type(exc).__name__}: {exc}")

    def _loop(self, stop: Callable[[], bool]) -> Iterator[tuple[int, Event]]:
        members = self.members
        for m in members:
            m.begin_episode()
        while not members[0]._done():
            policy = None if all(m.warming_up for m in members) else self.fused.act(np.stack([m.obs for m in members]))
            for k, m in enumerate(members):
                m.collect(m.explore_from(None if policy is None or m.warming_up else policy[k]))
            if all(m.wants_update() for m in members):
                self._update()
            # Stop only where every member is between episodes (always so for fixed-length
            # episodes such as Pendulum's), so each member's checkpoint is a clean boundary.
            stopping = all(m.episode_over for m in members) and stop()
            for k, m in enumerate(members):
                for event in m.after_step(lambda: stopping):
                    yield k, event
            if any(m.stopped for m in members):
                return
        for k, m in enumerate(members):
            for event in m.finish():
                yield k, event

    def _update(self) -> None:
        batches = [m.buffer.sample(m.config.agent.batch_size) for m in self.members]
        stack = lambda name: torch.stack([getattr(b, name) for b in batches])  # noqa: E731
        weights = None
        if any(b.weights is not None for b in batches):
            weights = torch.stack([b.weights if b.weights is not None else torch.ones_like(b.reward)
                                   for b in batches])
        stats = self.fused.update(stack("obs"), stack("action"), stack("reward"), stack("next_obs"),
                                  stack("terminated"), weights)
        for k, (m, batch) in enumerate(zip(self.members, batches)):
            m.record_update(batch, UpdateStats(stats.critic_loss[k], stats.actor_loss[k],
                                               stats.mean_q[k], stats.td_errors[k]))


def train_population(
    configs: list[RunConfig],
    *,
    should_stop: Callable[[], bool] | None = None,
    checkpoint_dirs: list[Path | None] | None = None,
) -> Iterator[tuple[int, Event]]:
    return Population(configs, checkpoint_dirs).run(should_stop)
