"""TD3 (Fujimoto, van Hoof and Meger 2018) on DDPG's networks, with autograd: the reference
the fused TD3 update (``ddpg.algorithm.fused_td3``) is tested against.

Three changes to DDPG's update (``AgentConfig``): a second critic, both regressed to a target
that takes the smaller of the two target critics' values; noise on the target actor's action
(target policy smoothing); and the actor and the target networks updated once per
``policy_delay`` critic updates, the actor ascending the first critic.
"""

from __future__ import annotations

import copy

import torch

from ddpg.algorithm.agent import DDPGAgent, adam, decayed_groups
from ddpg.algorithm.critic_loss import critic_loss
from ddpg.algorithm.networks import Critic
from ddpg.algorithm.update_stats import UpdateStats
from ddpg.buffers import Batch
from ddpg.configuration.models import AgentConfig


def smoothing_generator(device: torch.device | str = "cpu") -> torch.Generator:
    """The random stream of the target policy smoothing noise, seeded from torch's global
    stream: drawn once, after the networks are built, so it follows the run's seed."""
    seed = int(torch.randint(2**62, (), dtype=torch.int64))
    return torch.Generator(device=device).manual_seed(seed)


def smoothing_noise(shape, config: AgentConfig, generator: torch.Generator) -> torch.Tensor:
    """N(0, policy_noise) clipped to ±noise_clip, in the actor's [-1, 1] action scale."""
    noise = torch.randn(shape, generator=generator, device=generator.device)
    return noise.mul_(config.policy_noise).clamp_(-config.noise_clip, config.noise_clip)


def larger_error(td1: torch.Tensor, td2: torch.Tensor) -> torch.Tensor:
    """Per sample, the TD error of larger magnitude: the one prioritized replay ranks by."""
    return torch.where(td1.abs() >= td2.abs(), td1, td2)


class TD3Agent(DDPGAgent):
    """TD3 with autograd. ``updates`` counts critic updates; the actor and the targets move on
    every ``policy_delay``-th (the second, fourth, ... with the default 2)."""

    def __init__(self, obs_dim: int, act_dim: int, config: AgentConfig, loss: str = "mse"):
        super().__init__(obs_dim, act_dim, config, loss)
        self.critic2 = Critic(obs_dim, act_dim, config.hidden, config.batch_norm, config.critic_action_layer)
        self.critic2_target = copy.deepcopy(self.critic2).requires_grad_(False).eval()
        both = torch.nn.ModuleList([self.critic, self.critic2])
        self.critic_opt = adam(decayed_groups(both, config.critic_weight_decay), config.critic_lr)
        self.smoothing = smoothing_generator()
        self.updates = 0
        self._actor_loss: torch.Tensor | None = None  # the last actor step's

    @torch.no_grad()
    def td_target(self, batch: Batch) -> torch.Tensor:
        """y = r + gamma * min(Q1', Q2')(s', clip(mu'(s') + noise, -1, 1))."""
        noise = smoothing_noise(batch.action.shape, self.config, self.smoothing)
        next_action = (self.actor_target(batch.next_obs) + noise).clamp_(-1.0, 1.0)
        next_q = torch.minimum(self.critic_target(batch.next_obs, next_action),
                               self.critic2_target(batch.next_obs, next_action))
        return batch.reward + self.config.gamma * (1.0 - batch.terminated) * next_q

    def update(self, batch: Batch) -> UpdateStats:
        target = self.td_target(batch)
        q1, q2 = self.critic(batch.obs, batch.action), self.critic2(batch.obs, batch.action)
        td1, td2 = q1 - target, q2 - target
        weights = getattr(batch, "weights", None)
        loss = critic_loss(td1, weights, self.loss) + critic_loss(td2, weights, self.loss)
        self._critic_step(loss)
        self.updates += 1
        if self.updates % self.config.policy_delay == 0:
            self._actor_loss = self._actor_step(batch.obs)
            self._soft_update(self.actor_target, self.actor)
            self._soft_update(self.critic_target, self.critic)
            self._soft_update(self.critic2_target, self.critic2)
        elif self._actor_loss is None:  # no actor step yet: report where it stands
            with self._inference():
                self._actor_loss = -self.critic(batch.obs, self.actor(batch.obs)).mean()
        return UpdateStats(loss.detach(), self._actor_loss, q1.detach().mean(), larger_error(td1, td2).detach())

    def state_dict(self) -> dict:
        return {**super().state_dict(), "critic2": self.critic2.state_dict(),
                "critic2_target": self.critic2_target.state_dict(), "updates": self.updates,
                "smoothing_rng": self.smoothing.get_state(), "last_actor_loss": saved_actor_loss(self._actor_loss)}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.critic2.load_state_dict(state["critic2"])
        self.critic2_target.load_state_dict(state["critic2_target"])
        self.updates = int(state["updates"])
        self.smoothing.set_state(state["smoothing_rng"])
        self._actor_loss = restored_actor_loss(state["last_actor_loss"])

    def is_finite(self) -> bool:
        return super().is_finite() and all(bool(torch.isfinite(p).all()) for p in self.critic2.parameters())



def saved_actor_loss(actor_loss: torch.Tensor | None) -> torch.Tensor:
    """The last actor loss as a checkpoint holds it (NaN: no actor step yet), so a resumed run
    reports the losses an uninterrupted one does."""
    return torch.tensor(float("nan")) if actor_loss is None else actor_loss.detach().cpu().clone()


def restored_actor_loss(saved: torch.Tensor) -> torch.Tensor | None:
    return None if bool(torch.isnan(saved).all()) else saved.clone()
