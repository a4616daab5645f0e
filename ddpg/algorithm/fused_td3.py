"""TD3's update (``ddpg.algorithm.td3``) on the fused path, for K agents at once.

Both critics of every member live in one stack (first critics, then second critics), so the
twin critics' forward and backward passes are single batched products over 2K members; the
actor ascends the first critics alone, through a view of them. ``tests/test_fused.py``
checks it against ``TD3Agent`` step for step.
"""

from __future__ import annotations

import torch

from ddpg.algorithm.fused import FusedDDPG
from ddpg.algorithm.stacked import StackedMLP
from ddpg.algorithm.td3 import larger_error, restored_actor_loss, saved_actor_loss, smoothing_noise
from ddpg.algorithm.update_stats import UpdateStats
from ddpg.configuration.models import AgentConfig


def _twice(x: torch.Tensor) -> torch.Tensor:
    """Member rows (K, ...) for both critic rows (2K, ...)."""
    return torch.cat([x, x])


class FusedTD3(FusedDDPG):
    """K TD3 agents of one network shape and one ``policy_delay``, updated together;
    ``smoothing``: each member's target-smoothing noise stream."""

    critics_per_member = 2

    def __init__(self, obs_dim: int, act_dim: int, configs: list[AgentConfig], actor: StackedMLP,
                 critic: StackedMLP, bf16_hidden: bool, losses: list[str] | None,
                 smoothing: list[torch.Generator]):
        delays = {c.policy_delay for c in configs}
        if len(delays) > 1:
            raise ValueError("fused TD3 agents need one agent.policy_delay")
        super().__init__(obs_dim, act_dim, configs, actor, critic, bf16_hidden, losses)
        self.policy_delay = delays.pop()
        self.first_critics = self.critic.members_between(0, self.members)
        self.smoothing = smoothing
        self.updates = 0
        self._actor_loss: torch.Tensor | None = None  # (K,), the last actor step's

    @classmethod
    def _concat_extras(cls, parts: list["FusedTD3"]) -> tuple:
        return ([g for p in parts for g in p.smoothing],)

    @torch.no_grad()
    def q_values(self, obs: torch.Tensor) -> torch.Tensor:
        """Q1(s, mu(s)), the first critic's, for states (K, N, obs_dim), on the CPU."""
        obs = obs.to(self.device)
        return self.first_critics.forward(obs, self.actor.forward(obs)).squeeze(-1).cpu()

    @torch.no_grad()
    def td_target(self, next_obs, reward, terminated) -> torch.Tensor:
        shape = (next_obs.shape[1], self.act_dim)
        noise = torch.stack([smoothing_noise(shape, c, g) for c, g in zip(self.configs, self.smoothing)])
        next_action = (self.actor_target.forward(next_obs) + noise).clamp_(-1.0, 1.0)
        q = self.critic_target.forward(_twice(next_obs), _twice(next_action)).squeeze(-1)
        k = self.members
        return reward + self.gamma * (1.0 - terminated) * torch.minimum(q[:k], q[k:])

    @torch.no_grad()
    def update(self, obs, action, reward, next_obs, terminated, weights=None) -> UpdateStats:
        obs, action, reward, next_obs, terminated, weights = self._on_device(
            obs, action, reward, next_obs, terminated, weights)
        target = self.td_target(next_obs, reward, terminated)
        q, td, critic_loss = self._critic_step(_twice(obs), _twice(action), _twice(target),
                                               None if weights is None else _twice(weights))
        self.updates += 1
        if self.updates % self.policy_delay == 0:
            self._actor_loss = self._actor_step(obs, self.first_critics)
            self._soft_update_targets()
        elif self._actor_loss is None:  # no actor step yet: report where it stands
            self._actor_loss = -self.first_critics.forward(obs, self.actor.forward(obs)).mean(dim=(1, 2))
        k = self.members
        return UpdateStats(critic_loss[:k] + critic_loss[k:], self._actor_loss, q[:k].mean(dim=(1, 2)),
                           larger_error(td[:k], td[k:]))

    def member_state_dict(self, k: int) -> dict:
        second = self.members + k
        return {**super().member_state_dict(k), "critic2": self.critic.member_state_dict(second),
                "critic2_opt": self.critic_opt.member_state_dict(second),
                "critic2_target": self.critic_target.member_state_dict(second), "updates": self.updates,
                "smoothing_rng": self.smoothing[k].get_state(),
                "last_actor_loss": saved_actor_loss(None if self._actor_loss is None else self._actor_loss[k])}

    def load_member_state_dict(self, k: int, state: dict) -> None:
        super().load_member_state_dict(k, state)
        second = self.members + k
        self.critic.load_member_state_dict(second, state["critic2"])
        self.critic_opt.load_member_state_dict(second, state["critic2_opt"])
        self.critic_target.load_member_state_dict(second, state["critic2_target"])
        self.updates = int(state["updates"])
        self.smoothing[k].set_state(state["smoothing_rng"])
        loss = restored_actor_loss(state["last_actor_loss"])
        if loss is None:
            self._actor_loss = None
            return
        if self._actor_loss is None:
            self._actor_loss = torch.zeros(self.members, device=self.device)
        self._actor_loss[k] = loss.to(self.device)
