"""Exploration noise: Gaussian, and the paper's Ornstein-Uhlenbeck process."""

from __future__ import annotations

import numpy as np

from ddpg.configuration.models import NoiseConfig


class GaussianNoise:
    def __init__(self, act_dim: int, sigma: float, rng: np.random.Generator):
        self.act_dim, self.sigma, self.rng = act_dim, sigma, rng

    def reset(self) -> None:
        pass

    def __call__(self) -> np.ndarray:
        return self.rng.normal(0.0, self.sigma, self.act_dim)

    def state(self) -> list[float]:
        return []

    def load_state(self, state: list[float]) -> None:
        pass


class OrnsteinUhlenbeckNoise:
    """d(value) = theta (0 - value) dt + sigma sqrt(dt) dW; temporally correlated, reset per episode."""

    def __init__(self, act_dim: int, sigma: float, theta: float, dt: float, rng: np.random.Generator):
        self.sigma, self.theta, self.dt, self.rng = sigma, theta, dt, rng
        self.value = np.zeros(act_dim)

    def reset(self) -> None:
        self.value[:] = 0.0

    def state(self) -> list[float]:
        return self.value.tolist()

    def load_state(self, state: list[float]) -> None:
        if len(state) != self.value.size:
            raise ValueError("noise state of another action size")
        self.value = np.asarray(state, dtype=np.float64)

    def __call__(self) -> np.ndarray:
        drift = -self.theta * self.value * self.dt
        diffusion = self.sigma * np.sqrt(self.dt) * self.rng.normal(size=self.value.shape)
        self.value = self.value + drift + diffusion
        return self.value.copy()


def make_noise(config: NoiseConfig, act_dim: int, rng: np.random.Generator):
    if config.kind == "ou":
        return OrnsteinUhlenbeckNoise(act_dim, config.sigma, config.theta, config.dt, rng)
    return GaussianNoise(act_dim, config.sigma, rng)
