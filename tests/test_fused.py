"""The fused update path computes the reference (autograd) DDPG update."""

import dataclasses

import numpy as np
import pytest
import torch
from test_agent import random_batch

from ddpg.algorithm.agent import DDPGAgent
from ddpg.algorithm.build import make_fused
from ddpg.algorithm.device import bf16_products_available
from ddpg.algorithm.fused import FusedAgent
from ddpg.configuration.models import AgentConfig


def twins(config: AgentConfig, obs_dim=3, act_dim=1):
    torch.manual_seed(0)
    reference = DDPGAgent(obs_dim, act_dim, config)
    torch.manual_seed(0)
    fused = FusedAgent(make_fused(obs_dim, act_dim, [config]))
    return reference, fused


def assert_same_networks(reference: DDPGAgent, fused: FusedAgent, atol=1e-5):
    state = fused.state_dict()
    for name in ("actor", "critic", "actor_target", "critic_target"):
        if name not in state:
            continue
        ref = getattr(reference, name).state_dict()
        for key, value in ref.items():
            torch.testing.assert_close(state[name][key], value, atol=atol, rtol=1e-4, msg=f"{name}.{key}")


# The paper's options (Lillicrap et al. 2015, section 7), alone and together, on small networks.
PAPER = dict(actor_lr=1e-4, critic_lr=1e-3, critic_weight_decay=1e-2, critic_action_layer=2, gamma=0.99, tau=1e-3)


@pytest.mark.parametrize("config", [
    AgentConfig(hidden=[64, 64], gamma=0.9, tau=0.05, matmul="float32"),
    AgentConfig(hidden=[32, 48, 16], actor_lr=3e-3, critic_lr=5e-4, matmul="float32"),
    AgentConfig(hidden=[32], target_networks=False),
    AgentConfig(hidden=[32, 48], critic_weight_decay=1e-2, matmul="float32"),
    AgentConfig(hidden=[32, 48, 16], critic_action_layer=2, gamma=0.9, tau=0.05, matmul="float32"),
    AgentConfig(hidden=[64, 48], **PAPER, matmul="float32"),
    AgentConfig(hidden=[32, 32], **PAPER, target_networks=False, matmul="float32"),
], ids=["plain", "three-layers", "no-targets", "weight-decay", "action-layer-2", "paper", "paper-no-targets"])
def test_fused_updates_match_the_reference_step_for_step(config):
    reference, fused = twins(config, obs_dim=5, act_dim=2)
    assert_same_networks(reference, fused, atol=0)  # same initial weights
    for step in range(25):
        batch = random_batch(n=64, obs_dim=5, act_dim=2, terminated=float(step % 3 == 0), seed=step)
        torch.testing.assert_close(fused.td_target(batch), reference.td_target(batch), atol=1e-5, rtol=1e-4)
        a, b = reference.update(batch), fused.update(batch)
        for name in ("critic_loss", "actor_loss", "mean_q"):
            torch.testing.assert_close(getattr(b, name), getattr(a, name), atol=1e-4, rtol=1e-4)
        torch.testing.assert_close(b.td_errors, a.td_errors, atol=1e-4, rtol=1e-4)
    assert_same_networks(reference, fused)
    obs = np.random.default_rng(0).normal(size=5).astype(np.float32)
    np.testing.assert_allclose(fused.act(obs), reference.act(obs), atol=1e-5)


def test_importance_weights_scale_the_critic_loss():
    reference, fused = twins(AgentConfig(hidden=[32]))
    batch = random_batch(n=32)
    weights = torch.linspace(0.1, 1.0, 32)
    weighted = dataclasses.replace(batch, weights=weights)
    a, b = reference.update(weighted), fused.update(weighted)
    torch.testing.assert_close(b.critic_loss, a.critic_loss, atol=1e-5, rtol=1e-4)
    assert_same_networks(reference, fused)


@pytest.mark.parametrize("action_layer", [1, 2])
def test_population_members_are_independent_agents(action_layer):
    configs = [AgentConfig(hidden=[32, 32], critic_lr=lr, gamma=g, tau=t, critic_weight_decay=wd,
                           critic_action_layer=action_layer, matmul="float32")
               for lr, g, t, wd in ((1e-3, 0.99, 0.005, 0.0), (3e-3, 0.9, 0.05, 1e-2), (5e-4, 0.95, 0.01, 0.1))]
    torch.manual_seed(0)
    population = make_fused(3, 1, configs)
    singles = []
    torch.manual_seed(0)
    for config in configs:  # the population initialises its members in this order
        singles.append(DDPGAgent(3, 1, config))
    for step in range(10):
        batches = [random_batch(n=32, seed=100 * k + step) for k in range(3)]
        stack = lambda f: torch.stack([getattr(b, f) for b in batches])  # noqa: E731
        stats = population.update(stack("obs"), stack("action"), stack("reward"), stack("next_obs"), stack("terminated"))
        for k, (agent, batch) in enumerate(zip(singles, batches)):
            torch.testing.assert_close(stats.critic_loss[k], agent.update(batch).critic_loss, atol=1e-4, rtol=1e-4)
    for k, agent in enumerate(singles):
        for net in ("actor", "critic"):
            for key, value in getattr(agent, net).state_dict().items():
                torch.testing.assert_close(getattr(population, net).member_state_dict(k)[key], value,
                                           atol=1e-5, rtol=1e-4, msg=f"member {k} {net}.{key}")


