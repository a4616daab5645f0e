"""The fault soak: kill -9 at random moments, resume, and check that nothing was lost.

A local sweep of two strategies x N seeds has its driver or a training child killed K times
(`bench.soak_sweep`), and runs in the real dashboard are killed, the dashboard or its child
(`bench.soak_dashboard`); each time `sweep --resume` or `ddpg-tui resume` continues. At the
end every trial and run is finished, every episode is stored once (read back with
`ddpg-tui export`), the store passes PRAGMA integrity_check, and every run's returns equal
those of the same sweep run once without a fault.

    python -m bench.soak            # 8 trials, 20 kills, 2 in the dashboard: ~10-15 min on 2 cores
    python -m bench.soak --short    # 2 trials, 2 kills, 1 in the dashboard: what CI runs

Exit 0 when every check passed, 1 when one failed (the work folder is then kept).
"""

from __future__ import annotations

import argparse
import random
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from bench.soak_checks import EPISODE_LENGTH, SoakFailure
from bench.soak_dashboard import soak_dashboard
from bench.soak_sweep import soak_sweep


@dataclass(frozen=True)
class Mode:
    seeds: int  # per strategy: the sweep has 2 x seeds trials
    steps: int  # each trial's budget
    kills: int  # in the sweep
    dashboard_kills: int
    workers: int
    max_delay_s: float  # of a kill after the event it waits for


FULL = Mode(seeds=4, steps=6000, kills=20, dashboard_kills=2, workers=2, max_delay_s=3.0)
SHORT = Mode(seeds=1, steps=1200, kills=2, dashboard_kills=1, workers=2, max_delay_s=1.0)


def counted(n: int, thing: str) -> str:
    return f"{n} {thing}{'s' * (n != 1)}"


def say(line: str) -> None:
    print(line, flush=True)


def soak(mode: Mode, work: Path, seed: int) -> list[str]:
    """The report's lines; raises SoakFailure."""
    rng = random.Random(seed)
    started = time.monotonic()
    sweep = soak_sweep(work, mode.seeds, mode.steps, mode.workers, mode.kills, mode.max_delay_s, rng, say)
    dashboard = soak_dashboard(work, mode.steps, mode.dashboard_kills, mode.max_delay_s,
                               sweep.uninterrupted[("uniform", 0)], rng, say)
    took = time.monotonic() - started
    kills = sum(sweep.kills.values()) + sum(dashboard.kills.values())
    episodes = sweep.episodes + dashboard.episodes
    restarts = sweep.restarts + dashboard.restarts
    resumed = [episode for episode in restarts if episode > 0]
    each = ", ".join(f"{n} {victim}" for victim, n in sorted(sweep.kills.items()))
    each_dashboard = ", ".join(f"{n} {victim}" for victim, n in sorted(dashboard.kills.items()))
    return [
        f"sweep: {sweep.trials} trials x {mode.steps // EPISODE_LENGTH} episodes on {mode.workers} workers; "
        f"{counted(sum(sweep.kills.values()), 'kill')} survived ({each}), "
        f"{counted(sweep.resumes, 'resume')} (sweep --resume)",
        f"dashboard: {counted(dashboard.runs, 'run')} x {mode.steps // EPISODE_LENGTH} episodes; "
        f"{counted(sum(dashboard.kills.values()), 'kill')} survived ({each_dashboard}), "
        f"{counted(dashboard.runs, 'resume')} (ddpg-tui resume)",
        "checks: every trial and run finished; every episode stored once (ddpg-tui export); "
        "PRAGMA integrity_check ok; returns equal to the uninterrupted sweep's",
        f"restarts after a kill: {len(restarts)}, {len(resumed)} from a checkpoint (episodes "
        f"{min(resumed, default=0)} to {max(resumed, default=0)}), {len(restarts) - len(resumed)} from the start",
        f"kills survived: {kills}",
        f"episodes checked: {episodes}",
        f"time: {took:.0f} s",
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.soak", description=__doc__.splitlines()[0])
    parser.add_argument("--short", action="store_true", help="the CI mode: 2 trials, 2 kills, 1 in the dashboard")
    parser.add_argument("--seed", type=int, default=0, help="seeds the kills' moments and victims [0]")
    parser.add_argument("--kills", type=int, help="kills in the sweep [20; --short: 2]")
    parser.add_argument("--dir", type=Path, help="work folder, kept [a temporary one, removed if every check passed]")
    args = parser.parse_args(argv)
    mode = SHORT if args.short else FULL
    if args.kills is not None:
        if args.kills < 0:
            parser.error("--kills: must be at least 0")
        mode = Mode(**{**mode.__dict__, "kills": args.kills})
    work = args.dir or Path(tempfile.mkdtemp(prefix="ddpg-tui-soak-"))
    work.mkdir(parents=True, exist_ok=True)
    say(f"fault soak ({'short' if args.short else 'full'}, --seed {args.seed}) in {work}")
    try:
        report = soak(mode, work, args.seed)
    except (SoakFailure, TimeoutError) as exc:
        say(f"FAILED: {exc}")
        say(f"(kept {work})")
        return 1
    for line in report:
        say(line)
    if args.dir is None:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
