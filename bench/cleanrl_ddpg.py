"""A DDPG training loop in the style of CleanRL's single-file scripts, written for this benchmark.

Everything is plain PyTorch in one function: ``nn.Sequential`` actor and critic, default
Adam, a uniform replay buffer of preallocated tensors, the TD target under ``no_grad``, and a
soft target update as a Python loop over the parameters. One gradient update per env step
after the warm-up; the policy is updated every step.
"""

from __future__ import annotations

import time
from collections.abc import Iterable

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from bench.settings import Settings


def mlp(sizes: Iterable[int]) -> list[nn.Module]:
    sizes = list(sizes)
    layers: list[nn.Module] = []
    for fan_in, fan_out in zip(sizes[:-2], sizes[1:-1]):
        layers += [nn.Linear(fan_in, fan_out), nn.ReLU()]
    return layers + [nn.Linear(sizes[-2], sizes[-1])]


class Actor(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, hidden, low: np.ndarray, high: np.ndarray):
        super().__init__()
        self.net = nn.Sequential(*mlp([obs_dim, *hidden, act_dim]), nn.Tanh())
        self.register_buffer("scale", torch.tensor((high - low) / 2.0, dtype=torch.float32))
        self.register_buffer("bias", torch.tensor((high + low) / 2.0, dtype=torch.float32))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs) * self.scale + self.bias


class QNetwork(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, hidden):
        super().__init__()
        self.net = nn.Sequential(*mlp([obs_dim + act_dim, *hidden, 1]))

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, action], 1))


class TensorReplay:
    """Uniform FIFO replay in preallocated float32 tensors."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int):
        self.capacity, self.pos, self.size = capacity, 0, 0
        self.obs = torch.zeros(capacity, obs_dim)
        self.next_obs = torch.zeros(capacity, obs_dim)
        self.actions = torch.zeros(capacity, act_dim)
        self.rewards = torch.zeros(capacity, 1)
        self.dones = torch.zeros(capacity, 1)

    def add(self, obs, next_obs, action, reward: float, done: bool) -> None:
        i = self.pos
        self.obs[i] = torch.from_numpy(np.asarray(obs, dtype=np.float32))
        self.next_obs[i] = torch.from_numpy(np.asarray(next_obs, dtype=np.float32))
        self.actions[i] = torch.from_numpy(np.asarray(action, dtype=np.float32))
        self.rewards[i] = reward
        self.dones[i] = float(done)
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def extend(self, obs, action, reward, next_obs, done) -> None:
        """Bulk write (for synthetic pre-fill), wrapping like ``add``."""
        n = len(reward)
        idx = (self.pos + torch.arange(n)) % self.capacity
        self.obs[idx] = torch.from_numpy(obs)
        self.next_obs[idx] = torch.from_numpy(next_obs)
        self.actions[idx] = torch.from_numpy(action)
        self.rewards[idx, 0] = torch.from_numpy(reward)
        self.dones[idx, 0] = torch.from_numpy(done)
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(self, n: int):
        idx = torch.randint(0, self.size, (n,))
        return self.obs[idx], self.actions[idx], self.next_obs[idx], self.rewards[idx], self.dones[idx]


def soft_update(net: nn.Module, target: nn.Module, tau: float) -> None:
    """CleanRL's soft target update, a Python loop over the parameters."""
    for p, tp in zip(net.parameters(), target.parameters()):
        tp.data.copy_(tau * p.data + (1.0 - tau) * tp.data)


def seeded_env(env_id: str, seed: int):
    """(env, rng, (obs_dim, act_dim, action low, action high)), with torch, numpy and the
    action space seeded, as the scripts start."""
    torch.manual_seed(seed)
    env = gym.make(env_id)
    env.action_space.seed(seed)
    space = env.action_space
    return env, np.random.default_rng(seed), (env.observation_space.shape[0], space.shape[0], space.low, space.high)


def filled_replay(buffer_size: int, obs_dim: int, act_dim: int, prefill: Iterable[tuple]) -> TensorReplay:
    rb = TensorReplay(buffer_size, obs_dim, act_dim)
    for chunk in prefill:
        rb.extend(*chunk)
    return rb


def collect(env, actor: Actor, rng: np.random.Generator, s: Settings, rb: TensorReplay, total_steps: int,
            seed: int, clock: dict[int, tuple]):
    """The scripts' rollout: random actions through the warm-up, then the actor's plus Gaussian
    noise (times the action scale), each transition stored. Yields each env step's number once
    it is stored, after ``clock[step]`` got (wall, CPU) time where ``step`` is a key of it."""
    low, high = env.action_space.low, env.action_space.high
    obs, _ = env.reset(seed=seed)
    for global_step in range(1, total_steps + 1):
        if global_step <= s.warmup:
            action = env.action_space.sample()
        else:
            with torch.no_grad():
                action = actor(torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0))[0].numpy()
            action = action + rng.normal(0.0, s.noise_sigma * actor.scale.numpy())
            action = np.clip(action, low, high)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        rb.add(obs, next_obs, action, float(reward), terminated)
        obs = next_obs if not (terminated or truncated) else env.reset()[0]
        if global_step in clock:
            clock[global_step] = (time.perf_counter(), time.process_time())
        yield global_step


def train(env_id: str, s: Settings, buffer_size: int, total_steps: int, *, seed: int = 0,
          prefill: Iterable[tuple] = (), clock: dict[int, tuple] | None = None) -> None:
    """Train for ``total_steps`` env steps; ``clock[step]`` gets (wall, CPU) time once env step
    ``step`` is taken and before its update, for every ``step`` already a key of ``clock``."""
    env, rng, (obs_dim, act_dim, low, high) = seeded_env(env_id, seed)

    actor = Actor(obs_dim, act_dim, s.hidden, low, high)
    qf = QNetwork(obs_dim, act_dim, s.hidden)
    target_actor = Actor(obs_dim, act_dim, s.hidden, low, high)
    target_qf = QNetwork(obs_dim, act_dim, s.hidden)
    target_actor.load_state_dict(actor.state_dict())
    target_qf.load_state_dict(qf.state_dict())
    actor_opt = torch.optim.Adam(actor.parameters(), lr=s.lr)
    q_opt = torch.optim.Adam(qf.parameters(), lr=s.lr)
    rb = filled_replay(buffer_size, obs_dim, act_dim, prefill)

    for global_step in collect(env, actor, rng, s, rb, total_steps, seed, clock if clock is not None else {}):
        if global_step > s.warmup:
            b_obs, b_act, b_next, b_rew, b_done = rb.sample(s.batch_size)
            with torch.no_grad():
                next_q = target_qf(b_next, target_actor(b_next))
                target = b_rew + (1.0 - b_done) * s.gamma * next_q
            q_loss = F.mse_loss(qf(b_obs, b_act), target)
            q_opt.zero_grad()
            q_loss.backward()
            q_opt.step()

            actor_loss = -qf(b_obs, actor(b_obs)).mean()
            actor_opt.zero_grad()
            actor_loss.backward()
            actor_opt.step()

            soft_update(actor, target_actor, s.tau)
            soft_update(qf, target_qf, s.tau)
    env.close()
