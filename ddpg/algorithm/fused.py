"""The DDPG update of ``ddpg.algorithm.agent`` without autograd, for K agents at once.

Each network's layers are stacked along a leading member dimension (weights ``(K, in, out)``),
so one batched matrix product serves a whole population; a single run is K = 1. Gradients
are written out by hand: the update needs only ten large matrix products (two target
forwards, critic forward and backward, actor forward, critic forward and input-backward,
actor backward), and skips what autograd would add around them: graph bookkeeping, the
critic's weight gradients in the actor step, temporaries. ``tests/test_fused.py`` checks it
against the autograd reference update step for step.
"""

from __future__ import annotations

import numpy as np
import torch

from ddpg.algorithm.critic_loss import loss_and_gradient
from ddpg.algorithm.device import resolve_bf16
from ddpg.algorithm.stacked import StackedAdam, StackedMLP
from ddpg.algorithm.update_stats import UpdateStats
from ddpg.configuration.models import AgentConfig


def check_fusable(configs: list[AgentConfig]) -> None:
    """ValueError unless ``configs`` can share one fused update: one network shape and
    algorithm, no batch norm."""
    first = configs[0]
    if (any((c.hidden, c.critic_action_layer, c.algorithm) != (first.hidden, first.critic_action_layer,
                                                                first.algorithm) for c in configs)
            or any(c.batch_norm for c in configs)):
        raise ValueError("fused agents need one network shape, one algorithm and no batch normalization")


class StackedPolicy:
    """Actor and critic stacks, for acting and for Q-values: a population member's view."""

    def __init__(self, obs_dim: int, act_dim: int, actor: StackedMLP, critic: StackedMLP):
        self.obs_dim, self.act_dim, self.actor, self.critic = obs_dim, act_dim, actor, critic
        self.device = actor.weights[0].device

    @property
    def members(self) -> int:
        return self.actor.members

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """mu(s) for one state per member: obs (K, obs_dim) -> (K, act_dim)."""
        x = torch.as_tensor(obs, dtype=torch.float32).to(self.device).view(self.members, 1, self.obs_dim)
        return self.actor.forward(x).view(self.members, self.act_dim).cpu().numpy()

    @torch.no_grad()
    def q_values(self, obs: torch.Tensor) -> torch.Tensor:
        """Q(s, mu(s)) for states (K, N, obs_dim), on the CPU."""
        obs = obs.to(self.device)
        return self.critic.forward(obs, self.actor.forward(obs)).squeeze(-1).cpu()

    def is_finite(self) -> bool:
        return self.actor.is_finite() and self.critic.is_finite()


def huber_rows(losses: list[str], device) -> bool | torch.Tensor:
    """``loss_and_gradient``'s ``huber`` for rows with these losses: one bool when they agree."""
    if len(set(losses)) == 1:
        return losses[0] == "huber"
    return torch.tensor([loss == "huber" for loss in losses], device=device).view(-1, 1)


