"""TD3 (Fujimoto et al. 2018): the clipped double-Q target, the delayed actor, the fused update
against the autograd reference, and populations of TD3 agents."""

import dataclasses
import io

import numpy as np
import pytest
import torch
from test_agent import random_batch

from ddpg.algorithm.build import make_agent, make_fused
from ddpg.algorithm.critic_loss import critic_loss, loss_and_gradient
from ddpg.algorithm.fused import FusedAgent
from ddpg.algorithm.td3 import TD3Agent, smoothing_noise
from ddpg.configuration.models import AgentConfig, RunConfig
from ddpg.run.trainer import Trainer

TD3 = dict(algorithm="td3", matmul="float32")


def twins(config: AgentConfig, loss="mse", obs_dim=3, act_dim=1):
    torch.manual_seed(0)
    reference = TD3Agent(obs_dim, act_dim, config, loss)
    torch.manual_seed(0)
    fused = FusedAgent(make_fused(obs_dim, act_dim, [config], [loss]))
    return reference, fused


NETWORKS = ("actor", "critic", "critic2", "actor_target", "critic_target", "critic2_target")


def assert_same_networks(reference: TD3Agent, fused: FusedAgent, atol=1e-5):
    state = fused.state_dict()
    for name in NETWORKS:
        for key, value in getattr(reference, name).state_dict().items():
            torch.testing.assert_close(state[name][key], value, atol=atol, rtol=1e-4, msg=f"{name}.{key}")


