import dataclasses

import numpy as np
import pytest
import torch

from ddpg.algorithm.agent import DDPGAgent
from ddpg.algorithm.build import make_agent
from ddpg.algorithm.networks import Critic
from ddpg.algorithm.noise import make_noise
from ddpg.buffers import Batch
from ddpg.configuration.models import AgentConfig, NoiseConfig


def random_batch(n=64, obs_dim=3, act_dim=1, terminated=0.0, seed=0) -> Batch:
    g = torch.Generator().manual_seed(seed)
    return Batch(
        obs=torch.randn(n, obs_dim, generator=g),
        action=torch.rand(n, act_dim, generator=g) * 2 - 1,
        reward=torch.randn(n, generator=g),
        next_obs=torch.randn(n, obs_dim, generator=g),
        terminated=torch.full((n,), terminated),
        indices=np.arange(n),
    )


def test_td_target_stops_bootstrap_only_at_true_terminals():
    torch.manual_seed(0)
    agent = DDPGAgent(3, 1, AgentConfig(hidden=[16], gamma=0.9))
    alive, dead = random_batch(terminated=0.0), random_batch(terminated=1.0)
    next_q = agent.critic_target(alive.next_obs, agent.actor_target(alive.next_obs)).detach()
    assert torch.allclose(agent.td_target(alive), alive.reward + 0.9 * next_q)
    assert torch.equal(agent.td_target(dead), dead.reward)


def test_critic_fits_terminal_rewards():
    torch.manual_seed(0)
    agent = DDPGAgent(3, 1, AgentConfig(hidden=[64, 64], critic_lr=3e-3))
    batch = random_batch(n=32, terminated=1.0)
    first = agent.update(batch).critic_loss.item()
    for _ in range(400):
        last = agent.update(batch).critic_loss.item()
    assert last < 0.05 * first


def test_actor_climbs_the_critic():
    torch.manual_seed(1)
    agent = DDPGAgent(3, 1, AgentConfig(hidden=[32, 32]))
    batch = random_batch(n=128)
    before = agent.update(batch).actor_loss.item()
    critic_state = {k: v.clone() for k, v in agent.critic.state_dict().items()}
    # With the critic frozen at its current weights, actor steps must raise Q(s, mu(s)).
    agent.critic_opt.param_groups[0]["lr"] = 0.0
    for _ in range(50):
        after = agent.update(batch).actor_loss.item()
    assert after < before
    for k, v in agent.critic.state_dict().items():
        assert torch.equal(v, critic_state[k]), "actor step changed the critic"


def test_soft_update_moves_targets_by_tau():
    torch.manual_seed(0)
    agent = DDPGAgent(3, 1, AgentConfig(hidden=[8], tau=0.1))
    old = [p.clone() for p in agent.critic_target.parameters()]
    agent.update(random_batch())
    for t, o, online in zip(agent.critic_target.parameters(), old, agent.critic.parameters()):
        assert torch.allclose(t, 0.9 * o + 0.1 * online, atol=1e-6)


def test_ablations_target_networks_off_and_batch_norm_on():
    agent = DDPGAgent(3, 1, AgentConfig(hidden=[16], target_networks=False))
    assert agent.actor_target is agent.actor and agent.critic_target is agent.critic
    agent.update(random_batch())
    bn = DDPGAgent(3, 1, AgentConfig(hidden=[16], batch_norm=True))
    assert any(isinstance(m, torch.nn.BatchNorm1d) for m in bn.actor.modules())
    stats = bn.update(random_batch())
    assert torch.isfinite(stats.critic_loss)
    action = bn.act(np.zeros(3, dtype=np.float32))  # one state: eval-mode statistics
    assert action.shape == (1,) and np.all(np.abs(action) <= 1)
    # The paper's: batch norm, and the decayed critic taking the action at its second layer.
    paper = DDPGAgent(3, 1, AgentConfig(hidden=[16, 16], batch_norm=True, critic_action_layer=2,
                                        critic_weight_decay=1e-2))
    for seed in range(3):
        assert torch.isfinite(paper.update(random_batch(seed=seed)).critic_loss)
    assert paper.q_values(np.zeros((1, 3), dtype=np.float32)).shape == (1,)


