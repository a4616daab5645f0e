"""A TD3 training loop in the style of CleanRL's single-file scripts, written for this benchmark
beside bench/cleanrl_ddpg.py (whose networks and replay it shares).

The shape of CleanRL's TD3 script, in plain PyTorch: an actor and two ``nn.Sequential``
critics, each with a target copy; one default Adam over both critics' parameters and one over
the actor's; the target under ``no_grad`` from the target actor's action plus Gaussian
smoothing noise clipped to +-``noise_clip`` (in the [-1, 1] scale, times the action scale),
that action clipped to the action bounds, and the smaller of the two target critics; the
critics' loss the sum of their squared errors. The actor ascends the first critic, and it and
every target (soft update, a Python loop over the parameters) are updated on every
``policy_delay``-th env step. One critic update per env step after the warm-up.
"""

from __future__ import annotations

import time
from collections.abc import Iterable

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

from bench.cleanrl_ddpg import Actor, QNetwork, TensorReplay
from bench.settings import Settings


def _soft_update(net: torch.nn.Module, target: torch.nn.Module, tau: float) -> None:
    for p, tp in zip(net.parameters(), target.parameters()):
        tp.data.copy_(tau * p.data + (1.0 - tau) * tp.data)


def train(env_id: str, s: Settings, buffer_size: int, total_steps: int, *, seed: int = 0,
          prefill: Iterable[tuple] = (), clock: dict[int, tuple] | None = None) -> None:
    """Train for ``total_steps`` env steps; ``clock[step]`` gets (wall, CPU) time once env step
    ``step`` is taken and before its update, for every ``step`` already a key of ``clock``."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    env = gym.make(env_id)
    env.action_space.seed(seed)
    low, high = env.action_space.low, env.action_space.high
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]

    actor = Actor(obs_dim, act_dim, s.hidden, low, high)
    qf1, qf2 = QNetwork(obs_dim, act_dim, s.hidden), QNetwork(obs_dim, act_dim, s.hidden)
    target_actor = Actor(obs_dim, act_dim, s.hidden, low, high)
    qf1_target, qf2_target = QNetwork(obs_dim, act_dim, s.hidden), QNetwork(obs_dim, act_dim, s.hidden)
    for net, target in ((actor, target_actor), (qf1, qf1_target), (qf2, qf2_target)):
        target.load_state_dict(net.state_dict())
    q_opt = torch.optim.Adam([*qf1.parameters(), *qf2.parameters()], lr=s.lr)
    actor_opt = torch.optim.Adam(actor.parameters(), lr=s.lr)
    act_low, act_high = torch.as_tensor(low, dtype=torch.float32), torch.as_tensor(high, dtype=torch.float32)

    rb = TensorReplay(buffer_size, obs_dim, act_dim)
    for chunk in prefill:
        rb.extend(*chunk)
    clock = clock if clock is not None else {}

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

        if global_step > s.warmup:
            b_obs, b_act, b_next, b_rew, b_done = rb.sample(s.batch_size)
            with torch.no_grad():
                smoothing = (torch.randn_like(b_act) * s.policy_noise).clamp(-s.noise_clip, s.noise_clip)
                next_act = (target_actor(b_next) + smoothing * target_actor.scale).clamp(act_low, act_high)
                next_q = torch.min(qf1_target(b_next, next_act), qf2_target(b_next, next_act))
                target = b_rew + (1.0 - b_done) * s.gamma * next_q
            q_loss = F.mse_loss(qf1(b_obs, b_act), target) + F.mse_loss(qf2(b_obs, b_act), target)
            q_opt.zero_grad()
            q_loss.backward()
            q_opt.step()

            if global_step % s.policy_delay == 0:
                actor_loss = -qf1(b_obs, actor(b_obs)).mean()
                actor_opt.zero_grad()
                actor_loss.backward()
                actor_opt.step()
                _soft_update(actor, target_actor, s.tau)
                _soft_update(qf1, qf1_target, s.tau)
                _soft_update(qf2, qf2_target, s.tau)
    env.close()
