"""The critic's loss on its TD errors: squared, as DDPG and TD3 have it, or Huber with κ = 1,
which LAP's prioritized sampling implies (Fujimoto, Meger and Precup 2020). A run's strategy
says which (``StrategyModel.critic_loss``); the agent never chooses it.

Huber here is the usual one, ½δ² for |δ| ≤ 1 and |δ| − ½ beyond. LAP's own code drops the
½ beyond 1; the gradients, all that training sees, are the same: δ clipped to ±1.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

LOSSES = ("mse", "huber")


def critic_loss(td: torch.Tensor, weights: torch.Tensor | None, kind: str) -> torch.Tensor:
    """The mean loss of TD errors ``td`` (B,), each weighted (importance weights) where
    ``weights`` is given: autograd's form, for ``ddpg.algorithm.agent``."""
    if kind == "mse":
        per_sample = td * td
    elif kind == "huber":
        per_sample = F.huber_loss(td, torch.zeros_like(td), reduction="none", delta=1.0)
    else:
        raise ValueError(f"critic loss {kind!r} is not one of {LOSSES}")
    return per_sample.mean() if weights is None else (weights * per_sample).mean()


def loss_and_gradient(td: torch.Tensor, weights: torch.Tensor | None,
                      huber: bool | torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-row mean losses (M,) of TD errors ``td`` (M, B) and their gradient with respect to
    ``td``: the fused update's form. ``huber``: True or False for every row, or a (M, 1) bool
    tensor saying which rows' loss is Huber's."""
    batch = td.shape[1]
    weighted = td if weights is None else td * weights
    if huber is False:
        return (weighted * td).mean(dim=1), weighted * (2.0 / batch)
    size = td.abs()
    quadratic = size <= 1.0
    per_sample = torch.where(quadratic, 0.5 * td * td, size - 0.5)
    slope = td.clamp(-1.0, 1.0)
    if weights is not None:
        per_sample, slope = per_sample * weights, slope * weights
    loss, grad = per_sample.mean(dim=1), slope * (1.0 / batch)
    if huber is True:
        return loss, grad
    mse_loss, mse_grad = (weighted * td).mean(dim=1), weighted * (2.0 / batch)
    return torch.where(huber.view(-1), loss, mse_loss), torch.where(huber, grad, mse_grad)