class FusedDDPG(StackedPolicy):
    """K DDPG agents of one network shape (``check_fusable``), updated together: built by
    ``ddpg.algorithm.build.make_fused``. Learning rates, the critic's weight decay, gamma and
    tau may differ per member, and so may the critic's loss (``losses``, "mse" or "huber"
    each; default all "mse").

    ``critics_per_member`` critics each (TD3 has two): the critic stack holds every member's
    first critic, then every member's second, so member k's are rows k and K + k."""

    critics_per_member = 1

    def __init__(self, obs_dim: int, act_dim: int, configs: list[AgentConfig], actor: StackedMLP,
                 critic: StackedMLP, bf16_hidden: bool, losses: list[str] | None = None):
        check_fusable(configs)
        actor.bf16_hidden = critic.bf16_hidden = bf16_hidden
        super().__init__(obs_dim, act_dim, actor, critic)
        self.configs = configs
        self.losses = list(losses) if losses is not None else ["mse"] * len(configs)
        critic_configs = configs * self.critics_per_member
        self._huber = huber_rows(self.losses * self.critics_per_member, self.device)
        self.target_networks = all(c.target_networks for c in configs)
        if not self.target_networks and any(c.target_networks for c in configs):
            raise ValueError("fused agents need target networks on for all members or none")
        self.actor_target = self.actor.clone() if self.target_networks else self.actor
        self.critic_target = self.critic.clone() if self.target_networks else self.critic
        self.gamma = torch.tensor([c.gamma for c in configs], dtype=torch.float32, device=self.device).view(-1, 1)
        self.actor_tau, self.critic_tau = (
            taus[0] if len(set(taus)) == 1 else net.per_member(torch.tensor(taus))
            for net, taus in ((actor, [c.tau for c in configs]), (critic, [c.tau for c in critic_configs])))
        self.actor_opt = StackedAdam(self.actor, [c.actor_lr for c in configs])
        self.critic_opt = StackedAdam(self.critic, [c.critic_lr for c in critic_configs],
                                      [c.critic_weight_decay for c in critic_configs])
        self._actor_grad = torch.empty_like(self.actor.flat)
        self._critic_grad = torch.empty_like(self.critic.flat)

    @classmethod
    def concat(cls, parts: list["FusedDDPG"]) -> "FusedDDPG":
        """One population of the given (fresh, never updated) agents, in order."""
        configs = [c for p in parts for c in p.configs]
        return cls(parts[0].obs_dim, parts[0].act_dim, configs, StackedMLP.concat([p.actor for p in parts]),
                   concat_critics(parts), resolve_bf16(configs), [loss for p in parts for loss in p.losses],
                   *cls._concat_extras(parts))

    @classmethod
    def _concat_extras(cls, parts: list["FusedDDPG"]) -> tuple:
        """What a subclass's constructor takes beyond this one's, joined from ``parts``."""
        return ()

    def member(self, k: int) -> StackedPolicy:
        return StackedPolicy(self.obs_dim, self.act_dim, self.actor.member(k), self.critic.member(k))

    @torch.no_grad()
    def td_target(self, next_obs, reward, terminated) -> torch.Tensor:
        next_q = self.critic_target.forward(next_obs, self.actor_target.forward(next_obs))
        return reward + self.gamma * (1.0 - terminated) * next_q.squeeze(-1)

    @torch.no_grad()
    def update(self, obs, action, reward, next_obs, terminated, weights=None) -> UpdateStats:
        """One update of every member from stacked batches: obs (K, B, obs_dim), reward (K, B).
        ``weights`` (K, B): importance weights on the critic loss (prioritized replay).
        Batches may come from the CPU; the returned stats, per member, stay on the agent's device."""
        obs, action, reward, next_obs, terminated, weights = self._on_device(
            obs, action, reward, next_obs, terminated, weights)
        target = self.td_target(next_obs, reward, terminated)
        q, td, critic_loss = self._critic_step(obs, action, target, weights)
        actor_loss = self._actor_step(obs, self.critic)
        if self.target_networks:
            self._soft_update_targets()
        return UpdateStats(critic_loss, actor_loss, q.mean(dim=(1, 2)), td)

    def _on_device(self, *batch):
        """The batch's tensors on the agent's device (None stays None)."""
        if batch[0].device == self.device:
            return batch
        return tuple(None if t is None else t.to(self.device, non_blocking=True) for t in batch)

    def _critic_step(self, obs, action, target, weights):
        """Regress every critic row to ``target`` (rows, B); returns Q, the TD errors and the loss."""
        q, inputs = self.critic.forward(obs, action, keep=True)
        td = q.squeeze(-1) - target
        critic_loss, grad = loss_and_gradient(td, weights, self._huber)
        self.critic.backward(grad.unsqueeze(-1), q, inputs, self._critic_grad)
        self.critic_opt.step(self._critic_grad)
        return q, td, critic_loss

    def _actor_step(self, obs, critic: StackedMLP) -> torch.Tensor:
        """One ascent step of every actor on ``critic``'s Q(s, mu(s)); returns -Q's mean per member."""
        mu, actor_inputs = self.actor.forward(obs, keep=True)
        q_pi, critic_inputs = critic.forward(obs, mu, keep=True)
        grad_q = torch.full_like(q_pi, -1.0 / obs.shape[1])
        grad_a = critic.backward(grad_q, q_pi, critic_inputs)
        self.actor.backward(grad_a, mu, actor_inputs, self._actor_grad)
        self.actor_opt.step(self._actor_grad)
        return -q_pi.mean(dim=(1, 2))

    def _soft_update_targets(self) -> None:
        self.actor_target.flat.lerp_(self.actor.flat, self.actor_tau)
        self.critic_target.flat.lerp_(self.critic.flat, self.critic_tau)

    # -- one member in the layout of ddpg.algorithm.agent.DDPGAgent.state_dict ----------------------
    def member_state_dict(self, k: int) -> dict:
        state = {"actor": self.actor.member_state_dict(k), "critic": self.critic.member_state_dict(k),
                 "actor_opt": self.actor_opt.member_state_dict(k),
                 "critic_opt": self.critic_opt.member_state_dict(k)}
        if self.target_networks:
            state["actor_target"] = self.actor_target.member_state_dict(k)
            state["critic_target"] = self.critic_target.member_state_dict(k)
        return state

    def load_member_state_dict(self, k: int, state: dict) -> None:
        self.actor.load_member_state_dict(k, state["actor"])
        self.critic.load_member_state_dict(k, state["critic"])
        self.actor_opt.load_member_state_dict(k, state["actor_opt"])
        self.critic_opt.load_member_state_dict(k, state["critic_opt"])
        if self.target_networks:
            self.actor_target.load_member_state_dict(k, state["actor_target"])
            self.critic_target.load_member_state_dict(k, state["critic_target"])