def test_the_papers_critic_takes_the_action_at_its_second_hidden_layer():
    """critic_action_layer 2: Q(s, a) = out(h2([h1(s), a])), Lillicrap et al. 2015, section 7."""
    torch.manual_seed(0)
    critic = Critic(3, 2, [16, 8], action_layer=2)
    h1, h2, out = (m for m in critic.net if isinstance(m, torch.nn.Linear))
    assert (h1.in_features, h2.in_features) == (3, 16 + 2)
    s, a = torch.randn(5, 3), torch.rand(5, 2) * 2 - 1
    expected = out(torch.relu(h2(torch.cat([torch.relu(h1(s)), a], dim=-1)))).squeeze(-1)
    torch.testing.assert_close(critic(s, a), expected, atol=0, rtol=0)
    # Batch norm only before the action joins: on the state input and on h1, as in the paper.
    normalized = Critic(3, 2, [16, 8], batch_norm=True, action_layer=2)
    assert [m.num_features for m in normalized.net if isinstance(m, torch.nn.BatchNorm1d)] == [3, 16]


def _q_of(agent, batch) -> torch.Tensor:
    """Q(s, a) of the batch, computed as the agent's own update computes it."""
    with torch.no_grad():
        if isinstance(agent, DDPGAgent):
            return agent.critic(batch.obs, batch.action)
        return agent.fused.critic.forward(batch.obs[None], batch.action[None]).squeeze(-1)[0]


@pytest.mark.parametrize("implementation", ["autograd", "fused"])
def test_critic_weight_decay_pulls_every_weight_to_zero_and_leaves_biases(implementation):
    """With targets equal to Q(s, a) (gamma 0, reward Q) the TD error is exactly zero: without
    decay the critic does not move; with it, only the decay's gradient is left, so every
    weight, of every layer, steps towards zero, and the biases stay as they were."""
    def critic_after_one_update(decay):
        torch.manual_seed(0)
        config = AgentConfig(hidden=[16, 16], gamma=0.0, critic_weight_decay=decay, critic_action_layer=2,
                             implementation=implementation, matmul="float32")
        agent = make_agent(3, 2, config)
        batch = random_batch(n=32, act_dim=2)
        batch = dataclasses.replace(batch, reward=_q_of(agent, batch))
        before = {k: v.clone() for k, v in agent.state_dict()["critic"].items()}
        agent.update(batch)
        return before, agent.state_dict()["critic"]

    before, after = critic_after_one_update(0.0)
    assert all(torch.equal(after[k], v) for k, v in before.items())
    before, after = critic_after_one_update(1e-2)
    weights = [k for k in before if k.endswith("weight")]
    assert len(weights) == 3
    for key, value in before.items():
        if key in weights:
            assert bool(((after[key] - value) * value < 0).all()), key
        else:
            assert torch.equal(after[key], value), key


def test_ou_noise_is_correlated_and_gaussian_is_not():
    def lag1(kind):
        noise = make_noise(NoiseConfig(kind=kind, sigma=0.3), 1, np.random.default_rng(0))
        xs = np.array([noise()[0] for _ in range(20_000)])
        return np.corrcoef(xs[:-1], xs[1:])[0, 1], xs.std()

    rho, _ = lag1("ou")
    assert rho > 0.95
    rho, std = lag1("gaussian")
    assert abs(rho) < 0.03 and std == pytest.approx(0.3, rel=0.03)


def test_checkpoint_round_trips_the_policy_and_refuses_pickles(tmp_path):
    import pickle

    from ddpg.checkpoints.files import CheckpointError, checkpoint_actor, save_checkpoint
    from ddpg.configuration.models import RunConfig

    config = RunConfig.model_validate({"agent": {"hidden": [16]}})
    agent = DDPGAgent(3, 1, config.agent)
    path = tmp_path / "latest.pt"
    save_checkpoint(path, config, {"obs_dim": 3, "act_dim": 1}, agent.state_dict())
    actor, loaded = checkpoint_actor(path)
    obs = torch.randn(5, 3)
    assert torch.equal(actor(obs), agent.actor(obs)) and loaded == config

    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    evil = tmp_path / "evil.pt"
    torch.save({"format": "ddpg-tui-checkpoint/1", "x": Evil()}, evil, pickle_module=pickle)
    with pytest.raises(CheckpointError, match="damaged or not a ddpg-tui checkpoint"):
        checkpoint_actor(evil)
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(path.read_bytes()[:200])
    with pytest.raises(CheckpointError):
        checkpoint_actor(truncated)
