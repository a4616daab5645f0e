"""Preallocated ring storage of transitions: FIFO over the whole capacity."""

from __future__ import annotations

import numpy as np


class RingStorage:
    """float32 columns ``obs, action, reward, next_obs, terminated`` indexed by slot.

    Slots fill from 0 upwards; once full, each write overwrites the oldest slot.
    """

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        self.capacity = capacity
        # np.zeros maps memory lazily, so a large unused capacity costs little.
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.action = np.zeros((capacity, act_dim), dtype=np.float32)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.size = 0
        self._cursor = 0

    def write(self, obs, action, reward: float, next_obs, terminated: bool) -> tuple[int, bool]:
        """Store one transition; return ``(slot, overwrote)``."""
        slot = self._cursor
        self.obs[slot] = obs
        self.action[slot] = action
        self.reward[slot] = reward
        self.next_obs[slot] = next_obs
        self.terminated[slot] = 1.0 if terminated else 0.0
        self._cursor = slot + 1 if slot + 1 < self.capacity else 0
        overwrote = self.size == self.capacity
        if not overwrote:
            self.size += 1
        return slot, overwrote

    def gather(self, slots: np.ndarray) -> tuple[np.ndarray, ...]:
        """Copies of the rows at ``slots``: ``(obs, action, reward, next_obs, terminated)``."""
        return (
            self.obs.take(slots, axis=0),
            self.action.take(slots, axis=0),
            self.reward.take(slots),
            self.next_obs.take(slots, axis=0),
            self.terminated.take(slots),
        )