@pytest.mark.parametrize("config", [AgentConfig(hidden=[16]), AgentConfig(hidden=[16, 8], **PAPER)],
                         ids=["plain", "paper"])
def test_fused_state_round_trips(config):
    _, fused = twins(config)
    for step in range(3):
        fused.update(random_batch(seed=step))
    torch.manual_seed(5)
    other = FusedAgent(make_fused(3, 1, [config]))
    other.load_state_dict(fused.state_dict())
    batch = random_batch(seed=9)
    torch.testing.assert_close(other.update(batch).critic_loss, fused.update(batch).critic_loss, atol=0, rtol=0)
    with pytest.raises(ValueError):
        FusedAgent(make_fused(3, 1, [AgentConfig(hidden=[8])])).load_state_dict(fused.state_dict())


@pytest.mark.skipif(not bf16_products_available(), reason="no native bfloat16 matrix products on this CPU")
def test_bfloat16_hidden_products_stay_close_to_float32():
    exact, fast = (twins(AgentConfig(hidden=[256, 256], matmul=m))[1] for m in ("float32", "bfloat16"))
    start = exact.state_dict()
    for step in range(30):
        batch = random_batch(n=256, seed=step)
        a, b = exact.update(batch), fast.update(batch)
        torch.testing.assert_close(b.critic_loss, a.critic_loss, atol=0, rtol=2e-3)
        torch.testing.assert_close(b.mean_q, a.mean_q, atol=1e-3, rtol=1e-2)
    assert not torch.equal(a.td_errors, b.td_errors)  # the bfloat16 products did run
    # Adam turns small gradient differences into lr-sized steps, so the weights drift apart
    # a little; they must still have moved the same way.
    for net in ("actor", "critic"):
        for name, ref in exact.state_dict()[net].items():
            moved, fast_moved = (s[net][name] - start[net][name] for s in (exact.state_dict(), fast.state_dict()))
            assert torch.nn.functional.cosine_similarity(moved.flatten(), fast_moved.flatten(), dim=0) > 0.95, name


def test_bfloat16_without_hardware_support_is_refused(monkeypatch):
    import ddpg.algorithm.device

    monkeypatch.setattr(ddpg.algorithm.device, "bf16_products_available", lambda: False)
    with pytest.raises(ValueError, match="agent.matmul 'bfloat16' needs a CPU"):
        FusedAgent(make_fused(3, 1, [AgentConfig(hidden=[16], matmul="bfloat16")]))
    assert not FusedAgent(make_fused(3, 1, [AgentConfig(hidden=[16, 16], matmul="auto")])).fused.actor.bf16_hidden


cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA GPU")


@cuda
def test_a_cuda_population_updates_like_the_cpu_one():
    configs = [AgentConfig(hidden=[64, 64], critic_lr=lr, matmul="float32") for lr in (1e-3, 3e-3)]
    agents = []
    for device in ("cpu", "cuda"):
        torch.manual_seed(0)
        agents.append(make_fused(3, 1, [c.model_copy(update={"device": device}) for c in configs]))
    for step in range(10):
        batches = [random_batch(n=64, seed=10 * k + step) for k in range(2)]
        stack = lambda f: torch.stack([getattr(b, f) for b in batches])  # noqa: E731
        cpu, gpu = (a.update(stack("obs"), stack("action"), stack("reward"), stack("next_obs"), stack("terminated"))
                    for a in agents)
        torch.testing.assert_close(gpu.critic_loss.cpu(), cpu.critic_loss, atol=1e-4, rtol=1e-3)
    for k in range(2):
        for key, value in agents[0].actor.member_state_dict(k).items():
            torch.testing.assert_close(agents[1].actor.member_state_dict(k)[key], value, atol=1e-4, rtol=1e-3)
    obs = np.zeros((2, 3), np.float32)
    np.testing.assert_allclose(agents[1].act(obs), agents[0].act(obs), atol=1e-4)


def test_cuda_without_a_gpu_is_refused():
    if torch.cuda.is_available():
        pytest.skip("a GPU is present")
    with pytest.raises(ValueError, match="no CUDA GPU"):
        FusedAgent(make_fused(3, 1, [AgentConfig(hidden=[16], device="cuda")]))


def test_the_machine_check_refuses_what_building_the_networks_would(monkeypatch):
    import ddpg.algorithm.device
    from ddpg.algorithm.device import check_machine

    monkeypatch.setattr(ddpg.algorithm.device, "bf16_products_available", lambda: False)
    with pytest.raises(ValueError, match="agent.matmul 'bfloat16' needs a CPU"):
        check_machine(AgentConfig(matmul="bfloat16"))
    check_machine(AgentConfig(matmul="bfloat16", batch_norm=True))  # autograd has no matmul setting
    check_machine(AgentConfig())
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="agent.device 'cuda': torch sees no CUDA GPU"):
            check_machine(AgentConfig(device="cuda"))
