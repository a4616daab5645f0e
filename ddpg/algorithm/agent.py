"""The DDPG update of Algorithm 1: critic regression to a bootstrapped target, actor ascent
on Q(s, mu(s)), and soft target updates."""

from __future__ import annotations

import copy
from contextlib import contextmanager

import numpy as np
import torch

from ddpg.algorithm.critic_loss import critic_loss
from ddpg.algorithm.networks import Actor, Critic
from ddpg.algorithm.update_stats import UpdateStats
from ddpg.buffers import Batch
from ddpg.configuration.models import AgentConfig


def adam(params, lr: float) -> torch.optim.Adam:
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError):  # fused kernels missing for this device or build
        return torch.optim.Adam(params, lr=lr, foreach=True)


def decayed_groups(module: torch.nn.Module, weight_decay: float):
    """The parameters, as Adam's groups: the Linear layers' weights decayed, the rest (biases,
    batch-norm scales and shifts) not. One plain group without decay, as before the option
    existed, so the optimizer state of older checkpoints still loads."""
    if not weight_decay:
        return list(module.parameters())
    weights = [m.weight for m in module.modules() if isinstance(m, torch.nn.Linear)]
    chosen = {id(w) for w in weights}
    rest = [p for p in module.parameters() if id(p) not in chosen]
    return [{"params": weights, "weight_decay": weight_decay}, {"params": rest, "weight_decay": 0.0}]


class DDPGAgent:
    """The reference implementation: readable, autograd, every ablation. ``loss``: the
    critic's, "mse" or "huber" (``ddpg.algorithm.critic_loss``), as the run's strategy says."""

    def __init__(self, obs_dim: int, act_dim: int, config: AgentConfig, loss: str = "mse"):
        self.config, self.loss = config, loss
        self.actor = Actor(obs_dim, act_dim, config.hidden, config.batch_norm)
        self.critic = Critic(obs_dim, act_dim, config.hidden, config.batch_norm, config.critic_action_layer)
        if config.target_networks:
            self.actor_target = copy.deepcopy(self.actor).requires_grad_(False).eval()
            self.critic_target = copy.deepcopy(self.critic).requires_grad_(False).eval()
        else:  # the ablation of Figure 2: bootstrap from the networks being trained
            self.actor_target, self.critic_target = self.actor, self.critic
        self.actor_opt = adam(self.actor.parameters(), config.actor_lr)
        self.critic_opt = adam(decayed_groups(self.critic, config.critic_weight_decay), config.critic_lr)
        self._critic_params = list(self.critic.parameters())

    @contextmanager
    def _inference(self):
        """Batch norm must use its running statistics when acting on single states."""
        if not self.config.batch_norm:
            with torch.no_grad():
                yield
            return
        self.actor.eval(), self.critic.eval()
        try:
            with torch.no_grad():
                yield
        finally:
            self.actor.train(), self.critic.train()

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic policy mu(s), in [-1, 1]."""
        with self._inference():
            action = self.actor(torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0))
        return action.squeeze(0).numpy()

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q(s, mu(s)) for a stack of states: the critic's own value estimate."""
        with self._inference():
            states = torch.as_tensor(obs, dtype=torch.float32)
            q = self.critic(states, self.actor(states))
        return q.numpy()

    @torch.no_grad()
    def td_target(self, batch: Batch) -> torch.Tensor:
        """y = r + gamma * Q'(s', mu'(s')); only true terminals stop the bootstrap, so a
        time-limit truncation (stored as not terminated) still bootstraps."""
        next_q = self.critic_target(batch.next_obs, self.actor_target(batch.next_obs))
        return batch.reward + self.config.gamma * (1.0 - batch.terminated) * next_q

    def update(self, batch: Batch) -> UpdateStats:
        target = self.td_target(batch)
        q = self.critic(batch.obs, batch.action)
        td = q - target
        loss = critic_loss(td, getattr(batch, "weights", None), self.loss)  # importance weights (PER) or None
        self._critic_step(loss)
        actor_loss = self._actor_step(batch.obs)
        if self.config.target_networks:
            self._soft_update(self.actor_target, self.actor)
            self._soft_update(self.critic_target, self.critic)
        return UpdateStats(loss.detach(), actor_loss, q.detach().mean(), td.detach())

    def _critic_step(self, loss: torch.Tensor) -> None:
        self.critic_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_opt.step()

    def _actor_step(self, obs: torch.Tensor) -> torch.Tensor:
        """One ascent step of the actor on Q(s, mu(s)); returns its loss, -Q's mean."""
        # The actor step needs dQ/da only: freezing the critic skips its weight gradients.
        for p in self._critic_params:
            p.requires_grad_(False)
        actor_loss = -self.critic(obs, self.actor(obs)).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        for p in self._critic_params:
            p.requires_grad_(True)
        return actor_loss.detach()

    def state_dict(self) -> dict:
        state = {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                 "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict()}
        if self.config.target_networks:
            state["actor_target"] = self.actor_target.state_dict()
            state["critic_target"] = self.critic_target.state_dict()
        return state

    def is_finite(self) -> bool:
        return all(bool(torch.isfinite(p).all()) for p in (*self.actor.parameters(), *self.critic.parameters()))

    def actor_state_dict(self) -> dict[str, torch.Tensor]:
        """The actor alone, as ``ddpg.algorithm.networks.Actor`` loads it (a policy file)."""
        return {k: v.detach().clone() for k, v in self.actor.state_dict().items()}

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        if self.config.target_networks:
            self.actor_target.load_state_dict(state["actor_target"])
            self.critic_target.load_state_dict(state["critic_target"])

    @torch.no_grad()
    def _soft_update(self, target: torch.nn.Module, online: torch.nn.Module) -> None:
        """theta' <- tau * theta + (1 - tau) * theta'; batch-norm statistics are copied."""
        torch._foreach_lerp_(list(target.parameters()), list(online.parameters()), self.config.tau)
        for t, o in zip(target.buffers(), online.buffers()):
            t.copy_(o)
