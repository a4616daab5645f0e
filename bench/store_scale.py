"""A run store of thousands of runs: the rows, not the training, and the commands a user runs
on it, timed through the installed ``ddpg-tui`` as a user runs it.

The store holds one sweep of the report's Figure 1 (grid ``seed-figure1``: 12 configurations x
``seeds``), which ``compare SWEEP_ID`` reads, and ordinary runs of the shipped presets for the
rest. Every row is written through ``RunStore`` (``SweepRecords.create``, ``record_all``,
``set_provenance``): what training would store, from a fixed random curve per run.

    python -m bench.store_scale [--runs N] [--episodes E] [--quick] [--dir DIR] [--keep]
"""

from __future__ import annotations

import argparse
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.store import DB_NAME, RunStore
from app.sweeps.records import SweepRecords
from bench.cli_process import CLI, cli_env
from ddpg.configuration.builder import build_config
from ddpg.configuration.grids import grid_to_json, load_grid, trials
from ddpg.configuration.models import RunConfig
from ddpg.configuration.presets import preset_names
from ddpg.run.events import Episode, Eval, Finished, Update

GRID = "seed-figure1"  # 12 configurations; at SEEDS seeds, a 360-run comparison
SEEDS = 30
RUNS, EPISODES = 2_000, 500  # the full mode's store
QUICK_RUNS, QUICK_EPISODES = 2_000, 100
EVAL_EVERY = 10  # episodes; Figure 1's presets evaluate every 2,000 steps of 200-step episodes
UPDATE_EVERY = 5  # episodes between loss rows
DAY = 86_400.0

# The run store's targets, in wall seconds, interpreter start included.
RUNS_TARGET_S = 1.0
COMPARE_TARGET_S = 10.0

# A return curve's start and plateau by env, roughly what the shipped presets reach.
RETURN_RANGES = {"Pendulum-v1": (-1450.0, -180.0), "BipedalWalker-v3": (-110.0, 250.0)}
DEFAULT_RANGE = (-50.0, 2500.0)  # the MuJoCo envs
DISTANCE_ENVS = ("BipedalWalker", "HalfCheetah", "Hopper", "Walker2d")


