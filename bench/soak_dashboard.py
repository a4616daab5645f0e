"""The soak's dashboard: `ddpg-tui run` in the real dashboard, on a pseudo-terminal, killed
with kill -9 at a random moment (the dashboard itself, or its training child), then
`ddpg-tui resume`; each run then checked against the sweep's uninterrupted (uniform, seed 0)
trial, which it trains exactly as."""

from __future__ import annotations

import fcntl
import json
import os
import pty
import random
import signal
import struct
import subprocess
import termios
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from bench.cli_process import CLI, cli_env, run_cli
from bench.faults import kill9, store_rows, trainer_pids, wait_until
from bench.soak_checks import (EPISODE_LENGTH, SoakFailure, check_finished, check_integrity, check_returns,
                               exported_returns)
from bench.soak_sweep import GRACE_S, SETTINGS, started_from

VICTIMS = ("dashboard", "training child")
ALTERNATE_SCREEN = b"\x1b[?1049h"
HEAD_BYTES = 1 << 16


@dataclass
class DashboardSoak:
    runs: int = 0
    episodes: int = 0
    kills: dict[str, int] = field(default_factory=dict)
    restarts: list[int] = field(default_factory=list)  # the episode each resumed run restarted from


class Terminal:
    """A process on a pseudo-terminal of ``columns`` x ``lines``; what it draws is read
    (and dropped) as it comes, so it never blocks on a full terminal."""

    def __init__(self, args: list[str], env: dict[str, str], columns: int = 120, lines: int = 36):
        master, slave = pty.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", lines, columns, 0, 0))
        env = {k: v for k, v in env.items() if k not in ("COLUMNS", "LINES")} | {"TERM": "xterm-256color"}
        self.process = subprocess.Popen(args, stdin=slave, stdout=slave, stderr=slave, env=env, start_new_session=True)
        os.close(slave)
        self.master = master
        self.head = bytearray()  # the first bytes drawn
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        while True:
            try:
                chunk = os.read(self.master, 65536)
            except OSError:  # the terminal's other end closed
                return
            if not chunk:
                return
            if len(self.head) < HEAD_BYTES:
                self.head += chunk[:HEAD_BYTES - len(self.head)]

    def full_screen(self) -> bool:
        """Whether it switched the terminal to the alternate screen, as the dashboard does
        (the headless fallback does not)."""
        return ALTERNATE_SCREEN in self.head

    def press(self, keys: str) -> None:
        os.write(self.master, keys.encode())

    def wait(self, timeout: float) -> int:
        try:
            return self.process.wait(timeout)
        finally:
            if self.process.poll() is None:
                self.process.kill()
                self.process.wait()
            self.reader.join(5)
            os.close(self.master)


def run_args(steps: int) -> list[str]:
    sets = [arg for name, value in SETTINGS.items() for arg in ("--set", f"{name}={json.dumps(value)}")]
    return ["run", "--preset", "pendulum-uniform", "--steps", str(steps), "--seed", "0", *sets]


def run_ids(runs_dir: Path) -> set[str]:
    return {r["run_id"] for r in store_rows(runs_dir, "SELECT run_id FROM runs")}


def stored_episodes(runs_dir: Path, run_id: str) -> int:
    rows = store_rows(runs_dir, "SELECT episodes, status FROM runs WHERE run_id = ?", (run_id,))
    return rows[0]["episodes"] if rows else 0


def run_status(runs_dir: Path, run_id: str) -> str:
    return store_rows(runs_dir, "SELECT status FROM runs WHERE run_id = ?", (run_id,))[0]["status"]


class TooLate(Exception):
    """The run finished before its kill: the dashboard stays open on a finished run, so the
    kill hit nothing that trained. Not a failure of the promise, but no test of it either."""


def kill_in_the_dashboard(runs_dir: Path, steps: int, victim: str, max_delay_s: float, rng: random.Random) -> str:
    """Train a run in the dashboard, kill -9 ``victim`` at a random moment; returns the run id."""
    before = run_ids(runs_dir)
    dashboard = Terminal([CLI, *run_args(steps)], cli_env(runs_dir))
    try:
        wait_until(lambda: dashboard.full_screen() or dashboard.process.poll() is not None, "the dashboard's screen",
                   timeout=GRACE_S)
        if not dashboard.full_screen():
            raise SoakFailure(f"`ddpg-tui run` on a terminal did not open the dashboard: {bytes(dashboard.head[-500:])}")
        (run_id,) = wait_until(lambda: run_ids(runs_dir) - before, "the dashboard's run", timeout=GRACE_S)
        episodes = rng.randint(2, max(2, steps // EPISODE_LENGTH // 2))  # past its first checkpoint
        wait_until(lambda: stored_episodes(runs_dir, run_id) >= episodes or dashboard.process.poll() is not None,
                   f"episode {episodes} in the dashboard", timeout=GRACE_S)
        time.sleep(rng.uniform(0, max_delay_s))
        if dashboard.process.poll() is not None:
            raise SoakFailure(f"the dashboard exited {dashboard.process.returncode} before the kill")
        if run_status(runs_dir, run_id) != "running":
            raise TooLate(run_id)
        if victim == "dashboard":
            kill9(dashboard.process.pid)
            if run_status(runs_dir, run_id) == "finished":  # it finished between the look and the kill
                raise TooLate(run_id)
            expected = -signal.SIGKILL
        else:
            (child,) = trainer_pids(runs_dir / run_id)
            kill9(child)
            wait_until(lambda: store_rows(runs_dir, "SELECT 1 FROM runs WHERE run_id = ? AND status = 'failed'",
                                          (run_id,)), "the dashboard's record of the killed child", timeout=GRACE_S)
            dashboard.press("q")  # nothing trains any more: the dashboard quits without asking
            expected = 1  # the run it started failed
    except BaseException:
        dashboard.process.kill()
        dashboard.wait(GRACE_S)
        raise
    code = dashboard.wait(GRACE_S)
    if code != expected:
        raise SoakFailure(f"the dashboard exited {code}, not {expected}, after its {victim} was killed")
    return run_id


def soak_dashboard(work: Path, steps: int, kills: int, max_delay_s: float, uninterrupted: list[float],
                   rng: random.Random, say) -> DashboardSoak:
    runs = work / "dashboard"
    result = DashboardSoak()
    killed = []
    for n in range(kills):
        victim = VICTIMS[n % len(VICTIMS)]
        try:
            run_id = kill_in_the_dashboard(runs, steps, victim, max_delay_s, rng)
        except TooLate as late:
            say(f"  (dashboard run {late} finished before its kill {n + 1}/{kills}: a new run, killed with no delay)")
            run_id = kill_in_the_dashboard(runs, steps, victim, 0.0, rng)
        result.kills[victim] = result.kills.get(victim, 0) + 1
        say(f"  dashboard kill {n + 1}/{kills}: its {victim}, with {stored_episodes(runs, run_id)} episodes stored; "
            "ddpg-tui resume")
        done = run_cli(["resume", run_id, "--no-ui", "--json"], runs)
        if done.returncode != 0:
            raise SoakFailure(f"ddpg-tui resume {run_id} exited {done.returncode}: {done.stderr[-2000:]}")
        result.restarts += [episode for _, episode in started_from(done.stdout)]
        killed.append(run_id)
    check_finished(runs, killed)
    check_integrity(runs)
    returns = exported_returns(runs, killed, steps // EPISODE_LENGTH, work / "dashboard.csv")
    for run_id in killed:
        check_returns(f"dashboard run {run_id}", returns[run_id], uninterrupted)
    result.runs, result.episodes = len(killed), sum(len(r) for r in returns.values())
    return result
