"""``ddpg-tui sweeps``: listing, --json, --watch without a terminal, and an unknown id."""

import hashlib
import json
import shutil
import subprocess
import time
import uuid

import pytest
from conftest import CLI, run_cli
from sweep_helpers import PLAN, SWEEP_ID, make_sweep

pytestmark = pytest.mark.slow  # sweeps through the entry point and a terminal


@pytest.fixture
def sweep_dir(runs_dir):
    make_sweep(runs_dir)
    return runs_dir


def _database(runs_dir) -> str:
    return hashlib.sha256((runs_dir / "runs.sqlite").read_bytes()).hexdigest()


def test_sweeps_lists_the_sweeps(sweep_dir):
    done = run_cli("sweeps", "--runs-dir", str(sweep_dir))
    assert done.returncode == 0, done.stderr
    assert SWEEP_ID in done.stdout and "small.toml" in done.stdout and "3/6" in done.stdout

    done = run_cli("sweeps", "--json", runs_dir=sweep_dir)
    assert done.returncode == 0, done.stderr
    [record] = [json.loads(line) for line in done.stdout.splitlines()]
    assert {k: record[k] for k in ("sweep_id", "grid", "status", "finished", "trials")} == {
        "sweep_id": SWEEP_ID, "grid": "tests/small.toml", "status": "running", "finished": 3, "trials": 6}


def test_watch_without_a_terminal_prints_the_trials(sweep_dir):
    before = _database(sweep_dir)
    done = run_cli("sweeps", "--watch", SWEEP_ID, runs_dir=sweep_dir)  # stdout is a pipe: no dashboard
    assert done.returncode == 0, done.stderr
    assert "3/6 finished" in done.stdout and "60%" in done.stdout and "pending" in done.stdout
    assert "uniform" in done.stdout and "softmax" in done.stdout

    done = run_cli("sweeps", "--watch", SWEEP_ID, "--json", runs_dir=sweep_dir)
    assert done.returncode == 0, done.stderr
    records = [json.loads(line) for line in done.stdout.splitlines()]
    assert [(r["trial"], r["status"]) for r in records] == [(t, status) for t, (status, _) in PLAN.items()]
    assert records[2]["progress"] == pytest.approx(0.6)
    assert _database(sweep_dir) == before


@pytest.mark.parametrize("sweep_id", ["sweep-nope", "bad id!"])
def test_watching_an_unknown_sweep_exits_2_and_writes_nothing(sweep_dir, sweep_id):
    before = _database(sweep_dir)
    files = {p.name for p in sweep_dir.iterdir()}
    done = run_cli("sweeps", "--watch", sweep_id, runs_dir=sweep_dir)
    assert done.returncode == 2
    assert "cannot watch the sweep" in done.stderr and repr(sweep_id) in done.stderr
    assert "Traceback" not in done.stderr + done.stdout
    assert _database(sweep_dir) == before
    # A read-only reader of a WAL store leaves at most SQLite's (empty) -wal and -shm beside it.
    assert {p.name for p in sweep_dir.iterdir()} - files <= {"runs.sqlite-wal", "runs.sqlite-shm"}
    wal = sweep_dir / "runs.sqlite-wal"
    assert not wal.exists() or wal.stat().st_size == 0


def test_sweeps_without_a_store_exits_2(tmp_path):
    done = run_cli("sweeps", "--runs-dir", str(tmp_path / "nothing"))
    assert done.returncode == 2 and "no run store" in done.stderr
    assert not (tmp_path / "nothing").exists()


@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed")
def test_watch_in_a_terminal_opens_the_sweep_view(sweep_dir):
    socket = f"ddpg-tui-sweeps-{uuid.uuid4().hex[:8]}"  # a private tmux server
    tmux = lambda *args: subprocess.run(["tmux", "-L", socket, *args], capture_output=True, text=True)  # noqa: E731
    command = f"{CLI} sweeps --watch {SWEEP_ID} --runs-dir {sweep_dir}; echo exit=$?; sleep 30"
    tmux("new-session", "-d", "-s", "w", "-x", "100", "-y", "30", command)
    try:
        deadline, screen = time.monotonic() + 60, ""
        expected = ("b Band", "3/6 finished", "return, mean of 10 over seeds")
        while time.monotonic() < deadline and not all(text in screen for text in expected):
            time.sleep(0.3)  # the first frames may lack the title or the chart's legend
            screen = tmux("capture-pane", "-p", "-t", "w").stdout
        assert "3/6 finished" in screen and "return, mean of 10 over seeds" in screen, screen
        tmux("send-keys", "-t", "w", "q")
        while time.monotonic() < deadline and "exit=" not in screen:
            time.sleep(0.3)
            screen = tmux("capture-pane", "-p", "-t", "w").stdout
        assert "exit=0" in screen, screen
    finally:
        tmux("kill-server")
