"""The per-step reward's spread under uniformly random actions, the scale softmax's beta is
set by in the MuJoCo presets (docs/cli.md, "MuJoCo"):

    python -m bench.reward_scale Pendulum-v1 HalfCheetah-v5 Hopper-v5 Walker2d-v5

Each env: STEPS steps from seed 0 (its first reset and its action space seeded by
``ddpg.envs.make.make_env``, as a run's are), resetting as episodes end; the population standard
deviation of the rewards, and beta = sigma * TUNED_BETA / sigma(Pendulum-v1).
"""

from __future__ import annotations

import argparse

import numpy as np

from ddpg.envs.make import make_env

STEPS = 10_000
# The best beta of `tune pendulum-softmax-beta`, confirmed on fresh seeds (docs/results/README.md).
TUNED_BETA = 6.431


def rewards(env_id: str, steps: int = STEPS, seed: int = 0) -> np.ndarray:
    env = make_env(env_id, seed)  # reset once, seeded
    out = np.empty(steps)
    try:
        for t in range(steps):
            _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            out[t] = reward
            if terminated or truncated:
                env.reset()
    finally:
        env.close()
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.reward_scale", description=__doc__.split("\n\n")[0])
    parser.add_argument("env_ids", nargs="+", metavar="ENV_ID")
    parser.add_argument("--steps", type=int, default=STEPS)
    args = parser.parse_args(argv)
    pendulum = rewards("Pendulum-v1", args.steps).std()
    print(f"{'env':<16} {'mean':>8} {'std':>8} {'beta':>8}")
    for env_id in args.env_ids:
        r = rewards(env_id, args.steps)
        print(f"{env_id:<16} {r.mean():8.4f} {r.std():8.4f} {r.std() * TUNED_BETA / pendulum:8.4f}")


if __name__ == "__main__":
    main()
