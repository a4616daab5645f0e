"""Where a float32 ddpg-tui step's time goes, and the floor its matrix products set on this CPU:
``python -m bench.float32_profile [ENV] [--steps N] [--compile]``.

Not a test. One torch thread, the bench's settings (256x256 networks, batch 256), every product
in float32 (``agent.matmul = "float32"``, what "auto" is on a CPU without native bfloat16
products). Timed in the thread's CPU time, which other load on the machine stretches least:

- a trained step, and the update inside it;
- the update's own matrix products as it runs them (each ``bmm``/``baddbmm`` call timed where
  ``ddpg.algorithm.stacked`` makes it): the ten 256x256x256 ones (critic: three forwards, two input
  gradients, one weight gradient; actor: two forwards, one of each gradient) and the small
  first- and last-layer ones; what is left of the update is everything that is not a product;
- the ten large products alone, back to back, as the floor no implementation of the same
  update beats;
- with ``--compile``, the update compiled by ``torch.compile`` (inductor's fused C++ kernels
  for everything between the products; the two Adam steps stay eager, torch's fused Adam
  kernel does not compile) against the eager update, interleaved: what fusing the rest could
  win.
"""

from __future__ import annotations

import argparse
import time
from contextlib import contextmanager

import torch

from bench.impls import Case, ddpg_tui_config
from ddpg.run.events import Update
from ddpg.run.process import prepare_training_process
from ddpg.run.trainer import Trainer

LARGE_PRODUCTS = 10  # hidden-to-hidden products of one update (ddpg/algorithm/fused.py)


@contextmanager
def timed_products(hidden: int, times: dict[str, float], clock=time.thread_time):
    """Adds the ``clock`` time (the thread's CPU time by default) of every torch.bmm /
    torch.baddbmm call made inside to ``times["large"]`` (both factors hidden-sized) or
    ``times["small"]``, and counts the calls in ``times["large_calls"]`` and ``times["small_calls"]``."""
    originals = {name: getattr(torch, name) for name in ("bmm", "baddbmm")}

    def timed(product, operands):
        def call(*args, **kwargs):
            start = clock()
            try:
                return product(*args, **kwargs)
            finally:
                a, b = args[operands:operands + 2]
                large = min(a.shape[-2:]) >= hidden and min(b.shape[-2:]) >= hidden
                kind = "large" if large else "small"
                times[kind] += clock() - start
                times[f"{kind}_calls"] += 1
        return call

    torch.bmm, torch.baddbmm = timed(originals["bmm"], 0), timed(originals["baddbmm"], 1)
    try:
        yield times
    finally:
        torch.bmm, torch.baddbmm = originals["bmm"], originals["baddbmm"]


def bench_trainer(env: str, steps: int) -> tuple[Trainer, Case]:
    case = Case(env=env, strategy="uniform", buffer=10_000, impl="ddpg-tui", skip=200, window=steps)
    return Trainer(ddpg_tui_config(case, threads=1, matmul="float32")), case


def profile(env: str, steps: int) -> dict[str, float]:
    """Milliseconds of thread CPU time: a step and its update over ``steps`` steps; the
    update's products as it runs them over the next ``steps`` (timing each call costs a
    little, so the first window goes untouched); ten hidden-sized products alone."""
    trainer, case = bench_trainer(env, 2 * steps)
    hidden = trainer.config.agent.hidden[0]
    update, in_update, updates = trainer.agent.update, [0.0], [0]
    products = {"large": 0.0, "small": 0.0, "large_calls": 0, "small_calls": 0}
    second_window = case.start + steps

    def timed_update(*args, **kwargs):
        start = time.thread_time()
        try:
            if trainer.step <= second_window:
                return update(*args, **kwargs)
            with timed_products(hidden, products):
                return update(*args, **kwargs)
        finally:
            in_update[0] += time.thread_time() - start
            updates[0] += 1

    trainer.agent.update = timed_update
    events, started, first = trainer.run(), None, None
    for event in events:
        if not isinstance(event, Update) or event.step < case.start:
            continue
        if started is None:
            started, in_update[0], updates[0] = time.thread_time(), 0.0, 0
        if event.step >= second_window and first is None:
            first = (time.thread_time() - started, in_update[0], updates[0])
        if event.step >= case.end:
            break
    events.close()
    total, in_first, n = first
    a, b = torch.randn(trainer.config.agent.batch_size, hidden), torch.randn(hidden, hidden)
    for _ in range(20):
        torch.mm(a, b)
    start, reps = time.thread_time(), 200
    for _ in range(reps * LARGE_PRODUCTS):
        torch.mm(a, b)
    alone = (time.thread_time() - start) / reps
    timed = updates[0] - n  # updates of the second window
    return {"step_ms": total / n * 1e3, "update_ms": in_first / n * 1e3, "products_ms": alone * 1e3,
            "gflops": 2 * a.shape[0] * hidden * hidden * LARGE_PRODUCTS / alone / 1e9,
            "large_ms": products["large"] / timed * 1e3, "small_ms": products["small"] / timed * 1e3,
            "large_calls": products["large_calls"] / timed, "small_calls": products["small_calls"] / timed}


