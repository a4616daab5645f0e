"""Building an agent, top-down: where it runs and how it multiplies (``device``), its networks
(``networks``), then its update (``agent``'s autograd reference, or ``fused``)."""

from __future__ import annotations

from ddpg.algorithm.agent import DDPGAgent
from ddpg.algorithm.device import placement
from ddpg.algorithm.fused import FusedAgent, FusedDDPG, check_fusable
from ddpg.algorithm.networks import stacked_networks
from ddpg.configuration.models import AgentConfig


def make_agent(obs_dim: int, act_dim: int, config: AgentConfig) -> DDPGAgent | FusedAgent:
    """The fused path unless the config asks for autograd or batch norm."""
    if config.resolved_implementation == "fused":
        return FusedAgent(make_fused(obs_dim, act_dim, [config]))
    return DDPGAgent(obs_dim, act_dim, config)


def make_fused(obs_dim: int, act_dim: int, configs: list[AgentConfig]) -> FusedDDPG:
    """K agents of one network shape, updated together (a single fused run is K = 1)."""
    check_fusable(configs)
    where = placement(configs)
    actor, critic = stacked_networks(obs_dim, act_dim, configs, where.device)
    return FusedDDPG(obs_dim, act_dim, configs, actor, critic, where.bf16_hidden)
