"""The DDPG update of ``ddpg.agent`` without autograd, for K agents at once.

Each network's layers are stacked along a leading member dimension (weights ``(K, in, out)``),
so one batched matrix product serves a whole population; a single run is K = 1. Gradients
are written out by hand: the update needs only ten large matrix products (two target
forwards, critic forward and backward, actor forward, critic forward and input-backward,
actor backward), and skips what autograd would add around them: graph bookkeeping, the
critic's weight gradients in the actor step, temporaries. ``tests/test_fused.py`` checks it
against the autograd reference update step for step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from ddpg.agent import UpdateStats
from ddpg.config import AgentConfig
from ddpg.networks import Actor, Critic

_threshold_backward = torch.ops.aten.threshold_backward


class StackedMLP:
    """K MLPs of one shape: ReLU hidden layers, then tanh (actor) or identity (critic)."""

    def __init__(self, modules: list[torch.nn.Module], tanh: bool):
        linears = [[m for m in module.modules() if isinstance(m, torch.nn.Linear)] for module in modules]
        self.weights = [torch.stack([ls[i].weight.detach().t() for ls in linears]).contiguous()
                        for i in range(len(linears[0]))]
        self.biases = [torch.stack([ls[i].bias.detach() for ls in linears]).unsqueeze(1).contiguous()
                       for i in range(len(linears[0]))]
        self.tanh = tanh

    @property
    def params(self) -> list[torch.Tensor]:
        return [*self.weights, *self.biases]

    def forward(self, x: torch.Tensor, keep: bool = False):
        """x: (K, B, in). With ``keep``, also the layer inputs the backward pass needs."""
        inputs = []
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            inputs.append(x)
            x = torch.baddbmm(b, x, w)
            if i < last:
                x.relu_()
        if self.tanh:
            x.tanh_()
        return (x, inputs) if keep else x

    def backward(self, grad_out: torch.Tensor, out: torch.Tensor, inputs: list[torch.Tensor],
                 weight_grads: bool = True):
        """Gradients of a loss whose gradient at the output is ``grad_out``.

        Returns (weight grads, bias grads, input grad); with ``weight_grads=False`` only the
        input gradient is computed (the actor step needs dQ/da, not the critic's weights).
        """
        g = grad_out * (1.0 - out * out) if self.tanh else grad_out
        dw, db = [], []
        for i in range(len(self.weights) - 1, -1, -1):
            x = inputs[i]
            if weight_grads:
                dw.append(torch.bmm(x.transpose(1, 2), g))
                db.append(g.sum(dim=1, keepdim=True))
            if i == 0 and weight_grads:
                return dw[::-1], db[::-1], None
            g = torch.bmm(g, self.weights[i].transpose(1, 2))
            if i > 0:  # through the ReLU whose output was this layer's input
                g = _threshold_backward(g, x, 0)
        return dw[::-1], db[::-1], g

    def member(self, k: int) -> "StackedMLP":
        """Member k alone, as views: it sees every update of the stack."""
        view = object.__new__(StackedMLP)
        view.weights = [w[k:k + 1] for w in self.weights]
        view.biases = [b[k:k + 1] for b in self.biases]
        view.tanh = self.tanh
        return view

    @classmethod
    def concat(cls, parts: list["StackedMLP"]) -> "StackedMLP":
        stack = object.__new__(StackedMLP)
        stack.weights = [torch.cat(ws).contiguous() for ws in zip(*(p.weights for p in parts))]
        stack.biases = [torch.cat(bs).contiguous() for bs in zip(*(p.biases for p in parts))]
        stack.tanh = parts[0].tanh
        return stack

    def clone(self) -> "StackedMLP":
        twin = object.__new__(StackedMLP)
        twin.weights = [w.clone() for w in self.weights]
        twin.biases = [b.clone() for b in self.biases]
        twin.tanh = self.tanh
        return twin

    def member_state_dict(self, k: int) -> dict[str, torch.Tensor]:
        """Member k in ``nn.Sequential`` layout (``net.{2i}.weight``), as ``ddpg.networks`` saves."""
        state = {}
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            state[f"net.{2 * i}.weight"] = w[k].t().clone()
            state[f"net.{2 * i}.bias"] = b[k, 0].clone()
        return state

    def load_member_state_dict(self, k: int, state: dict[str, torch.Tensor]) -> None:
        expected = {f"net.{2 * i}.{part}" for i in range(len(self.weights)) for part in ("weight", "bias")}
        if set(state) != expected:
            raise ValueError(f"network weights with keys {sorted(state)}; expected {sorted(expected)}")
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            weight, bias = state[f"net.{2 * i}.weight"], state[f"net.{2 * i}.bias"]
            if weight.shape != w[k].t().shape or bias.shape != b[k, 0].shape:
                raise ValueError(f"layer {i} weights of shape {tuple(weight.shape)}; expected {tuple(w[k].t().shape)}")
            w[k].copy_(weight.t())
            b[k, 0].copy_(bias)


class StackedAdam:
    """Adam over stacked parameters. With one learning rate for all members it is torch's
    fused Adam (one kernel per tensor); otherwise the same arithmetic with a per-member lr."""

    def __init__(self, params: list[torch.Tensor], lr: list[float], betas=(0.9, 0.999), eps=1e-8):
        self.params, self.betas, self.eps = params, betas, eps
        self.torch_adam = None
        if len(set(lr)) == 1:
            try:
                self.torch_adam = torch.optim.Adam(params, lr=lr[0], betas=betas, eps=eps, fused=True)
            except (RuntimeError, TypeError):
                self.torch_adam = torch.optim.Adam(params, lr=lr[0], betas=betas, eps=eps, foreach=True)
        self.lr = torch.tensor(lr).view(-1, 1, 1)
        self.m = [torch.zeros_like(p) for p in params]
        self.v = [torch.zeros_like(p) for p in params]
        self.steps = 0
        if self.torch_adam is not None:  # torch keeps its moments in its own state: share them
            for p, m, v in zip(params, self.m, self.v):
                self.torch_adam.state[p] = {"step": torch.tensor(0.0), "exp_avg": m, "exp_avg_sq": v}

    def step(self, grads: list[torch.Tensor]) -> None:
        self.steps += 1
        if self.torch_adam is not None:
            for p, g in zip(self.params, grads):
                p.grad = g
            self.torch_adam.step()
            return
        b1, b2 = self.betas
        torch._foreach_lerp_(self.m, grads, 1.0 - b1)
        torch._foreach_mul_(self.v, b2)
        torch._foreach_addcmul_(self.v, grads, grads, 1.0 - b2)
        denom = torch._foreach_sqrt(self.v)
        torch._foreach_div_(denom, math.sqrt(1.0 - b2**self.steps))
        torch._foreach_add_(denom, self.eps)
        updates = torch._foreach_div(self.m, denom)
        scale = self.lr / (1.0 - b1**self.steps)
        for p, update in zip(self.params, updates):
            p.sub_(update.mul_(scale))

    def member_state_dict(self, k: int) -> dict:
        return {"steps": self.steps, "m": [m[k].clone() for m in self.m], "v": [v[k].clone() for v in self.v]}

    def load_member_state_dict(self, k: int, state: dict) -> None:
        if len(state["m"]) != len(self.m) or len(state["v"]) != len(self.v):
            raise ValueError("optimizer state for another network shape")
        for dst, src in zip(self.m + self.v, list(state["m"]) + list(state["v"])):
            if src.shape != dst[k].shape:
                raise ValueError(f"optimizer state of shape {tuple(src.shape)}; expected {tuple(dst[k].shape)}")
            dst[k].copy_(src)
        self.steps = int(state["steps"])
        if self.torch_adam is not None:
            for p in self.params:
                self.torch_adam.state[p]["step"].fill_(self.steps)


@dataclass
class FusedStats:
    """Per member: losses and mean Q (K,), TD errors (K, B)."""

    critic_loss: torch.Tensor
    actor_loss: torch.Tensor
    mean_q: torch.Tensor
    td_errors: torch.Tensor


class FusedDDPG:
    """K DDPG agents of one network shape, updated together. Build with ``configs`` of
    equal ``hidden``; learning rates, gamma and tau may differ per member."""

    def __init__(self, obs_dim: int, act_dim: int, configs: list[AgentConfig], *,
                 actor: StackedMLP | None = None, critic: StackedMLP | None = None):
        hidden = configs[0].hidden
        if any(c.hidden != hidden for c in configs) or any(c.batch_norm for c in configs):
            raise ValueError("fused agents need one network shape and no batch normalization")
        self.configs, self.obs_dim, self.act_dim = configs, obs_dim, act_dim
        if actor is None or critic is None:
            # Initialise through the nn.Modules so a fused run starts from the same weights
            # (and consumes the same random numbers) as the autograd reference.
            modules = [(Actor(obs_dim, act_dim, hidden), Critic(obs_dim, act_dim, hidden)) for _ in configs]
            actor = StackedMLP([a for a, _ in modules], tanh=True)
            critic = StackedMLP([c for _, c in modules], tanh=False)
        self.actor, self.critic = actor, critic
        self.target_networks = all(c.target_networks for c in configs)
        if not self.target_networks and any(c.target_networks for c in configs):
            raise ValueError("fused agents need target networks on for all members or none")
        self.actor_target = self.actor.clone() if self.target_networks else self.actor
        self.critic_target = self.critic.clone() if self.target_networks else self.critic
        self.gamma = torch.tensor([c.gamma for c in configs], dtype=torch.float32).view(-1, 1)
        self.tau = [c.tau for c in configs]
        self.actor_opt = StackedAdam(self.actor.params, [c.actor_lr for c in configs])
        self.critic_opt = StackedAdam(self.critic.params, [c.critic_lr for c in configs])

    @classmethod
    def concat(cls, parts: list["FusedDDPG"]) -> "FusedDDPG":
        """One population of the given (fresh, never updated) agents, in order."""
        configs = [c for p in parts for c in p.configs]
        return cls(parts[0].obs_dim, parts[0].act_dim, configs,
                   actor=StackedMLP.concat([p.actor for p in parts]),
                   critic=StackedMLP.concat([p.critic for p in parts]))

    @property
    def members(self) -> int:
        return len(self.configs)

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """mu(s) for one state per member: obs (K, obs_dim) -> (K, act_dim)."""
        x = torch.as_tensor(obs, dtype=torch.float32).view(self.members, 1, self.obs_dim)
        return self.actor.forward(x).view(self.members, self.act_dim).numpy()

    @torch.no_grad()
    def q_values(self, obs: torch.Tensor) -> torch.Tensor:
        """Q(s, mu(s)) for states (K, N, obs_dim)."""
        return self.critic.forward(torch.cat([obs, self.actor.forward(obs)], dim=-1)).squeeze(-1)

    @torch.no_grad()
    def td_target(self, next_obs, reward, terminated) -> torch.Tensor:
        next_q = self.critic_target.forward(torch.cat([next_obs, self.actor_target.forward(next_obs)], -1))
        return reward + self.gamma * (1.0 - terminated) * next_q.squeeze(-1)

    @torch.no_grad()
    def update(self, obs, action, reward, next_obs, terminated, weights=None) -> FusedStats:
        """One update of every member from stacked batches: obs (K, B, obs_dim), reward (K, B).
        ``weights`` (K, B): importance weights on the critic loss (prioritized replay)."""
        batch = obs.shape[1]
        target = self.td_target(next_obs, reward, terminated)

        q, inputs = self.critic.forward(torch.cat([obs, action], dim=-1), keep=True)
        td = q.squeeze(-1) - target
        weighted = td if weights is None else td * weights
        critic_loss = (weighted * td).mean(dim=1)
        dw, db, _ = self.critic.backward((weighted * (2.0 / batch)).unsqueeze(-1), q, inputs)
        self.critic_opt.step([*dw, *db])

        mu, actor_inputs = self.actor.forward(obs, keep=True)
        q_pi, critic_inputs = self.critic.forward(torch.cat([obs, mu], dim=-1), keep=True)
        grad_q = torch.full_like(q_pi, -1.0 / batch)
        _, _, grad_x = self.critic.backward(grad_q, q_pi, critic_inputs, weight_grads=False)
        dw, db, _ = self.actor.backward(grad_x[..., self.obs_dim:], mu, actor_inputs)
        self.actor_opt.step([*dw, *db])

        if self.target_networks:
            self._soft_update(self.actor_target, self.actor)
            self._soft_update(self.critic_target, self.critic)
        return FusedStats(critic_loss, -q_pi.mean(dim=(1, 2)), q.mean(dim=(1, 2)), td)

    def _soft_update(self, target: StackedMLP, online: StackedMLP) -> None:
        if len(set(self.tau)) == 1:
            torch._foreach_lerp_(target.params, online.params, self.tau[0])
            return
        tau = torch.tensor(self.tau).view(-1, 1, 1)
        for t, o in zip(target.params, online.params):
            t.lerp_(o, tau)

    def is_finite(self) -> bool:
        return all(bool(torch.isfinite(p).all()) for p in (*self.actor.params, *self.critic.params))

    # -- one member in the layout of ddpg.agent.DDPGAgent.state_dict ----------------------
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


class FusedAgent:
    """One agent on the fused path, with ``ddpg.agent.DDPGAgent``'s interface."""

    def __init__(self, obs_dim: int, act_dim: int, config: AgentConfig):
        self.config = config
        self.fused = FusedDDPG(obs_dim, act_dim, [config])

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.fused.act(obs[None])[0]

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        return self.fused.q_values(torch.as_tensor(obs, dtype=torch.float32)[None])[0].numpy()

    def td_target(self, batch) -> torch.Tensor:
        return self.fused.td_target(batch.next_obs[None], batch.reward[None], batch.terminated[None])[0]

    def update(self, batch) -> UpdateStats:
        weights = getattr(batch, "weights", None)
        stats = self.fused.update(
            batch.obs[None], batch.action[None], batch.reward[None], batch.next_obs[None],
            batch.terminated[None], None if weights is None else weights[None],
        )
        return UpdateStats(stats.critic_loss[0], stats.actor_loss[0], stats.mean_q[0], stats.td_errors[0])

    def is_finite(self) -> bool:
        return self.fused.is_finite()

    def state_dict(self) -> dict:
        return self.fused.member_state_dict(0)

    def load_state_dict(self, state: dict) -> None:
        self.fused.load_member_state_dict(0, state)
