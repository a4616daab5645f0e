"""Which runs can train as one population (``ddpg.run.population``), decided without torch: a
sweep's driver packs its trials with it before any of them trains."""

from __future__ import annotations

from ddpg.configuration.models import READ_ONLY_BY, RunConfig

# What members stack or step together, so must share.
_SHARED = {
    "env.id": lambda c: c.env.id,
    "agent.algorithm": lambda c: c.agent.algorithm,
    "agent.policy_delay": lambda c: c.agent.policy_delay if READ_ONLY_BY["policy_delay"] == c.agent.algorithm else None,
    "agent.hidden": lambda c: tuple(c.agent.hidden),
    "agent.critic_action_layer": lambda c: c.agent.critic_action_layer,
    "agent.batch_size": lambda c: c.agent.batch_size,
    "agent.target_networks": lambda c: c.agent.target_networks,
    "agent.matmul": lambda c: c.agent.matmul,
    "agent.device": lambda c: c.agent.device,
    "train.warmup_steps": lambda c: c.train.warmup_steps,
    "train.steps": lambda c: c.train.steps,
}


def population_key(config: RunConfig) -> tuple | None:
    """Runs with equal keys can train as one population; None: this one cannot join any."""
    train = config.train
    if train.steps is None or train.stop_at_return is not None or config.agent.resolved_implementation != "fused":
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
    if any(c.train.stop_at_return is not None for c in configs):
        raise ValueError("a population trains every member to its budget; train.stop_at_return stops runs alone")
