"""The target networks: the TD target bootstraps from them, not from the online networks, on
both update paths; and with batch norm the targets carry the online networks' running
statistics (ddpg.algorithm.agent.DDPGAgent._soft_update copies them).

A fresh agent's targets are copies of its online networks, so a check on a fresh agent cannot
tell which pair the target used: here the targets are first moved away from the online
networks, and the target is computed by hand from modules built from the agent's own
state_dict."""

import copy
import dataclasses

import pytest
import torch
from test_agent import random_batch

from ddpg.algorithm.agent import DDPGAgent
from ddpg.algorithm.build import make_agent
from ddpg.algorithm.fused import FusedAgent
from ddpg.algorithm.networks import Actor, Critic
from ddpg.configuration.models import AgentConfig

OBS, ACT, GAMMA = 4, 2, 0.9


def batch_with_terminals(seed=3):
    batch = random_batch(n=32, obs_dim=OBS, act_dim=ACT, seed=seed)
    return dataclasses.replace(batch, terminated=(torch.arange(32) % 4 == 0).float())  # a true end every 4th row


def moved_targets(agent, scale=0.5) -> None:
    """Shift every target weight by N(0, scale^2), through the agent's state_dict, so the
    targets give values of order 1 where the online networks give about 0 (final layers
    start in +-3e-3)."""
    state = agent.state_dict()
    g = torch.Generator().manual_seed(7)
    for name in ("actor_target", "critic_target"):
        for key, value in state[name].items():
            if value.is_floating_point() and "running" not in key:
                state[name][key] = value + scale * torch.randn(value.shape, generator=g)
    agent.load_state_dict(state)


def networks(state: dict, config: AgentConfig, prefix: str):
    """(actor, critic) as nn.Modules holding the agent's ``prefix`` networks ("" or "_target")."""
    actor = Actor(OBS, ACT, config.hidden, config.batch_norm)
    critic = Critic(OBS, ACT, config.hidden, config.batch_norm, config.critic_action_layer)
    actor.load_state_dict(state["actor" + prefix])
    critic.load_state_dict(state["critic" + prefix])
    return actor, critic


def hand_target(actor, critic, batch) -> torch.Tensor:
    """y = r + gamma (1 - done) Q(s', mu(s')) with the given pair, batch norm on its running
    statistics (the targets are in eval mode)."""
    actor, critic = copy.deepcopy(actor).eval(), copy.deepcopy(critic).eval()
    with torch.no_grad():
        return batch.reward + GAMMA * (1.0 - batch.terminated) * critic(batch.next_obs, actor(batch.next_obs))


CONFIGS = {
    "fused": AgentConfig(hidden=[16, 16], gamma=GAMMA, implementation="fused", matmul="float32"),
    "autograd": AgentConfig(hidden=[16, 16], gamma=GAMMA, implementation="autograd"),
    "autograd batch norm": AgentConfig(hidden=[16, 16], gamma=GAMMA, batch_norm=True),
}


@pytest.mark.parametrize("config", CONFIGS.values(), ids=CONFIGS.keys())
def test_the_td_target_bootstraps_from_the_target_networks(config):
    torch.manual_seed(0)
    agent = make_agent(OBS, ACT, config)
    assert isinstance(agent, FusedAgent if config.resolved_implementation == "fused" else DDPGAgent)
    moved_targets(agent)
    batch = batch_with_terminals()
    state = agent.state_dict()
    actor_t, critic_t = networks(state, config, "_target")
    actor, critic = networks(state, config, "")
    y = hand_target(actor_t, critic_t, batch)
    y_online = hand_target(actor, critic, batch)
    # Sanity: the two pairs bootstrap to clearly different targets.
    assert (y - y_online).abs().mean() > 0.1

    torch.testing.assert_close(agent.td_target(batch), y, atol=1e-5, rtol=1e-5)

    # One update: its critic loss and TD errors are those of y, with Q of the online critic
    # before the step (batch norm on the batch's statistics, as in training) ...
    critic.train()
    q = critic(batch.obs, batch.action)
    loss = ((q - y) ** 2).mean()
    stats = agent.update(batch)
    torch.testing.assert_close(stats.critic_loss, loss.detach(), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(stats.td_errors.reshape(-1), (q - y).detach(), atol=1e-5, rtol=1e-5)
    assert abs(stats.critic_loss.item() - ((q - y_online) ** 2).mean().item()) > 0.01

    # ... and its critic step is Adam's first step on that loss's gradient.
    reference = torch.optim.Adam(critic.parameters(), lr=config.critic_lr)
    reference.zero_grad()
    loss.backward()
    reference.step()
    after = agent.state_dict()["critic"]
    for key, value in critic.state_dict().items():
        if "running" in key or "num_batches" in key:
            continue
        torch.testing.assert_close(after[key], value, atol=1e-6, rtol=1e-5, msg=key)


@pytest.mark.parametrize("critic_action_layer", [1, 2])
def test_batch_norm_running_statistics_are_copied_into_the_targets(critic_action_layer):
    torch.manual_seed(0)
    config = AgentConfig(hidden=[16, 16], batch_norm=True, critic_action_layer=critic_action_layer)
    agent = make_agent(OBS, ACT, config)
    assert isinstance(agent, DDPGAgent)  # batch norm: the autograd path
    for step in range(3):
        agent.update(random_batch(n=32, obs_dim=OBS, act_dim=ACT, seed=step))
    for online, target in ((agent.actor, agent.actor_target), (agent.critic, agent.critic_target)):
        buffers, target_buffers = dict(online.named_buffers()), dict(target.named_buffers())
        assert buffers and buffers.keys() == target_buffers.keys()
        for key, value in buffers.items():
            assert torch.equal(target_buffers[key], value), key
        # Sanity: training moved them from their initial values (mean 0, variance 1, count 0).
        means = [v for k, v in buffers.items() if k.endswith("running_mean")]
        assert means and all(v.abs().max() > 1e-3 for v in means)
        counts = [v for k, v in buffers.items() if k.endswith("num_batches_tracked")]
        assert counts and all(int(v) > 0 for v in counts)
