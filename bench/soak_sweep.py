"""The soak's sweep: a local sweep whose driver or training children are killed with kill -9
at random moments, each time followed by `sweep --resume`, then checked against the same
sweep run once without a fault.

A killed child's trial is recorded `failed` by its driver, which trains on; the soak then
stops that driver as a user would (SIGTERM: the other trials checkpoint at their episode
end) and resumes."""

from __future__ import annotations

import json
import random
import signal
import subprocess
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from bench.cli_process import run_cli, spawn_cli, tail
from bench.faults import kill9, parent_pid, store_rows, trainer_pids, trial_rows, wait_until
from bench.soak_checks import (EPISODE_LENGTH, SoakFailure, check_finished, check_integrity, check_returns,
                               exported_returns)

# The trials' settings: tiny networks, a checkpoint every second episode. The dashboard's
# run uses them too, so that it trains exactly as the sweep's (uniform, seed 0) trial.
SETTINGS = {
    "buffer.size": 5000,
    "train.checkpoint_every": 2,
    "train.threads": 1,
    "agent.hidden": [32, 32],
    "agent.batch_size": 32,
    "train.warmup_steps": 100,
    "train.eval_every": 1000,
    "train.eval_episodes": 1,
    "train.log_every": 50,
}
CONFIGURATIONS = '''
[[axes]]
field = "buffer.strategy"
values = [{ kind = "uniform" }, { kind = "softmax", beta = 0.5 }]
labels = ["uniform", "softmax"]
'''
STARTUP_KILL = 0.2  # the share of kills at a random moment of a driver's start-up, before its first episode
GRACE_S = 1800.0  # for any awaited event: generous, as a machine busy with other work is slow
NEAR_THE_END = 2  # episodes of the whole sweep still to train when a kill stops waiting


def grid_text(seeds: int) -> str:
    sets = "\n".join(f'"{name}" = {value}' for name, value in SETTINGS.items())
    return (f'description = "the fault soak: two strategies x {seeds} seeds"\nbase = "pendulum-uniform"\n'
            f"seeds = {seeds}\n[set]\n{sets}\n{CONFIGURATIONS}")


@dataclass
class SweepSoak:
    trials: int = 0
    episodes: int = 0  # checked, over all trials
    kills: Counter = field(default_factory=Counter)  # victim -> kills survived
    resumes: int = 0
    restarts: list[int] = field(default_factory=list)  # the episode each trial restarted from after a fault
    uninterrupted: dict[tuple[str, int], list[float]] = field(default_factory=dict)  # (configuration, seed) -> returns
    started: set[str] = field(default_factory=set)  # run ids some driver has started

    def note_restarts(self, driver: "Driver") -> None:
        for run_id, episode in driver.started():
            if run_id in self.started:
                self.restarts.append(episode)
            self.started.add(run_id)


class Driver:
    """One `ddpg-tui sweep` process of the soak, with its --json lines in a log."""

    def __init__(self, args: list[str], runs_dir: Path, log: Path):
        self.runs_dir, self.log = runs_dir, log
        self.process = spawn_cli([*args, "--json"], runs_dir, log)

    @property
    def pid(self) -> int:
        return self.process.pid

    def count(self, event: str) -> int:
        """How many ``event`` lines the driver has written so far."""
        return self.log.read_text().count(f'"event": "{event}"')

    def started(self) -> list[tuple[str, int]]:
        """(run id, the episode it started from) of each trial it started."""
        return started_from(self.log.read_text())

    def children(self) -> list[tuple[str, int]]:
        """(run id, pid) of its training children: each holds its trial's lock (as an orphan
        of an earlier driver may, still finishing)."""
        running = [r["run_id"] for r in trial_rows(self.runs_dir) if r["status"] == "running"]
        return [(run_id, pid) for run_id in running for pid in trainer_pids(self.runs_dir / run_id)
                if parent_pid(pid) == self.pid]

    def kill_all(self) -> None:
        """The soak failed: no driver or child of it may go on training."""
        for _, pid in self.children():
            kill9(pid)
        kill9(self.pid)
        self.process.wait()

    def check_running(self) -> None:
        if self.process.poll() is not None:
            code = self.process.returncode
            hint = "give the trials a bigger budget" if code == 0 else tail(self.log.with_suffix(".err"))
            raise SoakFailure(f"the sweep driver exited {code} by itself, before its kill: {hint}")

    def wait(self, expected: set[int], timeout: float = GRACE_S) -> int:
        try:
            code = self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            raise SoakFailure(f"the sweep driver did not end within {timeout:.0f} s: "
                              f"{tail(self.log.with_suffix('.err'))}") from None
        if code not in expected:
            raise SoakFailure(f"the sweep driver exited {code}, not one of {sorted(expected)}: "
                              f"{tail(self.log.with_suffix('.err'))}")
        return code


def started_from(json_lines: str) -> list[tuple[str, int]]:
    """(run id, start_episode) of each run_started line: 0 for a run that starts from the beginning."""
    started = []
    for line in json_lines.splitlines():
        if '"event": "run_started"' in line:
            try:
                event = json.loads(line)
            except ValueError:  # the last line of a driver killed while writing it
                continue
            started.append((event["run_id"], event["start_episode"]))
    return started