def _constant_critic(critic, value: float, action_weight: float = 0.0) -> None:
    """Q(s, a) = value + action_weight * a for a one-unit hidden layer and a 1-d action: the
    hidden unit is relu(a + 2) (positive on [-1, 1]), the output w * h + b."""
    (first, last) = [m for m in critic.modules() if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        first.weight.zero_(), first.bias.fill_(2.0)
        first.weight[0, -1] = 1.0  # the action is the critic's last input column
        last.weight.fill_(action_weight), last.bias.fill_(value - 2.0 * action_weight)


def test_the_target_takes_the_smaller_target_critic_and_a_smoothed_clipped_action():
    agent = TD3Agent(3, 1, AgentConfig(hidden=[1], gamma=0.5, policy_noise=10.0, noise_clip=0.5, **TD3))
    with torch.no_grad():  # the target actor saturates at +1, whatever the state
        for p in agent.actor_target.parameters():
            p.zero_()
        agent.actor_target.net[-2].bias.fill_(20.0)
    _constant_critic(agent.critic_target, 0.0, action_weight=1.0)  # Q1'(s, a) = a
    _constant_critic(agent.critic2_target, 10.0)  # Q2' = 10: never the smaller
    batch = random_batch(n=4000, terminated=0.0, seed=1)
    bootstrap = (agent.td_target(batch) - batch.reward) / 0.5  # min(Q1', Q2') at the smoothed action
    # a' = clip(1 + clip(noise, -0.5, 0.5), -1, 1): in [0.5, 1], at 0.5 for about half the
    # draws (noise of std 10 is clipped below at -0.5 nearly always when negative).
    assert float(bootstrap.max()) <= 1.0 + 1e-6 and float(bootstrap.min()) >= 0.5 - 1e-6
    at_low = float((bootstrap - 0.5).abs().lt(1e-6).float().mean())
    assert 0.45 < at_low < 0.55
    _constant_critic(agent.critic2_target, -3.0)  # now the second is the smaller
    torch.testing.assert_close(agent.td_target(batch), batch.reward - 1.5)
    done = dataclasses.replace(batch, terminated=torch.ones(4000))
    torch.testing.assert_close(agent.td_target(done), done.reward)  # a true terminal stops the bootstrap


def test_smoothing_noise_has_the_configured_spread_and_is_clipped():
    config = AgentConfig(policy_noise=0.2, noise_clip=0.5, **TD3)
    noise = smoothing_noise((200_000,), config, torch.Generator().manual_seed(0))
    # A clip at 2.5 sigma leaves the std at 0.2 * 0.985 (truncation: 1 - 2.5 phi(2.5) / ... ~ 0.985).
    assert abs(float(noise.std()) - 0.197) < 0.002 and float(noise.abs().max()) <= 0.5
    tight = smoothing_noise((10_000,), AgentConfig(policy_noise=1.0, noise_clip=0.1, **TD3),
                            torch.Generator().manual_seed(0))
    assert float(tight.abs().max()) == pytest.approx(0.1) and float((tight.abs() == 0.1).float().mean()) > 0.9


@pytest.mark.parametrize("implementation", ["autograd", "fused"])
def test_the_actor_and_the_targets_move_only_every_policy_delay_updates(implementation):
    config = AgentConfig(hidden=[16, 16], policy_delay=2, implementation=implementation, **TD3)
    torch.manual_seed(0)
    agent = make_agent(3, 1, config)
    before = {name: _flat(agent, name) for name in NETWORKS}
    moved = []
    for step in range(1, 7):
        agent.update(random_batch(seed=step))
        now = {name: _flat(agent, name) for name in NETWORKS}
        moved.append({name for name in NETWORKS if not torch.equal(now[name], before[name])})
        before = now
    critics = {"critic", "critic2"}
    every_second = set(NETWORKS)
    assert moved == [critics, every_second, critics, every_second, critics, every_second]


def _flat(agent, name: str) -> torch.Tensor:
    return torch.cat([v.reshape(-1) for v in agent.state_dict()[name].values()])


@pytest.mark.parametrize("config, loss, weighted", [
    (AgentConfig(hidden=[64, 64], gamma=0.9, tau=0.05, **TD3), "mse", False),
    (AgentConfig(hidden=[32, 48, 16], actor_lr=3e-3, critic_lr=5e-4, policy_delay=3, **TD3), "mse", False),
    (AgentConfig(hidden=[32, 48], critic_weight_decay=1e-2, critic_action_layer=2, **TD3), "mse", True),
    (AgentConfig(hidden=[32, 32], policy_noise=0.4, noise_clip=0.3, **TD3), "huber", False),
], ids=["plain", "delay-3", "decay-layer-2-weights", "huber"])
def test_fused_td3_matches_the_reference_step_for_step(config, loss, weighted):
    reference, fused = twins(config, loss, obs_dim=5, act_dim=2)
    assert_same_networks(reference, fused, atol=0)
    for step in range(25):
        batch = random_batch(n=64, obs_dim=5, act_dim=2, terminated=float(step % 3 == 0), seed=step)
        if weighted:
            batch = dataclasses.replace(batch, weights=torch.linspace(0.2, 1.0, 64))
        batch.reward.mul_(3.0)  # TD errors on both sides of Huber's bend at 1
        torch.testing.assert_close(fused.td_target(batch), reference.td_target(batch), atol=1e-5, rtol=1e-4)
        a, b = reference.update(batch), fused.update(batch)
        for name in ("critic_loss", "actor_loss", "mean_q", "td_errors"):
            torch.testing.assert_close(getattr(b, name), getattr(a, name), atol=1e-4, rtol=1e-4, msg=name)
    assert_same_networks(reference, fused)


def test_a_td3_population_updates_each_member_as_it_would_update_alone():
    configs = [AgentConfig(hidden=[32, 32], critic_lr=lr, gamma=g, tau=t, policy_noise=n, **TD3)
               for lr, g, t, n in ((1e-3, 0.99, 0.005, 0.2), (3e-3, 0.9, 0.05, 0.1), (5e-4, 0.95, 0.01, 0.3))]
    losses = ["mse", "huber", "mse"]

    def members():  # each built from its own seed, as each member's Trainer builds it
        built = []
        for k, (config, loss) in enumerate(zip(configs, losses)):
            torch.manual_seed(10 + k)
            built.append(make_fused(3, 1, [config], [loss]))
        return built

    parts, alone = members(), [FusedAgent(f) for f in members()]
    population = type(parts[0]).concat(parts)
    for step in range(8):
        batches = [random_batch(n=32, seed=100 * k + step) for k in range(3)]
        stack = lambda f: torch.stack([getattr(b, f) for b in batches])  # noqa: E731
        stats = population.update(*(stack(f) for f in ("obs", "action", "reward", "next_obs", "terminated")))
        for k, batch in enumerate(batches):
            own = alone[k].update(batch)
            torch.testing.assert_close(stats.critic_loss[k], own.critic_loss, atol=1e-5, rtol=1e-4)
            torch.testing.assert_close(stats.actor_loss[k], own.actor_loss, atol=1e-5, rtol=1e-4)
    for k, agent in enumerate(alone):
        member, own = population.member_state_dict(k), agent.state_dict()
        for net in NETWORKS:
            for key, value in own[net].items():
                torch.testing.assert_close(member[net][key], value, atol=1e-5, rtol=1e-4, msg=f"{k} {net}.{key}")


@pytest.mark.parametrize("implementation", ["autograd", "fused"])
def test_td3_state_round_trips_mid_delay(implementation):
    config = AgentConfig(hidden=[16], implementation=implementation, **TD3)
    torch.manual_seed(0)
    agent = make_agent(3, 1, config, "huber")
    for step in range(3):  # three updates: the next one moves the actor
        agent.update(random_batch(seed=step))
    torch.manual_seed(5)
    other = make_agent(3, 1, config, "huber")
    saved = io.BytesIO()  # through a file, as a checkpoint holds it
    torch.save(agent.state_dict(), saved)
    saved.seek(0)
    other.load_state_dict(torch.load(saved, weights_only=True))
    for step in range(3, 6):
        batch = random_batch(seed=step)
        a, b = agent.update(batch), other.update(batch)
        for name in ("critic_loss", "actor_loss", "td_errors"):
            torch.testing.assert_close(getattr(b, name), getattr(a, name), atol=0, rtol=0)


def test_the_fused_loss_gradient_is_autograds_for_mixed_rows():
    td = torch.tensor([[-3.0, -0.4, 0.2, 2.5], [-3.0, -0.4, 0.2, 2.5]])
    weights = torch.tensor([[1.0, 0.5, 0.25, 2.0]] * 2)
    loss, grad = loss_and_gradient(td, weights, torch.tensor([[False], [True]]))
    for row, kind in enumerate(("mse", "huber")):
        x = td[row].clone().requires_grad_(True)
        expected = critic_loss(x, weights[row], kind)
        expected.backward()
        torch.testing.assert_close(loss[row], expected.detach())
        torch.testing.assert_close(grad[row], x.grad)
    assert loss[1] < loss[0]  # the Huber loss grows linearly past 1


@pytest.mark.parametrize("implementation", ["autograd", "fused"])
def test_the_reported_td_error_is_the_larger_of_the_two_critics(implementation):
    """Prioritized replay ranks a sample by it (PER, LAP): TD3's is the larger in magnitude."""
    config = AgentConfig(hidden=[16], policy_noise=0.0, implementation=implementation, **TD3)  # a fixed target
    torch.manual_seed(0)
    agent = make_agent(3, 1, config)
    batch = random_batch(n=256, seed=4)
    state = agent.state_dict()
    critics = [TD3Agent(3, 1, config).critic for _ in range(2)]
    for critic, name in zip(critics, ("critic", "critic2")):
        critic.load_state_dict(state[name])
    target = _deterministic_target(state, config, batch)
    with torch.no_grad():
        td1, td2 = (c(batch.obs, batch.action) - target for c in critics)
    reported = agent.update(batch).td_errors
    expected = torch.where(td1.abs() >= td2.abs(), td1, td2)
    torch.testing.assert_close(reported, expected, atol=1e-5, rtol=1e-4)
    assert not torch.allclose(reported, td1, atol=1e-4) and not torch.allclose(reported, td2, atol=1e-4)


def _deterministic_target(state, config, batch) -> torch.Tensor:
    """y with no smoothing noise, from the target networks in ``state``."""
    agent = TD3Agent(3, 1, config)
    for name in ("actor_target", "critic_target", "critic2_target"):
        getattr(agent, name).load_state_dict(state[name])
    return agent.td_target(batch)


def test_the_value_check_reads_the_first_critic_on_both_paths():
    config = AgentConfig(hidden=[16, 16], **TD3)
    reference, fused = twins(config, obs_dim=3, act_dim=1)
    for step in range(4):  # the two critics drift apart
        batch = random_batch(seed=step)
        reference.update(batch), fused.update(batch)
    states = np.random.default_rng(0).normal(size=(50, 3)).astype(np.float32)
    obs = torch.from_numpy(states)
    with torch.no_grad():
        first = reference.critic(obs, reference.actor(obs)).numpy()
        second = reference.critic2(obs, reference.actor(obs)).numpy()
    np.testing.assert_allclose(reference.q_values(states), first, atol=1e-6)
    np.testing.assert_allclose(fused.q_values(states), first, atol=1e-5)
    assert not np.allclose(first, second, atol=1e-4)


@pytest.mark.parametrize("implementation", ["autograd", "fused"])
@pytest.mark.parametrize("algorithm", ["ddpg", "td3"])
def test_a_run_trains_its_critic_with_the_loss_its_strategy_implies(implementation, algorithm):
    """LAP's Huber loss reaches the agent a run builds, on either path and algorithm."""
    def trained_loss(kind: str) -> str:
        config = RunConfig.model_validate({"agent": {"hidden": [16], "algorithm": algorithm,
                                                     "implementation": implementation},
                                           "buffer": {"size": 100, "strategy": {"kind": kind}}})
        agent = Trainer(config).agent
        return agent.loss if implementation == "autograd" else agent.fused.losses[0]

    assert (trained_loss("lap"), trained_loss("uniform")) == ("huber", "mse")
