"""Helpers of the dashboard tests: tiny real configs, a deterministic stored run, waiting."""

from __future__ import annotations

import asyncio
import math
import time
from pathlib import Path

from app.store import RunStore
from ddpg.configuration.builder import build_config
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Episode, Eval, Finished, RunStarted, Update

# The real trainer, small enough for a test: tiny networks, short warm-up, frequent reports.
TINY = {
    "agent": {"hidden": [32, 32], "batch_size": 32},
    "train": {"warmup_steps": 100, "eval_every": 400, "eval_episodes": 1, "log_every": 50, "threads": 1},
}


def tiny_config(preset: str = "pendulum-stratified", steps: int = 600, **train) -> RunConfig:
    return build_config(preset, TINY, {"train": {"steps": steps, **train}})


def stored_run_events(config: RunConfig, episodes: int = 60, length: int = 200, distance=None):
    """A run as the trainer would report it, from fixed numbers (no clock, no randomness);
    ``distance(episode)`` gives each episode's distance, for an env that reports one."""
    stratified = config.buffer.strategy.kind == "stratified"
    yield RunStarted(config.env.id, config.strategy_summary(), 3, 1, episodes * length, None, 0)
    good = bad = 0
    for ep in range(1, episodes + 1):
        step = ep * length
        ret = -1500 + 1300 * (1 - math.exp(-ep / 15)) + 120 * math.sin(ep * 1.7)
        threshold = None if ep < 3 else ret - 60 - 40 * math.cos(ep)
        if stratified:
            if ep % 3:
                bad += length
            else:
                good += length
            fill = {"good": good, "bad": bad}
        else:
            fill = {"all": step}
        for k in range(4):
            s = step - length + (k + 1) * length // 4
            yield Update(s, 50, 40 * math.exp(-s / 3000) + 0.5 + 0.2 * math.sin(s), 20 + s / 400, -(20 + s / 400))
        if ep % 5 == 0:
            yield Eval(step, ep, ret + 40, 25.0, -30 - ep * 0.8, -35 - ep * 0.7, (ret + 20, ret + 60))
        yield Episode(ep, step, ret, length, fill, threshold if stratified else None, 250.0,
                      None if distance is None else distance(ep))
    yield Finished("finished", episodes * length, episodes)


def store_run(runs_dir: Path, run_id: str, config: RunConfig, episodes: int = 60, status: str | None = None,
              distance=None) -> str:
    with RunStore(runs_dir) as store:
        store.create_run(config, run_id=run_id)
        for event in stored_run_events(config, episodes, distance=distance):
            if status and isinstance(event, Finished):
                event = Finished(status, event.step, event.episode, "stopped from the dashboard")
            store.record(run_id, event)
    return run_id


async def wait_for(pilot, predicate, timeout: float = 60.0, what: str = "condition"):
    """Let the app run until ``predicate()`` is true (the child trains meanwhile)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        await pilot.pause(0.1)
    raise AssertionError(f"timed out after {timeout:.0f}s waiting for {what}")


def run_async(coro):
    return asyncio.run(coro)


async def open_sweeps_list(app, pilot):
    """ctrl+r (the runs list), then w: the sweeps and studies list, returned."""
    from app.tui.screens.runs import RunsScreen
    from app.tui.screens.sweeps import SweepsScreen

    await pilot.press("ctrl+r")
    assert isinstance(app.screen, RunsScreen)
    await pilot.press("w")
    assert isinstance(app.screen, SweepsScreen)
    return app.screen


def store_many_runs(runs_dir: Path, count: int, config: RunConfig | None = None) -> list[str]:
    """``count`` runs without episodes, in one transaction, a millisecond apart (so each was
    written moments ago, as after an import); their ids, oldest first."""
    config = config or build_config("pendulum-uniform")
    run_ids, start = [f"many-{i:05d}" for i in range(count)], time.time() - count / 1000
    with RunStore(runs_dir) as store, store.transaction():
        for i, run_id in enumerate(run_ids):
            store.insert_run(run_id, config, "finished", start + i / 1000)
    return run_ids
