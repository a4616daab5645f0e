"""Promises of `run` and `resume` through the installed entry point: the memory guard, the
headless fallback without a terminal, and a resume whose checkpoint is ahead of the store."""

from __future__ import annotations

import os
import pty
import select
import sqlite3
import subprocess
import time

import pytest
from conftest import CLI, TINY, run_cli
from test_faults import episode_rows

from app.headless import run_headless
from app.store import RunRow, RunStore
from ddpg.configuration.models import RunConfig

pytestmark = pytest.mark.slow  # the installed entry point, a training child

ALTERNATE_SCREEN = "\x1b[?1049h"  # what a full-screen app such as the dashboard writes first


def test_a_buffer_too_big_for_memory_exits_2_naming_buffer_size_and_writes_nothing(runs_dir, toy_envs):
    # HugeObservation-v0 (tests/toy_envs_site): 800 kB a transition, 800 GB for the default 1M buffer.
    out = run_cli("run", "--no-ui", "--env", "HugeObservation-v0", runs_dir=runs_dir)
    assert out.returncode == 2, out.stderr
    assert "buffer.size: 1,000,000 transitions of HugeObservation-v0 need" in out.stderr
    assert "of memory is available" in out.stderr and "Traceback" not in out.stderr
    assert not runs_dir.exists()  # no store, no run row, no run folder


def only_run(runs_dir) -> RunRow:
    with RunStore(runs_dir, create=False) as store:
        (run,) = store.runs()
    return run


def _read_until_closed(fd: int, timeout: float) -> str:
    """Everything written to a pty's other end until its last writer closes it."""
    chunks, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 1.0)
        if not ready:
            continue
        try:
            data = os.read(fd, 65536)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    else:
        raise AssertionError(f"the command was still writing after {timeout:.0f}s (a dashboard waiting for keys?)")
    return b"".join(chunks).decode("utf-8", "replace")


@pytest.mark.parametrize("terminal", ["stdin", "stdout"])
def test_run_without_a_terminal_on_both_ends_trains_headless_without_no_ui(runs_dir, terminal):
    """`run` opens the dashboard only where stdin and stdout are both terminals; with one of
    them a terminal and the other not, it trains headless as `--no-ui` does."""
    env = {**os.environ, "COLUMNS": "120", "DDPG_TUI_RUNS_DIR": str(runs_dir)}
    command = [CLI, "run", "--steps", "200", *TINY]
    main, other = pty.openpty()
    try:
        if terminal == "stdin":
            proc = subprocess.Popen(command, stdin=other, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                    env=env, text=True)
            os.close(other)
            stdout, _ = proc.communicate(timeout=300)
        else:
            proc = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=other, stderr=subprocess.DEVNULL,
                                    env=env)
            os.close(other)
            stdout = _read_until_closed(main, timeout=300)
        assert proc.wait(timeout=30) == 0
    finally:
        os.close(main)
        if proc.poll() is None:
            proc.kill()
    assert ALTERNATE_SCREEN not in stdout
    assert "last eval" in stdout  # the headless summary table
    run = only_run(runs_dir)
    assert run.status == "finished" and run.steps == 200


def test_resume_restarts_a_run_whose_checkpoint_is_ahead_of_the_stored_episodes(runs_dir):
    """A training process that outlived its driver can checkpoint episodes the store never
    got; resuming from there would lose them for good, so the run trains again from its start."""
    config = RunConfig.model_validate({
        "agent": {"hidden": [32, 32], "batch_size": 32},
        "train": {"steps": 400, "warmup_steps": 100, "eval_every": 200, "eval_episodes": 1, "seed": 5},
    })
    assert run_headless(config, runs_dir, json_out=False, tensorboard=False)[0] == "finished"
    run_id = only_run(runs_dir).run_id
    trained = episode_rows(runs_dir)
    assert [r[0] for r in trained] == [1, 2]  # and the checkpoint, taken at the end, holds both
    with sqlite3.connect(runs_dir / "runs.sqlite") as db:  # the store "never got" episode 2
        db.execute("DELETE FROM episodes WHERE run_id = ? AND episode > 1", (run_id,))
        db.execute("UPDATE runs SET status = 'interrupted' WHERE run_id = ?", (run_id,))
    db.close()

    out = run_cli("resume", run_id, "--no-ui", runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    assert f"{run_id}: its checkpoint is ahead of the stored episodes; the run starts over" in out.stderr
    assert only_run(runs_dir).status == "finished"
    assert episode_rows(runs_dir) == trained  # every episode once, trained again by the same seed
