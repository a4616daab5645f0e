"""Actor and critic MLPs (ReLU hidden layers, optional batch normalization)."""

from __future__ import annotations

import torch
from torch import nn

from ddpg.algorithm.stacked import StackedMLP

# The paper initialises the last layers in [-3e-3, 3e-3] so early outputs are near zero.
_FINAL_INIT = 3e-3


def _mlp(sizes: list[int], batch_norm: bool) -> list[nn.Module]:
    layers: list[nn.Module] = []
    if batch_norm:
        layers.append(nn.BatchNorm1d(sizes[0]))
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
        layers.append(nn.Linear(fan_in, fan_out))
        if batch_norm:
            layers.append(nn.BatchNorm1d(fan_out))
        layers.append(nn.ReLU())
    return layers


def _final(fan_in: int, fan_out: int) -> nn.Linear:
    layer = nn.Linear(fan_in, fan_out)
    nn.init.uniform_(layer.weight, -_FINAL_INIT, _FINAL_INIT)
    nn.init.uniform_(layer.bias, -_FINAL_INIT, _FINAL_INIT)
    return layer


class Actor(nn.Module):
    """mu(s) in [-1, 1]^act_dim; the trainer rescales to the env's bounds."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int], batch_norm: bool = False):
        super().__init__()
        self.net = nn.Sequential(*_mlp([obs_dim, *hidden], batch_norm), _final(hidden[-1], act_dim), nn.Tanh())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)


class Critic(nn.Module):
    """Q(s, a), the action joined to the state at the input (``action_layer`` 1) or to the
    first hidden layer's output (2, the paper's: Q = out(h2([h1(s), a]))). With batch norm
    and layer 2 only the layers before the action are normalized, as in the paper."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int], batch_norm: bool = False,
                 action_layer: int = 1):
        super().__init__()
        if action_layer == 1:
            layers, self._join = _mlp([obs_dim + act_dim, *hidden], batch_norm), 0
        else:
            layers = _mlp([obs_dim, *hidden[:action_layer - 1]], batch_norm)
            self._join = len(layers)  # the module the action joins the input of
            layers += _mlp([hidden[action_layer - 2] + act_dim, *hidden[action_layer - 1:]], False)
        self.net = nn.Sequential(*layers, _final(hidden[-1], 1))

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        x = obs
        for i, layer in enumerate(self.net):
            if i == self._join:
                x = torch.cat([x, action], dim=-1)
            x = layer(x)
        return x.squeeze(-1)


def stacked_networks(obs_dim: int, act_dim: int, configs, device) -> tuple[StackedMLP, StackedMLP]:
    """K actors and critics of ``configs[0]``'s shape as stacks, for the fused update: with TD3,
    two critics each, every member's first critic then every member's second. They are
    initialised through the nn.Modules above, member by member, so a fused run starts from the
    same weights (and consumes the same random numbers) as the autograd reference."""
    hidden, action_layer = configs[0].hidden, configs[0].critic_action_layer
    twins = 2 if configs[0].algorithm == "td3" else 1
    actors, critics = [], [[] for _ in range(twins)]
    for _ in configs:
        actors.append(Actor(obs_dim, act_dim, hidden))
        for row in critics:
            row.append(Critic(obs_dim, act_dim, hidden, action_layer=action_layer))
    actor = StackedMLP.from_modules(actors, tanh=True, device=device)
    critic = StackedMLP.from_modules([c for row in critics for c in row], tanh=False, device=device,
                                     side_layer=action_layer - 1, side_width=act_dim)
    return actor, critic