def random_moment(driver: Driver, rng: random.Random, max_delay_s: float, episodes_left) -> None:
    """Mostly a random time after one of the driver's first checkpoints (so that a resume
    has one to continue from); sometimes in its start-up. Never later than NEAR_THE_END
    episodes before the sweep's last (``episodes_left()`` counts them): a kill after a child
    has stored its last episode would find nothing left to lose or to resume."""
    if rng.random() < STARTUP_KILL:
        time.sleep(rng.uniform(0, max_delay_s))
        return
    checkpoints = rng.randint(1, 2)
    wait_until(lambda: driver.count("checkpoint") >= checkpoints or driver.process.poll() is not None
               or episodes_left() <= NEAR_THE_END, f"checkpoint {checkpoints} of a sweep driver", timeout=GRACE_S)
    deadline = time.monotonic() + rng.uniform(0, max_delay_s)
    while time.monotonic() < deadline and episodes_left() > NEAR_THE_END:
        time.sleep(0.02)


def kill_a_child(driver: Driver, rng: random.Random) -> str:
    """kill -9 one of the driver's training children, once the driver has recorded its
    trial's end; returns the run id."""
    children = wait_until(lambda: driver.children() or driver.process.poll() is not None, "a training child",
                          timeout=GRACE_S)
    driver.check_running()
    run_id, pid = rng.choice(children)
    kill9(pid)
    wait_until(lambda: [r for r in store_rows(driver.runs_dir, "SELECT status FROM runs WHERE run_id = ?", (run_id,))
                        if r["status"] != "running"], f"the driver's record of {run_id}'s end", timeout=GRACE_S)
    return run_id


def check_ended_before_the_signal(runs_dir: Path, driver: Driver) -> None:
    """SIGTERM's default action is allowed only to a driver that had recorded the sweep's end
    and was exiting (its handler is gone by then): the other trials had finished meanwhile."""
    (sweep,) = store_rows(runs_dir, "SELECT status FROM sweeps")
    if sweep["status"] == "running":
        raise SoakFailure("SIGTERM killed the sweep driver mid-sweep, not a graceful stop: "
                          f"{tail(driver.log.with_suffix('.err'))}")


def victims(kills: int, rng: random.Random) -> list[str]:
    """As many driver kills as child kills (one more of either for an odd count), in a random order."""
    chosen = ["driver", "training child"] * (kills // 2) + [rng.choice(["driver", "training child"])] * (kills % 2)
    rng.shuffle(chosen)
    return chosen


def soak_sweep(work: Path, seeds: int, steps: int, workers: int, kills: int, max_delay_s: float,
               rng: random.Random, say) -> SweepSoak:
    grid = work / "soak.toml"
    grid.write_text(grid_text(seeds))
    args = ["--steps", str(steps), "--workers", str(workers)]
    result = SweepSoak()

    say(f"the uninterrupted sweep: {2 * seeds} trials x {steps:,} steps")
    reference = work / "uninterrupted"
    done = run_cli(["sweep", str(grid), *args], reference)
    if done.returncode != 0:
        raise SoakFailure(f"the uninterrupted sweep exited {done.returncode}: {done.stderr[-2000:]}")
    result.uninterrupted = returns_by_trial(reference, steps, work / "uninterrupted.csv")

    runs = work / "sweep"
    driver = Driver(["sweep", str(grid), *args], runs, work / "driver-00.jsonl")
    try:
        sweep_id = wait_until(lambda: [r["sweep_id"] for r in trial_rows(runs)][:1], "the sweep's rows",
                              timeout=GRACE_S)[0]
        total = 2 * seeds * (steps // EPISODE_LENGTH)

        def episodes_left() -> int:
            return total - sum(r["episodes"] for r in trial_rows(runs))

        for n, victim in enumerate(victims(kills, rng), 1):
            random_moment(driver, rng, max_delay_s, episodes_left)
            driver.check_running()
            if victim == "driver":
                kill9(driver.pid)
                driver.wait({-signal.SIGKILL})
                what = "the driver"
            else:
                what = f"the training child of {kill_a_child(driver, rng)}"
                driver.process.send_signal(signal.SIGTERM)  # as a user stops it, to resume the failed trial
                if driver.wait({1, 130, -signal.SIGTERM}) == -signal.SIGTERM:
                    check_ended_before_the_signal(runs, driver)
            result.kills[victim] += 1
            result.note_restarts(driver)
            stored = sum(r["episodes"] for r in trial_rows(runs))
            say(f"  kill {n}/{kills}: {what}, with {stored} episodes stored; sweep --resume")
            driver = Driver(["sweep", "--resume", sweep_id, "--workers", str(workers)], runs,
                            work / f"driver-{n:02d}.jsonl")
            result.resumes += 1
        driver.wait({0})
        result.note_restarts(driver)
    except BaseException:
        if driver.process.poll() is None:
            driver.kill_all()
        raise

    trials = trial_rows(runs)
    check_finished(runs, [t["run_id"] for t in trials])
    (sweep,) = store_rows(runs, "SELECT status FROM sweeps")
    if sweep["status"] != "finished":
        raise SoakFailure(f"the sweep is {sweep['status']}, not finished")
    check_integrity(runs)
    returns = returns_by_trial(runs, steps, work / "sweep.csv")
    for key, uninterrupted in result.uninterrupted.items():
        check_returns(f"trial {key}", returns.get(key, []), uninterrupted)
    result.trials, result.episodes = len(trials), sum(len(r) for r in returns.values())
    return result


def returns_by_trial(runs_dir: Path, steps: int, csv_path: Path) -> dict[tuple[str, int], list[float]]:
    """(configuration, seed) -> the trial's returns, read back with `ddpg-tui export`."""
    trials = trial_rows(runs_dir)
    returns = exported_returns(runs_dir, [t["run_id"] for t in trials], steps // EPISODE_LENGTH, csv_path)
    return {(t["configuration"], t["seed"]): returns[t["run_id"]] for t in trials}