def concat_critics(parts: list[FusedDDPG]) -> StackedMLP:
    """The parts' critic stacks as one, in ``FusedDDPG``'s layout: every first critic, then
    every second."""
    per = parts[0].critics_per_member
    rows = [p.critic.members_between(j * p.members, (j + 1) * p.members) for j in range(per) for p in parts]
    return StackedMLP.concat(rows)


class MemberAgent:
    """Member k of a ``FusedDDPG``, with the single agent's interface for acting, evaluating
    and checkpoints; whoever owns the ``FusedDDPG`` updates it (``ddpg.run.population``)."""

    def __init__(self, fused: FusedDDPG, k: int = 0):
        self.fused, self.k = fused, k
        self.policy = fused if fused.members == 1 else fused.member(k)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.policy.act(obs[None])[0]

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        return self.policy.q_values(torch.as_tensor(obs, dtype=torch.float32)[None])[0].numpy()

    def is_finite(self) -> bool:
        return self.policy.is_finite()

    def state_dict(self) -> dict:
        return self.fused.member_state_dict(self.k)

    def actor_state_dict(self) -> dict[str, torch.Tensor]:
        """The actor alone, in ``ddpg.algorithm.networks.Actor``'s layout (a policy file)."""
        return self.fused.actor.member_state_dict(self.k)

    def load_state_dict(self, state: dict) -> None:
        self.fused.load_member_state_dict(self.k, state)


class FusedAgent(MemberAgent):
    """One agent on the fused path, with ``ddpg.algorithm.agent.DDPGAgent``'s interface: the only
    member of its own ``FusedDDPG``, which it updates itself."""

    def __init__(self, fused: FusedDDPG):
        super().__init__(fused)
        (self.config,) = fused.configs

    def td_target(self, batch) -> torch.Tensor:
        return self.fused.td_target(batch.next_obs[None], batch.reward[None], batch.terminated[None])[0]

    def update(self, batch) -> UpdateStats:
        weights = getattr(batch, "weights", None)
        return self.fused.update(
            batch.obs[None], batch.action[None], batch.reward[None], batch.next_obs[None],
            batch.terminated[None], None if weights is None else weights[None],
        ).member(0)
