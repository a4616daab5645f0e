"""What every implementation is measured with, and the synthetic transitions that pre-fill buffers."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict, dataclass

import numpy as np

from ddpg import strategies


@dataclass(frozen=True)
class Settings:
    """Identical for every impl; gamma and tau are SB3's defaults. The TD3 rows add TD3's three
    (its paper's, SB3's and CleanRL's defaults): target policy noise, its clip, policy delay."""

    hidden: tuple[int, ...] = (256, 256)
    batch_size: int = 256
    lr: float = 1e-3
    noise_sigma: float = 0.1  # Gaussian, in the [-1, 1] action scale
    warmup: int = 1_000  # random actions; one gradient update per env step after
    tau: float = 0.005
    gamma: float = 0.99
    policy_noise: float = 0.2  # TD3: std of the target policy smoothing noise, [-1, 1] action scale
    noise_clip: float = 0.5  # TD3: the smoothing noise is clipped to +- this
    policy_delay: int = 2  # TD3: critic updates per actor and target-network update

    def to_dict(self) -> dict:
        return asdict(self)


# ddpg-tui is measured with every registered strategy (ddpg.strategies), with these parameters
# where the report's choice is not the strategy's default.
_PARAMETERS: dict[str, dict] = {
    "softmax": {"beta": 1.0},
    "stratified": {"x": -0.5, "ratio": 0.5},
}
STRATEGIES: dict[str, dict] = {kind: {"kind": kind, **_PARAMETERS.get(kind, {})} for kind in strategies.kinds()}

# Synthetic pre-fill data: episodes of this many steps, rewards in the env's usual range.
EPISODE = 200


def _rewards(env_id: str, rng: np.random.Generator, n: int) -> np.ndarray:
    if env_id.startswith("Pendulum"):
        return -rng.uniform(0.0, 16.27, n)  # Pendulum's reward lies in [-16.27, 0]
    if env_id.startswith("BipedalWalker"):
        r = np.clip(rng.normal(0.0, 0.3, n), -1.0, 1.0)
        r[rng.random(n) < 0.002] = -100.0  # an occasional fall
        return r
    return rng.normal(0.0, 1.0, n)


def synthetic(env_id: str, obs_dim: int, act_dim: int, n: int, seed: int = 0,
              chunk: int = 65_536) -> Iterator[tuple[np.ndarray, ...]]:
    """``n`` random transitions in chunks (so pre-filling never holds a second full copy):
    float32 ``(obs, action, reward, next_obs, terminated)``; actions in [-1, 1], never terminal."""
    rng = np.random.default_rng(seed)
    for start in range(0, n, chunk):
        m = min(chunk, n - start)
        obs = rng.standard_normal((m + 1, obs_dim), dtype=np.float32)
        action = rng.uniform(-1.0, 1.0, (m, act_dim)).astype(np.float32)
        reward = _rewards(env_id, rng, m).astype(np.float32)
        yield obs[:-1], action, reward, obs[1:], np.zeros(m, np.float32)
