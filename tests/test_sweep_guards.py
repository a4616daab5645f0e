"""One driver per sweep, a sweep in which a trial fails for real exits 1, and a second Ctrl-C
aborts a sweep: the local backend through the installed entry point, with the test envs of
tests/toy_envs_site."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from conftest import CLI, TINY, run_cli
from test_sweep import _episode_numbers, _store, _trials, _trials_so_far

pytestmark = pytest.mark.slow  # sweep drivers and their training children

GRID = """
description = "a trial whose simulator raises beside one that trains"
base = "pendulum-uniform"
seeds = 1
[set]
"buffer.size" = 2000
[[axes]]
field = "env.id"
values = ["GatedPendulum-v0", "ExplodingPendulum-v0"]
labels = ["gated", "exploding"]
"""


def wait_for_trials(runs_dir: Path, driver: subprocess.Popen, predicate, what: str, timeout: float = 300) -> list:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rows = _trials_so_far(runs_dir)
        if predicate(rows):
            return rows
        assert driver.poll() is None, f"the driver exited ({driver.returncode}) before {what}"
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def test_a_second_driver_is_refused_and_a_sweep_with_a_failed_trial_exits_1(runs_dir, tmp_path, toy_envs):
    grid = tmp_path / "grid.toml"
    grid.write_text(GRID)
    gate = tmp_path / "gate"  # GatedPendulum-v0 holds at its step 250 until this file exists
    env = {**os.environ, "DDPG_TUI_RUNS_DIR": str(runs_dir), "DDPG_TUI_TEST_GATE": str(gate), "COLUMNS": "120"}
    # Evaluations only at the end: the gated trial's episode 1 is stored before it holds.
    command = [CLI, "sweep", str(grid), "--steps", "1000", "--workers", "2", *TINY, "--set", "train.eval_every=100000"]
    log = tmp_path / "driver.log"  # a file, not a pipe nobody reads while the sweep runs
    with log.open("w") as stderr:
        driver = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=stderr, start_new_session=True)
    try:
        rows = wait_for_trials(runs_dir, driver, lambda rows: any(r["configuration"] == "gated" and r["episodes"] >= 1
                                                                  for r in rows), "the gated trial's first episode")
        sweep_id = rows[0]["sweep_id"]
        second = run_cli("sweep", "--resume", sweep_id, runs_dir=runs_dir)
        assert second.returncode == 2, second.stderr
        assert f"sweep {sweep_id} is being driven by another process" in second.stderr
        assert driver.poll() is None  # the first driver holds its sweep still

        gate.touch()
        driver.wait(timeout=300)
    finally:
        if driver.poll() is None:
            os.killpg(driver.pid, signal.SIGKILL)
            driver.wait(10)
    stderr = log.read_text()
    assert driver.returncode == 1, stderr
    assert "trials: 1 failed, 1 finished" in stderr
    gated, exploding = _trials(runs_dir)
    assert gated["status"] == "finished"
    assert _episode_numbers(runs_dir, gated["run_id"]) == [1, 2, 3, 4, 5]  # once each: the second driver ran nothing
    assert exploding["status"] == "failed"
    with _store(runs_dir) as db:
        (message,) = db.execute("SELECT message FROM runs WHERE run_id = ?", (exploding["run_id"],)).fetchone()
        assert "RuntimeError: the simulator exploded at step 300" in message
        assert db.execute("SELECT status FROM sweeps").fetchone()[0] == "failed"


def test_a_second_interrupt_aborts_the_sweep_at_once_keeping_the_last_checkpoints(runs_dir, tmp_path, toy_envs):
    grid = tmp_path / "grid.toml"
    grid.write_text(GRID.replace('["GatedPendulum-v0", "ExplodingPendulum-v0"]', '["GatedPendulum-v0"]')
                    .replace('["gated", "exploding"]', '["gated"]'))
    # The gate never opens: a first Ctrl-C alone would wait for an episode end that never
    # comes, so only the abort path can end this sweep.
    env = {**os.environ, "DDPG_TUI_RUNS_DIR": str(runs_dir), "DDPG_TUI_TEST_GATE": str(tmp_path / "closed")}
    command = [CLI, "sweep", str(grid), "--steps", "1000", *TINY,
               "--set", "train.eval_every=100000", "--set", "train.checkpoint_every=1"]
    driver = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    try:
        wait_for_trials(runs_dir, driver, lambda rows: any(r["checkpoint_step"] for r in rows),
                        "episode 1's checkpoint")
        # SIGTERM is the same handler's second signal; two SIGINTs back to back may merge into one.
        driver.send_signal(signal.SIGINT)
        driver.send_signal(signal.SIGTERM)
        assert driver.wait(timeout=60) == 130
    finally:
        if driver.poll() is None:
            os.killpg(driver.pid, signal.SIGKILL)
            driver.wait(10)
    (gated,) = _trials(runs_dir)
    with _store(runs_dir) as db:
        sweep = db.execute("SELECT status, message FROM sweeps").fetchone()
        run = db.execute("SELECT status, message, checkpoint_step FROM runs").fetchone()
    assert tuple(sweep) == ("interrupted", "aborted by a second interrupt; trials keep their last checkpoints")
    assert run["status"] == "interrupted"
    assert _episode_numbers(runs_dir, gated["run_id"]) == [1]  # the held second episode is not stored
    assert run["checkpoint_step"] == 200  # episode 1's checkpoint is kept