def compiled_against_eager(env: str, rounds: int = 5, calls: int = 200) -> tuple[list[float], list[float]]:
    """Milliseconds per update, eager and compiled, in interleaved rounds on one random batch."""
    trainer, _ = bench_trainer(env, 50)
    fused = trainer.agent.fused
    batch = trainer.config.agent.batch_size
    obs_dim, act_dim = fused.obs_dim, fused.act_dim
    args = (torch.randn(1, batch, obs_dim), torch.rand(1, batch, act_dim) * 2 - 1, torch.randn(1, batch),
            torch.randn(1, batch, obs_dim), torch.zeros(1, batch))
    eager = fused.update
    for opt in (fused.actor_opt, fused.critic_opt):  # the fused Adam kernel does not compile; it runs eager
        opt.step = torch.compiler.disable(opt.step)
    compiled = torch.compile(eager)
    for fn in (eager, compiled):  # warm both (compiling takes a while)
        for _ in range(20):
            fn(*args)
    times: dict[str, list[float]] = {"eager": [], "compiled": []}
    for _ in range(rounds):
        for name, fn in (("eager", eager), ("compiled", compiled)):
            start = time.thread_time()
            for _ in range(calls):
                fn(*args)
            times[name].append((time.thread_time() - start) / calls * 1e3)
    return times["eager"], times["compiled"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("env", nargs="?", default="Pendulum-v1")
    parser.add_argument("--steps", type=int, default=2_000, help="timed steps (a multiple of 50)")
    parser.add_argument("--compile", action="store_true", help="also time the update under torch.compile")
    args = parser.parse_args(argv)
    prepare_training_process(1)
    torch.set_num_threads(1)
    p = profile(args.env, args.steps)
    rest_of_step = p["step_ms"] - p["update_ms"]
    in_situ = p["large_ms"] + p["small_ms"]
    print(f"{args.env}, float32, one thread: a step {p['step_ms']:.2f} ms of CPU time, its update "
          f"{p['update_ms']:.2f} ms ({p['update_ms'] / p['step_ms']:.0%}); the update's {LARGE_PRODUCTS} "
          f"large products alone {p['products_ms']:.2f} ms ({p['gflops']:.1f} GFLOP/s), "
          f"{p['products_ms'] / p['update_ms']:.0%} of the update: at most "
          f"{1e3 / (p['products_ms'] + rest_of_step):.0f} steps/s with nothing but them")
    print(f"{args.env}, inside the update: its products as it runs them {in_situ:.2f} ms (the "
          f"{p['large_calls']:g} large {p['large_ms']:.2f} ms, the {p['small_calls']:g} small "
          f"{p['small_ms']:.2f} ms), everything else {p['update_ms'] - in_situ:.2f} ms: at most "
          f"{1e3 / (in_situ + rest_of_step):.0f} steps/s with nothing but the update's products and the rest "
          f"of the step")
    if args.compile:
        eager, compiled = compiled_against_eager(args.env)
        print(f"{args.env}, the update under torch.compile: {min(compiled):.2f}-{max(compiled):.2f} ms against "
              f"{min(eager):.2f}-{max(eager):.2f} ms eager ({len(eager)} interleaved rounds on one batch)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
