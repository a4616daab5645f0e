"""Thin products, the last layers' few columns, computed as columns or as rows:
``python -m bench.thin_products [--members K ...] [--columns N ...] [--env ENV ...] [--scale S]``.

Not a test. One torch thread, float32, batch 256, 256-wide layers, CPU time, the least of
interleaved rounds. ``ddpg.algorithm.stacked.product`` computes ``a @ b`` with few columns
as ``(b^T a^T)^T`` (and an outer product as a broadcast multiply); ``plain`` is the batched
product as torch takes it. Printed:

- per shape, microseconds per member, both forms: a last layer's forward, its weight
  gradient and the input gradient below it, for K members and N columns;
- the fused update (``ddpg.algorithm.fused``, ``fused_td3``) with ``product`` and with plain
  products, on each env's sizes: DDPG and TD3 for one run, and DDPG for a population.
"""

from __future__ import annotations

import argparse
import time
from contextlib import contextmanager

import torch

import ddpg.algorithm.stacked as stacked
from ddpg.algorithm.stacked import batched_product as plain
from bench.impls import Case, ddpg_tui_config
from ddpg.algorithm.build import make_fused
from ddpg.run.process import prepare_training_process
from ddpg.run.resources import env_dims

BATCH = WIDTH = 256
ROUNDS = 5
SHAPE_CALLS, UPDATE_CALLS = 400, 200  # a round's calls of one member; --scale multiplies them


@contextmanager
def products(form):
    kept = stacked.product
    stacked.product = form
    try:
        yield
    finally:
        stacked.product = kept


def interleaved_us(calls: dict[str, object], repeats: int, rounds: int) -> dict[str, float]:
    """The least over ``rounds`` interleaved rounds of each call's CPU microseconds."""
    best = {name: float("inf") for name in calls}
    for call in calls.values():
        call()
    for _ in range(rounds):
        for name, call in calls.items():
            start = time.thread_time()
            for _ in range(repeats):
                call()
            best[name] = min(best[name], (time.thread_time() - start) / repeats * 1e6)
    return best


def shape_rows(members: list[int], columns: list[int], scale: float, rounds: int) -> None:
    print("us per member, plain -> product: a last layer's forward | its weight gradient | the input gradient below it")
    for k in members:
        for n in columns:
            x, w = torch.randn(k, BATCH, WIDTH), torch.randn(k, WIDTH, n)
            bias, g, dw = torch.randn(k, 1, n), torch.randn(k, BATCH, n), torch.empty(k, WIDTH, n)
            parts = {"forward": lambda f: f(x, w, bias), "weight gradient": lambda f: f(x.transpose(1, 2), g, out=dw),
                     "input gradient": lambda f: f(g, w.transpose(1, 2))}
            cells = []
            for part in parts.values():
                us = interleaved_us({"plain": lambda: part(plain), "product": lambda: part(stacked.product)},
                                    max(1, round(SHAPE_CALLS * scale / k)), rounds)
                cells.append(f"{us['plain'] / k:6.1f} -> {us['product'] / k:6.1f}")
            print(f"K={k:<3d} N={n:<3d} " + " | ".join(cells))


def fused_update(env: str, algorithm: str, members: int):
    case = Case(env=env, strategy="uniform", buffer=10_000, impl="ddpg-tui", skip=200, window=1000)
    config = ddpg_tui_config(case, threads=1, matmul="float32", algorithm=algorithm)
    obs_dim, act_dim = env_dims(env)
    fused = make_fused(obs_dim, act_dim, [config.agent] * members)
    batch = (torch.randn(members, BATCH, obs_dim), torch.rand(members, BATCH, act_dim) * 2 - 1,
             torch.randn(members, BATCH), torch.randn(members, BATCH, obs_dim), torch.zeros(members, BATCH))
    return lambda: fused.update(*batch)


def update_rows(envs: list[str], population: int, scale: float, rounds: int) -> None:
    print("ms per update, plain -> product (ratio)")
    for env in envs:
        for algorithm, members in (("ddpg", 1), ("td3", 1), ("ddpg", population)):
            update = fused_update(env, algorithm, members)

            def with_plain():
                with products(plain):
                    update()

            us = interleaved_us({"plain": with_plain, "product": update},
                                max(1, round(UPDATE_CALLS * scale / members)), rounds)
            print(f"{env:18s} {algorithm:4s} K={members:<3d} {us['plain'] / 1e3:7.3f} -> {us['product'] / 1e3:7.3f} "
                  f"({us['product'] / us['plain']:.3f}x)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--members", type=int, nargs="+", default=[1, 2, 32])
    parser.add_argument("--columns", type=int, nargs="+", default=[1, 2, 4, 6, 12, 16, 24])
    parser.add_argument("--env", nargs="+", default=["Pendulum-v1", "BipedalWalker-v3", "HalfCheetah-v5"])
    parser.add_argument("--population", type=int, default=8, help="members of the population rows")
    parser.add_argument("--scale", type=float, default=1.0, help="times the calls of each round")
    parser.add_argument("--rounds", type=int, default=ROUNDS, help="interleaved rounds")
    args = parser.parse_args(argv)
    prepare_training_process(1)
    torch.set_num_threads(1)
    shape_rows(args.members, args.columns, args.scale, args.rounds)
    update_rows(args.env, args.population, args.scale, args.rounds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