def run_events(config: RunConfig, episodes: int, rng: np.random.Generator, status: str = "finished"):
    """A run's events as training reports them: an episode each 200 steps, an evaluation every
    EVAL_EVERY episodes, losses every UPDATE_EVERY, the run's end. The draws are made up front,
    as arrays: per-episode random scalars would take most of the generator's time."""
    start, top = RETURN_RANGES.get(config.env.id, DEFAULT_RANGE)
    pace = rng.uniform(8.0, 40.0)  # episodes to learn
    top = top - abs(top - start) * rng.uniform(0.0, 0.15)
    noise = abs(top - start) * 0.05
    t = np.arange(1, episodes + 1)
    returns = (start + (top - start) * (1 - np.exp(-t / pace)) + rng.normal(0.0, noise, episodes)).tolist()
    rates = rng.uniform(250.0, 400.0, episodes).tolist()
    good = np.cumsum(rng.random(episodes) < 0.3).tolist()
    distances = (t * 0.1 + rng.random(episodes)).tolist() if config.env.id.startswith(DISTANCE_ENVS) else None
    eval_returns = rng.normal(0.0, noise, (episodes // EVAL_EVERY + 1, config.train.eval_episodes))
    losses = rng.uniform(0.1, 5.0, episodes).tolist()
    stratified = config.buffer.strategy.kind == "stratified"
    length, size = 200, config.buffer.size
    for ep, ret in enumerate(returns, 1):
        step = ep * length
        if stratified:
            fill = {"good": min(good[ep - 1] * length, size), "bad": min(step - good[ep - 1] * length, size)}
        else:
            fill = {"all": min(step, size)}
        if ep % UPDATE_EVERY == 0:
            yield Update(step, 50, losses[ep - 1], -ret / 100, ret / 100)
        if ep % EVAL_EVERY == 0:
            draws = ret + eval_returns[ep // EVAL_EVERY]
            yield Eval(step, ep, float(draws.mean()), float(draws.std()), ret / 10, ret / 11,
                       tuple(draws.tolist()), 128)
        yield Episode(ep, step, ret, length, fill, ret - noise if stratified and ep > 2 else None, rates[ep - 1],
                      None if distances is None else distances[ep - 1])
    yield Finished(status, episodes * length, episodes, None if status == "finished" else "stopped")


def _provenance(config: RunConfig) -> dict:
    return {"precision": "float32" if config.agent.matmul == "float32" else "bfloat16", "cpu_bf16": False,
            "device": "cpu", "torch": "2.x", "gymnasium": "1.x", "numpy": "2.x", "python": "3.x"}


def _preset_configs(episodes: int) -> list[RunConfig]:
    """The shipped presets (those that validate here), each set to ``episodes``."""
    out = []
    for name in preset_names():
        try:
            out.append(build_config(name, {"train": {"episodes": episodes, "steps": None}}))
        except Exception:  # a preset this install cannot build is no part of the store
            continue
    return out


@dataclass
class Store:
    runs_dir: Path
    sweep_id: str
    runs: int
    episodes: int
    compared: int  # the sweep's runs
    configurations: int
    seconds: float


def make_store(runs_dir: Path, runs: int = RUNS, episodes: int = EPISODES, seeds: int = SEEDS,
               seed: int = 0) -> Store:
    """Write ``runs`` runs of ``episodes`` episodes into a new store at ``runs_dir``: first the
    older runs of the shipped presets, created over the last 90 days, then the Figure 1 sweep
    of 12 x ``seeds`` runs (fewer than ``runs`` where ``runs`` is smaller)."""
    started = time.perf_counter()
    rng = np.random.default_rng(seed)
    planned = trials(load_grid(GRID), [{"train": {"episodes": episodes}}], seeds)[:runs]
    presets = _preset_configs(episodes)
    others = runs - len(planned)
    now = time.time()
    with RunStore(runs_dir) as store:
        for i in range(others):
            config = presets[i % len(presets)].model_copy(deep=True)
            config.train.seed = i // len(presets)
            created = now - 90 * DAY + i * (89 * DAY / max(others, 1))
            run_id = time.strftime("%Y%m%d-%H%M%S", time.localtime(created)) + f"-{i:06x}"
            status = "failed" if i % 50 == 7 else "interrupted" if i % 40 == 3 else "finished"
            with store.transaction():
                store.insert_run(run_id, config, "running", created)
            store.set_provenance(run_id, _provenance(config))
            length = episodes if status == "finished" else max(1, episodes // 3)
            store.record_all(run_id, run_events(config, length, rng, status))
        records = SweepRecords(store)
        sweep_id = records.create(GRID, grid_to_json(load_grid(GRID)), planned)
        for trial in records.trials(sweep_id):
            config = planned[trial.trial].config
            store.set_provenance(trial.run_id, _provenance(config))
            store.record_all(trial.run_id, run_events(config, episodes, rng))
        records.set_status(sweep_id, "finished")
    configurations = len({t.configuration for t in planned})
    return Store(runs_dir, sweep_id, runs, episodes, len(planned), configurations, time.perf_counter() - started)


@dataclass
class Timing:
    name: str
    command: list[str]
    seconds: list[float] = field(default_factory=list)  # wall
    target: float | None = None
    error: str | None = None
    cpu_seconds: list[float] = field(default_factory=list)  # the process's own user + system time

    @property
    def median(self) -> float:
        return statistics.median(self.seconds)


def _timed(argv: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Wall and CPU seconds of one run of ``argv``; CPU time, which other processes on a
    shared machine stretch less than wall time, says what the command costs on a quiet one."""
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    proc = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=600)
    seconds = time.perf_counter() - started
    done = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"exit {proc.returncode}: {(proc.stderr.strip().splitlines() or [''])[-1]}")
    return seconds, done.ru_utime - used.ru_utime + done.ru_stime - used.ru_stime


def commands(store: Store, out: Path) -> list[Timing]:
    """What is timed: the interpreter importing the CLI (the floor of every command), then the
    commands as a user types them (``ddpg-tui`` stands for the console script)."""
    d = ["--runs-dir", str(store.runs_dir)]
    png, csv = str(out / "figure1.png"), str(out / "figure1.csv")
    compare_target = COMPARE_TARGET_S if store.compared >= 360 and store.episodes >= EPISODES else None
    runs_target = RUNS_TARGET_S if store.runs >= RUNS else None
    return [
        Timing("python -c 'import app.cli'", [sys.executable, "-c", "import app.cli"]),
        Timing("ddpg-tui --version", [CLI, "--version"]),
        Timing("ddpg-tui runs", [CLI, "runs", *d], target=runs_target),
        Timing("ddpg-tui runs --all", [CLI, "runs", "--all", *d]),
        Timing("ddpg-tui runs --json", [CLI, "runs", "--json", *d]),
        Timing(f"ddpg-tui compare SWEEP_ID ({store.compared} runs)", [CLI, "compare", store.sweep_id, *d]),
        Timing(f"ddpg-tui compare SWEEP_ID --png --csv ({store.compared} runs)",
               [CLI, "compare", store.sweep_id, "--png", png, "--csv", csv, *d], target=compare_target),
    ]


def measure(store: Store, repeats: int = 3, log=print, env: dict[str, str] | None = None) -> list[Timing]:
    """Each command ``repeats`` times, the commands interleaved, in fresh processes (in
    ``env``, default this process's)."""
    out = Path(tempfile.mkdtemp(prefix="store-scale-out-"))
    timings = commands(store, out)
    env = {**cli_env(store.runs_dir), **(env or {})}
    try:
        for r in range(repeats):
            for t in timings if r % 2 == 0 else timings[::-1]:
                if t.error:
                    continue
                try:
                    wall, cpu = _timed(t.command, env)
                    t.seconds.append(wall)
                    t.cpu_seconds.append(cpu)
                except (RuntimeError, subprocess.TimeoutExpired) as exc:
                    t.error = str(exc)
                log(f"[{r + 1}/{repeats}] {t.name}: " + (t.error or f"{wall:.2f} s ({cpu:.2f} CPU s)"))
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return timings


def store_indexes(runs_dir: Path) -> list[str]:
    """The store's own indexes (SQLite's automatic primary-key ones left out), as created."""
    with RunStore(runs_dir, create=False) as store:
        return [r[0] for r in store.db.execute(
            "SELECT sql FROM sqlite_master WHERE type = 'index' AND sql IS NOT NULL ORDER BY name")]


@dataclass
class Result:
    store: Store
    timings: list[Timing]
    indexes: list[str]

    def ratio_lines(self) -> list[str]:
        """The lines for "Ratios against the targets"."""
        lines = []
        size = f"store of {self.store.runs:,} runs x {self.store.episodes} episodes"
        for t in self.timings:
            if t.target is None:
                continue
            if t.error or not t.seconds:
                lines.append(f"{size}, {t.name}: failed ({t.error})")
                continue
            mark = "PASS" if t.median <= t.target else "FAIL"
            lines.append(f"{size}, {t.name}: {t.median:.2f} s wall (target <= {t.target:g} s: {mark}; repeats "
                         f"{min(t.seconds):.2f}-{max(t.seconds):.2f} s, interpreter start included)")
        return lines

    def section(self) -> list[str]:
        """The "Run store at scale" section of BENCHMARKS.md."""
        from app.cli.records import RUNS_LIMIT

        s = self.store
        repeats = max((len(t.seconds) for t in self.timings), default=0)
        out = ["## Run store at scale", "",
               f"A store of {s.runs:,} runs x {s.episodes} episodes, the rows only, no training (`python -m "
               f"bench.store_scale`, written in {s.seconds:.0f} s through `RunStore`): {s.compared} of them one "
               f"sweep of the grid `{GRID}` ({s.configurations} configurations x "
               f"{s.compared // max(s.configurations, 1)} seeds, Figure 1), the rest runs of the shipped presets; "
               f"an evaluation every {EVAL_EVERY} episodes, losses every {UPDATE_EVERY}. Each command runs as a "
               "user runs it: the installed console script in a fresh process, interpreter start included, "
               f"output to a pipe at 120 columns, the commands interleaved; median of {repeats} repeat(s). "
               "`compare` reads the sweep's runs and writes the PNG and the CSV. CPU s: the process's own user and "
               "system time, which other load on the machine stretches less than wall time; the targets are "
               "judged on wall time.", "",
               "| command | median s | min-max s | median CPU s | target |", "| --- | ---: | ---: | ---: | --- |"]
        for t in self.timings:
            target = f"<= {t.target:g} s" if t.target is not None else ""
            if t.error or not t.seconds:
                out.append(f"| `{t.name}` | failed: {t.error} | | | {target} |")
            else:
                cpu = f"{statistics.median(t.cpu_seconds):.2f}" if t.cpu_seconds else ""
                out.append(f"| `{t.name}` | {t.median:.2f} | {min(t.seconds):.2f}-{max(t.seconds):.2f} | {cpu} | "
                           f"{target} |")
        out += ["", f"`ddpg-tui runs` lists the newest {RUNS_LIMIT} runs (`--limit N`, `--all`; `--json` prints every "
                "run); the dashboard's runs screen reads 100 at a time as the cursor comes near the end of "
                "those loaded, and every 2 s asks the store only whether anything changed. `compare` reads the "
                "curves of all its runs in one query. The indexes the store creates on open (a store made "
                "before them gets them when it is next opened); the primary keys index episodes, evaluations "
                "and losses by run:", "", *[f"- `{sql}`" for sql in self.indexes], ""]
        return out


def run(runs: int, episodes: int, repeats: int, seeds: int = SEEDS, runs_dir: Path | None = None,
        keep: bool = False, log=print) -> Result:
    """Make the store (in a temporary folder unless ``runs_dir``), time the commands."""
    root = Path(tempfile.mkdtemp(prefix="store-scale-")) if runs_dir is None else runs_dir
    try:
        store = make_store(root, runs, episodes, seeds)
        log(f"wrote {store.runs:,} runs x {store.episodes} episodes in {store.seconds:.1f} s to {root}")
        return Result(store, measure(store, repeats, log), store_indexes(root))
    finally:
        if not keep and runs_dir is None:
            shutil.rmtree(root, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.store_scale", description=__doc__.split("\n\n")[0])
    add_arguments(p, quick=True)
    p.add_argument("--dir", type=Path, metavar="DIR", help="make the store here (a folder without one) and keep it")
    p.add_argument("--keep", action="store_true", help="keep the temporary store and say where it is")
    args = p.parse_args(argv)
    if args.dir is not None and (args.dir / DB_NAME).exists():
        p.error(f"--dir: {args.dir} already holds a run store; give a new folder")
    log = lambda line: print(line, file=sys.stderr, flush=True)  # noqa: E731
    result = run_from_args(args, args.dir, args.keep, log)
    if result is None:
        p.error("--runs: at least 1")
    print("\n".join(result.section()))
    print("\n".join(f"- {line}" for line in result.ratio_lines()))
    return 1 if any(t.error for t in result.timings) else 0


def add_arguments(p: argparse.ArgumentParser, quick: bool) -> None:
    """The sizes, shared with ``ddpg-tui bench`` (which has its own ``--quick``)."""
    p.add_argument("--runs", type=int, metavar="N", help=f"runs in the store, 0 for none [{RUNS:,}]")
    p.add_argument("--episodes", type=int, metavar="N", help=f"episodes a run [{EPISODES}; --quick {QUICK_EPISODES}]")
    p.add_argument("--seeds", type=int, metavar="N", default=SEEDS,
                   help=f"seeds of the compared sweep's 12 configurations [{SEEDS}]")
    p.add_argument("--store-repeats", type=int, metavar="N", help="times each store command is timed [3; --quick 1]")
    if quick:
        p.add_argument("--quick", action="store_true", help=f"{QUICK_RUNS:,} runs x {QUICK_EPISODES} episodes")


def run_from_args(args: argparse.Namespace, runs_dir: Path | None = None, keep: bool = False,
                  log=print) -> Result | None:
    """The sizes the options give (None: ``--runs 0``, no store rows)."""
    runs = args.runs if args.runs is not None else QUICK_RUNS if args.quick else RUNS
    if runs == 0:
        return None
    episodes = args.episodes or (QUICK_EPISODES if args.quick else EPISODES)
    repeats = args.store_repeats or (1 if args.quick else 3)
    return run(runs, episodes, repeats, args.seeds, runs_dir, keep, log)


if __name__ == "__main__":
    raise SystemExit(main())
