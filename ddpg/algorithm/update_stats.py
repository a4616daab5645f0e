"""What one DDPG update reports, on either update path (``ddpg.algorithm.agent``, ``ddpg.algorithm.fused``)."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class UpdateStats:
    """Losses of one update, kept as tensors so the hot loop never waits on ``.item()``: 0-d
    for one agent, one entry per member (td_errors (K, B)) from a population's update."""

    critic_loss: torch.Tensor
    actor_loss: torch.Tensor
    mean_q: torch.Tensor
    td_errors: torch.Tensor  # Q(s, a) - y per sample: prioritized replay's new priorities

    def member(self, k: int) -> "UpdateStats":
        """Member k's share of a population's stats."""
        return UpdateStats(self.critic_loss[k], self.actor_loss[k], self.mean_q[k], self.td_errors[k])
