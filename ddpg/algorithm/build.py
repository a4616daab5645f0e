"""Building an agent, top-down: where it runs and how it multiplies (``device``), its networks
(``networks``), then its update: DDPG's or TD3's (``agent.algorithm``), by autograd (``agent``,
``td3``) or fused (``fused``, ``fused_td3``)."""

from __future__ import annotations

from ddpg.algorithm.agent import DDPGAgent
from ddpg.algorithm.device import placement
from ddpg.algorithm.fused import FusedAgent, FusedDDPG, check_fusable
from ddpg.algorithm.fused_td3 import FusedTD3
from ddpg.algorithm.networks import stacked_networks
from ddpg.algorithm.td3 import TD3Agent, smoothing_generator
from ddpg.configuration.models import AgentConfig


def make_agent(obs_dim: int, act_dim: int, config: AgentConfig, loss: str = "mse") -> DDPGAgent | FusedAgent:
    """The fused path unless the config asks for autograd or batch norm. ``loss``: the
    critic's, as the run's strategy implies (``StrategyModel.critic_loss``)."""
    if config.resolved_implementation == "fused":
        return FusedAgent(make_fused(obs_dim, act_dim, [config], [loss]))
    if config.algorithm == "td3":
        return TD3Agent(obs_dim, act_dim, config, loss)
    return DDPGAgent(obs_dim, act_dim, config, loss)


def make_fused(obs_dim: int, act_dim: int, configs: list[AgentConfig],
               losses: list[str] | None = None) -> FusedDDPG:
    """K agents of one network shape and algorithm, updated together (a single fused run is K = 1)."""
    check_fusable(configs)
    where = placement(configs)
    actor, critic = stacked_networks(obs_dim, act_dim, configs, where.device)
    if configs[0].algorithm == "td3":
        smoothing = [smoothing_generator(where.device) for _ in configs]
        return FusedTD3(obs_dim, act_dim, configs, actor, critic, where.bf16_hidden, losses, smoothing)
    return FusedDDPG(obs_dim, act_dim, configs, actor, critic, where.bf16_hidden, losses)
