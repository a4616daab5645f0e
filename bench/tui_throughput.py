"""Training throughput with the dashboard open vs headless, and key latency while training.

    .venv/bin/python bench/tui_throughput.py --preset pendulum-uniform --steps 4000 --repeats 2

Both runs use the same preset, overrides and length. The dashboard runs in a real terminal
(tmux, 160x48 by default) so that drawing costs what it costs a user. Throughput is read
back from the run store two ways:

- training steps/s: env steps over the time the trainer spent in episodes (what the
  trainer reports per episode; it leaves out evaluations, identical in both modes);
- wall steps/s: steps over the run's life in the store. The dashboard's figure includes
  spawning the training child (importing torch, ~2-3 s), which the headless run does
  before its clock starts, so this ratio understates the dashboard on short runs.

Key latency: while the dashboard trains, ``?`` is sent and the pane polled until the help
screen shows, and ``p`` until the status line says paused (tmux's own delay included, a few
ms; Escape is not timed, since terminals make a bare Escape wait out an escape sequence).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOCKET = f"ddpg-bench-{os.getpid()}"  # a private tmux server: never touch anyone else's sessions
CLI = shutil.which("ddpg-tui", path=str(Path(sys.executable).parent)) or "ddpg-tui"


def run_metrics(runs_dir: Path) -> dict:
    db = sqlite3.connect(runs_dir / "runs.sqlite")
    run_id, status, steps, created, updated = db.execute(
        "SELECT run_id, status, steps, created_at, updated_at FROM runs").fetchone()
    rows = db.execute("SELECT length, steps_per_second FROM episodes WHERE run_id = ?", (run_id,)).fetchall()
    db.close()
    seconds = sum(length / sps for length, sps in rows if sps)
    return {"status": status, "steps": steps,
            "train_sps": sum(length for length, _ in rows) / seconds if seconds else float("nan"),
            "wall_sps": steps / (updated - created)}


def headless(args, runs_dir: Path) -> dict:
    cmd = [CLI, "run", "--preset", args.preset, "--steps", str(args.steps), "--no-ui",
           "--runs-dir", str(runs_dir), *sum((["--set", s] for s in args.set), [])]
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
    return run_metrics(runs_dir)


def tmux(*a: str) -> str:
    return subprocess.run(["tmux", "-L", SOCKET, *a], capture_output=True, text=True, check=True).stdout


def wait_pane(session: str, predicate, timeout: float) -> float:
    started = time.perf_counter()
    while time.perf_counter() - started < timeout:
        if predicate(tmux("capture-pane", "-p", "-t", session)):
            return time.perf_counter() - started
        time.sleep(0.005)
    raise TimeoutError("the pane never showed what was waited for")


def status_of(runs_dir: Path) -> str | None:
    try:
        db = sqlite3.connect(runs_dir / "runs.sqlite")
        row = db.execute("SELECT status FROM runs").fetchone()
        db.close()
        return row[0] if row else None
    except sqlite3.Error:
        return None


def dashboard(args, runs_dir: Path, latencies: dict[str, list[float]]) -> dict:
    width, height = args.size.split("x")
    sets = " ".join(f"--set '{s}'" for s in args.set)
    command = f"unset COLUMNS LINES; {CLI} run --preset {args.preset} --steps {args.steps} --runs-dir {runs_dir} {sets}"
    session = f"bench-{time.monotonic_ns()}"
    tmux("new-session", "-d", "-s", session, "-x", width, "-y", height, "sh", "-c", command + "; sleep 600")
    try:
        wait_pane(session, lambda s: "steps/s" in s and "ep 1" in s, timeout=120)
        for _ in range(args.keys):
            if status_of(runs_dir) != "running":
                break
            # Timed: '?' until the help screen shows, 'p' until the status line says paused.
            # Escape is not timed: terminals make a bare Escape wait out an escape sequence.
            tmux("send-keys", "-t", session, "?")
            latencies["?"].append(wait_pane(session, lambda s: "What the charts show" in s, timeout=10))
            tmux("send-keys", "-t", session, "Escape")
            wait_pane(session, lambda s: "What the charts show" not in s, timeout=10)
            time.sleep(0.5)
            tmux("send-keys", "-t", session, "p")
            latencies["p"].append(wait_pane(session, lambda s: "❚❚ paused" in s, timeout=10))
            wait_pane(session, lambda s: "Resume" in s, timeout=10)
            tmux("send-keys", "-t", session, "p")
            wait_pane(session, lambda s: "❚❚ paused" not in s, timeout=10)
            time.sleep(0.5)
        while status_of(runs_dir) == "running":
            time.sleep(0.5)
        time.sleep(0.5)
        tmux("send-keys", "-t", session, "q")
    finally:
        subprocess.run(["tmux", "-L", SOCKET, "kill-session", "-t", session], capture_output=True)
    return run_metrics(runs_dir)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="pendulum-uniform")
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--set", action="append", default=[], help="dotted.field=value, as on the CLI")
    parser.add_argument("--repeats", type=int, default=2, help="alternating headless/dashboard pairs")
    parser.add_argument("--size", default="160x48", help="terminal size of the dashboard run")
    parser.add_argument("--keys", type=int, default=5, help="key presses timed per dashboard run")
    args = parser.parse_args()
    if not shutil.which("tmux"):
        sys.exit("tmux is needed to run the dashboard in a real terminal")

    results: dict[str, list[dict]] = {"headless": [], "dashboard": []}
    latencies: dict[str, list[float]] = {"?": [], "p": []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats):
            results["headless"].append(headless(args, Path(tmp) / f"h{i}"))
            results["dashboard"].append(dashboard(args, Path(tmp) / f"d{i}", latencies))

    print(f"preset {args.preset}, {args.steps:,} steps, overrides {args.set or 'none'}, "
          f"dashboard at {args.size}, {args.repeats} pair(s)")
    print(f"{'mode':<10} {'status':<10} {'training steps/s':>17} {'wall steps/s':>13}")
    for mode, rows in results.items():
        for r in rows:
            print(f"{mode:<10} {r['status']:<10} {r['train_sps']:>17,.1f} {r['wall_sps']:>13,.1f}")
    med = {m: {k: statistics.median(r[k] for r in rows) for k in ("train_sps", "wall_sps")}
           for m, rows in results.items()}
    print(f"ratio dashboard/headless (medians): training {med['dashboard']['train_sps'] / med['headless']['train_sps']:.3f}, "
          f"wall {med['dashboard']['wall_sps'] / med['headless']['wall_sps']:.3f}")
    for key, times in latencies.items():
        if times:
            ms = sorted(1000 * x for x in times)
            print(f"key latency of {key!r} over {len(ms)} presses (tmux polling included): "
                  f"median {statistics.median(ms):.0f} ms, max {ms[-1]:.0f} ms")


if __name__ == "__main__":
    main()
