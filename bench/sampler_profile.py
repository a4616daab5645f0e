"""Where each strategy's step time goes beyond uniform's, inside a training loop:
``python -m bench.sampler_profile [ENV] [--capacity N] [--strategy S ...]``.

Not a test. One trainer per strategy (the bench's settings, float32 products, one thread), its
buffer pre-filled with ``--capacity`` synthetic transitions; then, in interleaved rounds, each
trainer takes steps of its own: the buffer's ``add`` of a transition, ``sample(256)``, the
agent's update and, for prioritized strategies, ``update_priorities``. Each part is timed in
the thread's CPU time; the table gives the median of the rounds. The update in between
streams the networks and Adam's state through the caches, so the trees' nodes are as cold as
a real step finds them, which a sampler timed alone does not show. Every strategy is timed
with the trees' compiled loops (``ddpg/buffers/compiled.py``, where numba is installed) and,
with ``--numpy-too``, on the numpy paths as well.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from bench.impls import Case, ddpg_tui_config
from bench.memory import fill
from ddpg.buffers import compiled
from ddpg.run.process import prepare_training_process
from ddpg.run.trainer import Trainer

PARTS = ("add", "sample", "update", "priorities")


def filled_trainer(env: str, strategy: str, capacity: int) -> Trainer:
    case = Case(env=env, strategy=strategy, buffer=capacity, impl="ddpg-tui", skip=50, window=50)
    trainer = Trainer(ddpg_tui_config(case, threads=1, matmul="float32"))
    fill(trainer.buffer, env, capacity)
    return trainer


def steps(trainer: Trainer, n: int, use_kernels: bool) -> dict[str, float]:
    """Microseconds of thread CPU time per step, by part, over ``n`` steps."""
    compiled.set_enabled(use_kernels)
    buffer, agent = trainer.buffer, trainer.agent
    obs = np.zeros(agent.fused.obs_dim, np.float32)
    action = np.zeros(agent.fused.act_dim, np.float32)
    spent = dict.fromkeys(PARTS, 0.0)
    for _ in range(n):
        t0 = time.thread_time()
        buffer.add(obs, action, -1.0, obs, False)
        t1 = time.thread_time()
        batch = buffer.sample(trainer.batch_size)
        t2 = time.thread_time()
        stats = agent.update(batch)
        t3 = time.thread_time()
        if buffer.prioritized:
            buffer.update_priorities(batch.indices, stats.td_errors)
        t4 = time.thread_time()
        for part, dt in zip(PARTS, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            spent[part] += dt
    return {part: s / n * 1e6 for part, s in spent.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("env", nargs="?", default="Pendulum-v1")
    parser.add_argument("--capacity", type=int, default=1_000_000)
    parser.add_argument("--strategy", action="append", help="strategies beside uniform [per lap softmax]")
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--steps", type=int, default=100, help="steps per strategy per round")
    parser.add_argument("--numpy-too", action="store_true", help="also time the trees' numpy paths")
    args = parser.parse_args(argv)
    prepare_training_process(1)
    torch.set_num_threads(1)
    has_kernels = compiled._build() is not None
    variants = [("uniform", has_kernels)]
    for strategy in args.strategy or ["per", "lap", "softmax"]:
        variants += [(strategy, has_kernels)] + ([(strategy, False)] if args.numpy_too and has_kernels else [])
    trainers = {s: filled_trainer(args.env, s, args.capacity) for s in dict.fromkeys(s for s, _ in variants)}
    rounds: dict[tuple, list[dict]] = {v: [] for v in variants}
    for r in range(args.rounds + 1):  # the first round warms every path up, untimed
        for strategy, use_kernels in variants:
            timed = steps(trainers[strategy], args.steps, use_kernels)
            if r:
                rounds[(strategy, use_kernels)].append(timed)
    medians = {v: {p: statistics.median(t[p] for t in ts) for p in PARTS} for v, ts in rounds.items()}
    base = sum(medians[variants[0]].values())
    print(f"{args.env}, buffer {args.capacity:,} (full), one thread, float32; us of CPU time per step, the median "
          f"of {args.rounds} interleaved rounds of {args.steps} steps:")
    for (strategy, use_kernels), m in medians.items():
        total = sum(m.values())
        trees = "compiled trees" if use_kernels else "numpy trees"
        print(f"  {strategy:<10} {trees:<14} " + " ".join(f"{p} {m[p]:6.0f}" for p in PARTS)
              + f"  step {total:6.0f} ({total / base:.3f}x uniform's)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
