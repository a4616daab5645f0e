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

from collections.abc import Iterable

import torch
import torch.nn.functional as F

from bench.cleanrl_ddpg import Actor, QNetwork, collect, filled_replay, seeded_env, soft_update
from bench.settings import Settings


def train(env_id: str, s: Settings, buffer_size: int, total_steps: int, *, seed: int = 0,
          prefill: Iterable[tuple] = (), clock: dict[int, tuple] | None = None) -> None:
    """Train for ``total_steps`` env steps; ``clock[step]`` gets (wall, CPU) time once env step
    ``step`` is taken and before its update, for every ``step`` already a key of ``clock``."""
    env, rng, (obs_dim, act_dim, low, high) = seeded_env(env_id, seed)

    actor = Actor(obs_dim, act_dim, s.hidden, low, high)
    qf1, qf2 = QNetwork(obs_dim, act_dim, s.hidden), QNetwork(obs_dim, act_dim, s.hidden)
    target_actor = Actor(obs_dim, act_dim, s.hidden, low, high)
    qf1_target, qf2_target = QNetwork(obs_dim, act_dim, s.hidden), QNetwork(obs_dim, act_dim, s.hidden)
    for net, target in ((actor, target_actor), (qf1, qf1_target), (qf2, qf2_target)):
        target.load_state_dict(net.state_dict())
    q_opt = torch.optim.Adam([*qf1.parameters(), *qf2.parameters()], lr=s.lr)
    actor_opt = torch.optim.Adam(actor.parameters(), lr=s.lr)
    act_low, act_high = torch.as_tensor(low, dtype=torch.float32), torch.as_tensor(high, dtype=torch.float32)
    rb = filled_replay(buffer_size, obs_dim, act_dim, prefill)

    for global_step in collect(env, actor, rng, s, rb, total_steps, seed, clock if clock is not None else {}):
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
                soft_update(actor, target_actor, s.tau)
                soft_update(qf1, qf1_target, s.tau)
                soft_update(qf2, qf2_target, s.tau)
    env.close()
