"""How far a lone run's update can gain from more threads on this machine, and why:
``python -m bench.thread_profile [--threads N]`` (N: the cores by default).

Not a test. Wall time, the least median of interleaved rounds, on the bench's settings
(256x256 networks, batch 256, float32):

- one 256x256x256 product (the update's large kind) on one torch thread, on N (torch's
  intra-op split), and as N copies at once, each on one thread in its own process: what the
  cores give to independent work, the most any split of one product can reach here;
- the same product split in two by rows by hand and run on two lanes, as a schedule that ran
  the update's independent products side by side would: TorchScript's ``fork`` (torch's
  inter-op pool) and a Python thread pool (torch releases the GIL inside a product);
- two independent products (the actor's and its target's forwards, say) on N threads: one
  after the other, each split, against one batched call of the two, which torch splits by
  product (each thread a whole product, no split inside one);
- the fused update (``ddpg.algorithm.fused``) on one thread and on N, and its products as it
  runs them: with the rest of the update serial, the update on N threads takes at least
  rest + products / (the copies' speed-up), the ceiling printed last.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import torch

from bench.float32_profile import timed_products
from bench.impls import Case, ddpg_tui_config
from ddpg.run.process import prepare_training_process
from ddpg.run.trainer import Trainer

WIDTH = BATCH = 256
ROUNDS = 5


def per_call_us(call, calls: int) -> float:
    for _ in range(max(10, calls // 10)):
        call()
    times = []
    for _ in range(ROUNDS):
        start = time.perf_counter()
        for _ in range(calls):
            call()
        times.append((time.perf_counter() - start) / calls * 1e6)
    return min(times)


def product_us(threads: int, calls: int = 1_000) -> float:
    torch.set_num_threads(threads)
    a, b = torch.randn(BATCH, WIDTH), torch.randn(WIDTH, WIDTH)
    return per_call_us(lambda: torch.mm(a, b), calls)


def copies_us(n: int) -> float:
    """The slowest of n single-thread copies of ``product_us`` run at once, in n processes."""
    command = [sys.executable, "-m", "bench.thread_profile", "--copy"]
    procs = [subprocess.Popen(command, stdout=subprocess.PIPE, text=True) for _ in range(n)]
    return max(float(p.communicate()[0]) for p in procs)


@torch.jit.script
def _forked_halves(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    half = a.shape[0] // 2
    top = torch.jit.fork(torch.mm, a[:half], b)
    bottom = torch.mm(a[half:], b)
    return torch.cat([torch.jit.wait(top), bottom])


def lanes_us() -> tuple[float, float]:
    """One product as two halves on two lanes (fork, Python threads), one intra-op thread each."""
    torch.set_num_threads(1)
    a, b = torch.randn(BATCH, WIDTH), torch.randn(WIDTH, WIDTH)
    pool = ThreadPoolExecutor(1)

    def threaded():
        top = pool.submit(torch.mm, a[: BATCH // 2], b)
        bottom = torch.mm(a[BATCH // 2:], b)
        return top.result(), bottom

    return per_call_us(lambda: _forked_halves(a, b), 1_000), per_call_us(threaded, 1_000)


def pair_us(threads: int) -> tuple[float, float]:
    """Two independent products one after the other, and as one batched call."""
    torch.set_num_threads(threads)
    x, w, b = torch.randn(2, BATCH, WIDTH), torch.randn(2, WIDTH, WIDTH), torch.randn(2, 1, WIDTH)
    apart = per_call_us(lambda: (torch.baddbmm(b[:1], x[:1], w[:1]), torch.baddbmm(b[1:], x[1:], w[1:])), 500)
    return apart, per_call_us(lambda: torch.baddbmm(b, x, w), 500)


def update_us(threads: int) -> tuple[float, float]:
    """The fused update on a random batch, and the time inside its products, per call: both
    from the same calls (the least of ROUNDS rounds), so the rest is their difference."""
    torch.set_num_threads(threads)
    case = Case(env="Pendulum-v1", strategy="uniform", buffer=10_000, impl="ddpg-tui", skip=100, window=100)
    fused = Trainer(ddpg_tui_config(case, threads=threads, matmul="float32")).agent.fused
    batch = (torch.randn(1, BATCH, fused.obs_dim), torch.rand(1, BATCH, fused.act_dim) * 2 - 1,
             torch.randn(1, BATCH), torch.randn(1, BATCH, fused.obs_dim), torch.zeros(1, BATCH))
    for _ in range(20):
        fused.update(*batch)
    rounds = []
    for _ in range(ROUNDS):
        times = {"large": 0.0, "small": 0.0, "large_calls": 0, "small_calls": 0}
        with timed_products(WIDTH, times, clock=time.perf_counter):
            start = time.perf_counter()
            for _ in range(200):
                fused.update(*batch)
            whole = time.perf_counter() - start
        rounds.append((whole / 200 * 1e6, (times["large"] + times["small"]) / 200 * 1e6))
    return min(rounds)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--copy", action="store_true", help=argparse.SUPPRESS)  # one of copies_us's processes
    args = parser.parse_args(argv)
    prepare_training_process(1)
    if args.copy:
        print(product_us(1))
        return 0
    n = args.threads
    one, split = product_us(1), product_us(n)
    copies = copies_us(n)
    ceiling = n * one / copies
    forked, threaded = lanes_us()
    apart, batched = pair_us(n)
    update_one, products_one = update_us(1)
    update_n, products_n = update_us(n)
    rest = update_one - products_one
    print(f"one {BATCH}x{WIDTH}x{WIDTH} product: {one:.0f} us on 1 thread, {split:.0f} us on {n} "
          f"({one / split:.2f}x); {n} single-thread copies at once take {copies:.0f} us each: the cores "
          f"give independent work {ceiling:.2f}x")
    print(f"the product as two halves on two lanes: {forked:.0f} us with TorchScript's fork ({one / forked:.2f}x), "
          f"{threaded:.0f} us with a Python thread ({one / threaded:.2f}x)")
    print(f"two independent products on {n} threads: {apart:.0f} us one after the other, {batched:.0f} us as one "
          f"batched call ({apart / batched:.2f}x)")
    print(f"the fused update: {update_one:.0f} us on 1 thread (products {products_one:.0f}, the rest {rest:.0f}), "
          f"{update_n:.0f} us on {n} (products {products_n:.0f}): {update_one / update_n:.2f}x; with the rest "
          f"serial and the products at {ceiling:.2f}x, at most {update_one / (rest + products_one / ceiling):.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
