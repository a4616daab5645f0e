"""Populations: K agents in one process (``--population K``, batched networks) against the
same K agents as separate single-threaded processes started together, on the same cores.

Both sides time the same window of training steps per agent (no pre-fill: the buffers hold
what the warm-up and the window put there). Aggregate steps/s is K x window over the
population's wall time, and the sum of the separate processes' own rates.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import asdict

from bench.impls import Case, ddpg_tui_config, rates, stamp
from bench.settings import Settings

TARGET = 2.0  # population / separate processes, aggregate steps/s, at least


def measure_population(case: Case, members: int, threads: int, device: str) -> dict[str, float]:
    """One process, ``threads`` torch threads (the machine's cores for a fair CPU comparison)."""
    from ddpg.run.events import Update
    from ddpg.run.population import Population

    configs = []
    for k in range(members):
        config = ddpg_tui_config(case, threads, seed=case.seed + k)
        config.agent.device = device
        configs.append(config)
    clock: dict[int, tuple] = {}
    events = Population(configs).run()
    for k, event in events:
        if k == 0 and isinstance(event, Update):  # members step together: member 0's clock is all's
            clock[event.step] = stamp()
            if event.step >= case.end:
                break
    events.close()
    one = rates(case, clock)
    return {"sps": one["sps"] * members, "cpu_sps": one["cpu_sps"] * members}


def batching_updates(window: int) -> int:
    """Updates a round of ``measure_batching`` times: 40, fewer only for a window of under 200
    steps (a smoke run of the bench)."""
    return max(5, min(40, window // 5))


def measure_batching(env: str, members: int, rounds: int = 10, updates: int = 40) -> dict[str, float]:
    """What batching saves where the time goes: the fused update's wall time per member,
    alone (K = 1) and in a batch of ``members``, one thread, random batches, the two timed in
    alternating rounds. Medians, in ms."""
    import statistics

    import torch

    from ddpg.algorithm.build import make_fused
    from ddpg.configuration.models import AgentConfig
    from ddpg.run.resources import env_dims

    s, (obs_dim, act_dim) = Settings(), env_dims(env)
    torch.manual_seed(0)
    timings: dict[int, list[float]] = {1: [], members: []}
    agents, batches = {}, {}
    for k in timings:
        config = AgentConfig(hidden=list(s.hidden), batch_size=s.batch_size, actor_lr=s.lr, critic_lr=s.lr,
                             gamma=s.gamma, tau=s.tau)
        agents[k] = make_fused(obs_dim, act_dim, [config] * k)
        b = s.batch_size
        batches[k] = (torch.randn(k, b, obs_dim), torch.rand(k, b, act_dim) * 2 - 1, -10 * torch.rand(k, b),
                      torch.randn(k, b, obs_dim), torch.zeros(k, b))
    for r in range(rounds + 1):  # round 0 warms up
        for k in timings:
            start = time.perf_counter()
            for _ in range(updates):
                agents[k].update(*batches[k])
            if r:
                timings[k].append((time.perf_counter() - start) / updates / k * 1e3)
    return {"alone_ms": statistics.median(timings[1]), "batched_ms": statistics.median(timings[members])}


def measure_separate(case: Case, members: int, root: str) -> dict[str, float]:
    """K ``bench.worker`` processes at once, one torch thread each; their rates summed."""
    procs = []
    for k in range(members):
        job = {"kind": "speed", "threads": 1, "settings": case.settings.to_dict(),
               "case": {**{f: v for f, v in asdict(case).items() if f != "settings"}, "seed": case.seed + k}}
        procs.append(subprocess.Popen([sys.executable, "-m", "bench.worker", json.dumps(job)], cwd=root,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    results = []
    for proc in procs:
        out, errors = proc.communicate(timeout=3_600)
        if proc.returncode != 0:
            raise RuntimeError(f"separate worker exited {proc.returncode}: {errors.strip().splitlines()[-1:]}")
        results.append(json.loads(out.strip().splitlines()[-1]))
    return {"sps": sum(r["sps"] for r in results), "cpu_sps": sum(r["cpu_sps"] for r in results)}


def population_case(env: str, skip: int, window: int) -> Case:
    return Case(env, "uniform", 10_000, "ddpg-tui", prefill=0, skip=skip, window=window, settings=Settings())
