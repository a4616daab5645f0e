"""Time add() and sample() per strategy on a full buffer: ``python bench/buffer_sampling.py``.

Not a test. Rewards are BipedalWalker-like (mostly in [-1, 1], an occasional -100 fall) and
episodes last 200 steps. sample() is timed the way training calls it: one add, then one
sample, so softmax's lazy tree update is included. Times are medians over blocks of calls.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from ddpg import strategies
from ddpg.strategies.make_buffer import make_buffer

# label, strategy, whether rewards include -100 falls: every registered strategy at its defaults,
# then softmax where its rejection sampling works hardest.
CASES = [
    *((strategies.get(kind)().summary(), {"kind": kind}, True) for kind in strategies.kinds()),
    ("softmax beta=1 no falls", {"kind": "softmax", "beta": 1.0}, False),
    ("softmax beta=0.01", {"kind": "softmax", "beta": 0.01}, True),
]


def _rewards(rng: np.random.Generator, n: int, falls: bool) -> list[float]:
    r = np.clip(rng.normal(0.0, 0.3, n), -1.0, 1.0)
    if falls:
        r[rng.random(n) < 0.002] = -100.0
    return r.tolist()


def run(capacity: int, obs_dim: int, act_dim: int, batch: int, reps: int) -> None:
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((1000, obs_dim))
    act = rng.uniform(-1, 1, (1000, act_dim))
    print(f"capacity={capacity} obs_dim={obs_dim} act_dim={act_dim} batch={batch}")
    for label, strategy, falls in CASES:
        buf = make_buffer(strategy, capacity, obs_dim, act_dim, seed=0)
        rewards = _rewards(rng, capacity + 2 * reps, falls)
        step = 0

        def add() -> None:
            nonlocal step
            k = step % 1000
            buf.add(obs[k], act[k], rewards[step], obs[k - 1], False)
            step += 1
            if step % 200 == 0:
                buf.end_episode()

        while step < capacity:
            add()
        buf.sample(batch)  # the first softmax sample on a full buffer builds the whole tree

        block = max(1, reps // 10)
        add_us, sample_us = [], []
        for _ in range(reps // block):
            t0 = time.perf_counter()
            for _ in range(block):
                add()
            add_us.append((time.perf_counter() - t0) / block * 1e6)
            spent = 0.0
            for _ in range(block):
                add()
                t0 = time.perf_counter()
                buf.sample(batch)
                spent += time.perf_counter() - t0
            sample_us.append(spent / block * 1e6)
        print(f"{label:>22}: add {statistics.median(add_us):6.2f} us   "
              f"sample({batch}) {statistics.median(sample_us):7.1f} us")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--capacity", type=int, default=1_000_000)
    parser.add_argument("--obs-dim", type=int, default=24)
    parser.add_argument("--act-dim", type=int, default=4)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--reps", type=int, default=5_000)
    a = parser.parse_args()
    run(a.capacity, a.obs_dim, a.act_dim, a.batch, a.reps)
