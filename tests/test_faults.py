"""Real processes interrupted, killed and starved of disk; hostile files refused."""

import json
import random
import resource
import shutil
import signal
import sqlite3
import subprocess
from pathlib import Path

import pytest
import torch
from conftest import CLI, TINY, checkpoint_growth, run_cli

from app.store import RunStore
from ddpg.checkpoints.files import load_checkpoint

pytestmark = pytest.mark.slow  # real processes signalled, killed and starved of disk

# 8 Pendulum episodes, a checkpoint after each: the signals and kills below come by episode 6.
EPISODES = 8
RUN = ["run", "--no-ui", "--json", "--steps", str(200 * EPISODES), "--seed", "21", *TINY,
       "--set", "train.checkpoint_every=1", "--set", "buffer.size=700"]


def episode_rows(runs_dir: Path, run_id: str | None = None) -> list[tuple]:
    db = sqlite3.connect(runs_dir / "runs.sqlite")
    try:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        if run_id is None:
            (run_id,) = db.execute("SELECT run_id FROM runs").fetchone()
        return db.execute(
            "SELECT episode, step, return, length FROM episodes WHERE run_id = ? ORDER BY episode", (run_id,)
        ).fetchall()
    finally:
        db.close()


def only_run(runs_dir: Path) -> dict:
    (run,) = [json.loads(line) for line in run_cli("runs", "--json", runs_dir=runs_dir).stdout.splitlines()]
    return run


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> list[tuple]:
    runs = tmp_path_factory.mktemp("reference")
    out = run_cli(*RUN, runs_dir=runs)
    assert out.returncode == 0, out.stderr
    rows = episode_rows(runs)
    assert [r[0] for r in rows] == list(range(1, EPISODES + 1))
    return rows


def start(runs_dir: Path) -> subprocess.Popen:
    return subprocess.Popen([CLI, *RUN, "--runs-dir", str(runs_dir)], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)


def wait_for_event(proc: subprocess.Popen, awaited) -> dict:
    """The first JSON event on the run's stdout for which ``awaited(event)`` holds."""
    for line in proc.stdout:
        event = json.loads(line)
        if awaited(event):
            return event
    raise AssertionError("the run ended before the awaited event")


def wait_for_episode(proc: subprocess.Popen, episode: int) -> dict:
    return wait_for_event(proc, lambda e: e["event"] == "episode" and e["episode"] >= episode)


def assert_stopped_at_an_episode_end(runs_dir: Path, episode: int) -> None:
    """A graceful stop: the episode under way when signalled is finished and checkpointed
    (Pendulum's episodes are 200 steps)."""
    run = only_run(runs_dir)
    assert run["status"] == "interrupted" and run["message"] is None
    assert run["episodes"] == len(episode_rows(runs_dir)) >= episode
    assert run["checkpoint_step"] == run["steps"] == 200 * run["episodes"]


def resume_and_check(runs_dir: Path, reference: list[tuple]) -> None:
    run_id = only_run(runs_dir)["run_id"]
    out = run_cli("resume", run_id, "--no-ui", "--json", runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    assert only_run(runs_dir)["status"] == "finished"
    assert episode_rows(runs_dir) == pytest.approx(reference)  # each episode exactly once


@pytest.mark.parametrize("seed", [1, 2])
def test_sigint_at_a_random_episode_then_resume_matches(tmp_path, reference, seed):
    proc = start(tmp_path)
    episode = wait_for_episode(proc, random.Random(seed).randint(1, 5))["episode"]
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) == 130
    assert_stopped_at_an_episode_end(tmp_path, episode)
    resume_and_check(tmp_path, reference)


def test_sigterm_is_a_graceful_stop(tmp_path, reference):
    proc = start(tmp_path)
    wait_for_episode(proc, 2)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 130
    assert_stopped_at_an_episode_end(tmp_path, 2)
    resume_and_check(tmp_path, reference)


def test_a_second_signal_aborts_mid_episode_keeping_the_checkpoint(tmp_path, reference):
    proc = start(tmp_path)
    third = wait_for_episode(proc, 3)
    # A loss report of the fourth episode: it is under way, and a first signal alone would
    # let it finish (4 episodes stored, a checkpoint at its end).
    inside = wait_for_event(proc, lambda e: e["event"] == "update" and e["step"] > third["step"])
    # Two SIGINTs sent back to back may merge into one (a kind of signal is pending at most
    # once, and Python runs its handler once per pending kind). SIGTERM is the same
    # handler's "second one", and Python runs it right after SIGINT's.
    proc.send_signal(signal.SIGINT)
    proc.send_signal(signal.SIGTERM)
    rest = [json.loads(line) for line in proc.stdout]
    assert proc.wait(timeout=60) == 130
    assert [e["event"] for e in rest] == ["finished"]  # no episode end, no checkpoint after the signals
    run = only_run(tmp_path)
    assert run["status"] == rest[0]["status"] == "interrupted"
    assert run["message"] == rest[0]["message"] == "aborted by a second interrupt; the last checkpoint is kept"
    assert run["episodes"] == len(episode_rows(tmp_path)) == third["episode"]  # the fourth is dropped
    assert run["checkpoint_step"] == third["step"] < inside["step"]  # from before the steps trained last
    resume_and_check(tmp_path, reference)


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_sigkill_at_a_random_moment_leaves_a_sound_store_and_a_run_that_resumes(tmp_path, reference, seed):
    proc = start(tmp_path)
    wait_for_episode(proc, 1)
    # A random moment while it trains: after a random number of further events (7 an
    # episode: 4 loss reports, an evaluation, the episode's end, a checkpoint).
    for _ in range(random.Random(seed).randint(1, 24)):
        assert wait_for_event(proc, lambda e: True)["event"] != "finished", "the run ended before the kill"
    proc.kill()
    proc.wait(timeout=30)
    episode_rows(tmp_path)  # integrity_check passes
    resume_and_check(tmp_path, reference)


def test_a_run_killed_before_its_first_checkpoint_starts_over(tmp_path, reference):
    proc = start(tmp_path)
    # A loss report of the first episode (warm-up is 100 steps): nothing checkpointed yet.
    wait_for_event(proc, lambda e: e["event"] == "update" and e["step"] < 200)
    proc.kill()
    proc.wait(timeout=30)
    run_id = only_run(tmp_path)["run_id"]
    assert not (tmp_path / run_id / "latest.pt").exists() and episode_rows(tmp_path) == []
    resume_and_check(tmp_path, reference)  # from step 0 with the run's seed: the reference again


def test_disk_full_at_a_checkpoint_write_fails_the_run_and_keeps_the_previous_one(tmp_path):
    # Stratified: each episode adds its 200 slots' labels and pool entries to the header,
    # which grows by the same amount each checkpoint (the rows go to far smaller chunk files).
    # An evaluation ends each episode, so every checkpoint holds a best policy, as the probes' do.
    args = ["run", "--no-ui", "--strategy", "stratified", "--set", "train.warmup_steps=100",
            "--set", "train.checkpoint_every=1", "--set", "train.eval_every=200", "--set", "train.eval_episodes=1",
            "--set", "train.final_eval_episodes=1"]
    first, growth = checkpoint_growth(args, tmp_path)
    limit = int(first + 4.5 * growth)  # the header of episode 5 fits, episode 6's does not

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    runs = tmp_path / "runs"
    out = subprocess.run([CLI, *args, "--steps", "1600", "--runs-dir", str(runs)],
                         capture_output=True, text=True, preexec_fn=small_files, timeout=300)
    assert out.returncode == 1, out.stderr
    run = only_run(runs)
    assert run["status"] == "failed" and "cannot write checkpoint" in run["message"]
    assert "the previous checkpoint is kept" in run["message"]
    run_dir = runs / run["run_id"]
    kept = {str(p.relative_to(run_dir)) for p in run_dir.rglob("*") if p.is_file()
            and not p.name.startswith("events.out.tfevents.") and p.name != "config.toml"}  # the run's own files
    _, meta, state = load_checkpoint(run_dir / "latest.pt")
    named = {f"buffer/{name}" for name in state["buffer_files"]["manifest"]["chunks"]}
    assert kept == {"latest.pt", "best_policy.pt"} | named  # no partial, temp or unnamed chunk file beside it
    assert run["checkpoint_step"] == meta["step"] == 1000
    assert len(episode_rows(runs)) == 6
    out = run_cli("resume", run["run_id"], "--no-ui", runs_dir=runs)  # room again
    assert out.returncode == 0, out.stderr
    assert [r[0] for r in episode_rows(runs)] == [1, 2, 3, 4, 5, 6, 7, 8]


def test_unwritable_runs_dir_is_reported_before_training(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    out = run_cli("run", "--no-ui", "--steps", "200", runs_dir=blocker / "runs")
    assert out.returncode == 2 and "cannot use runs dir" in out.stderr


# -- hostile checkpoints and ids ----------------------------------------------------------

@pytest.fixture(scope="module")
def interrupted_original(tmp_path_factory) -> Path:
    runs = tmp_path_factory.mktemp("interrupted")
    proc = start(runs)
    wait_for_episode(proc, 2)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) == 130
    return runs


@pytest.fixture
def interrupted_run(interrupted_original, tmp_path) -> tuple[Path, str]:
    runs = tmp_path / "runs"
    shutil.copytree(interrupted_original, runs)
    return runs, only_run(runs)["run_id"]


class Payload:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (Path(self.marker),))


@pytest.mark.parametrize("kind", ["pickle", "truncated", "tampered", "wrong-shape"])
def test_damaged_checkpoints_are_refused_with_exit_1_and_nothing_run(interrupted_run, kind):
    runs_dir, run_id = interrupted_run
    marker = runs_dir / "pwned"
    path = runs_dir / run_id / "latest.pt"
    good = path.read_bytes()
    if kind == "pickle":
        torch.save({"format": "ddpg-tui-checkpoint/1", "x": Payload(marker)}, path)
    elif kind == "truncated":
        path.write_bytes(good[: len(good) // 2])
    elif kind == "tampered":
        state = torch.load(path, weights_only=True)
        state["meta_json"] = "{not json"
        torch.save(state, path)
    else:
        state = torch.load(path, weights_only=True)
        state["actor"]["net.0.weight"] = torch.zeros(5, 5)
        torch.save(state, path)
    before_rows = episode_rows(runs_dir)
    before_file = path.read_bytes()
    out = run_cli("resume", run_id, "--no-ui", runs_dir=runs_dir)
    assert out.returncode == 1, out.stderr
    assert "damaged checkpoint" in out.stderr and "Traceback" not in out.stderr
    assert not marker.exists()
    assert episode_rows(runs_dir) == before_rows and path.read_bytes() == before_file
    assert only_run(runs_dir)["status"] == "interrupted"


@pytest.mark.parametrize("bad", ["../../etc/passwd", "..", "a/../../b"])
def test_path_like_ids_are_refused(runs_dir, bad):
    RunStore(runs_dir).close()
    for command in (["resume", bad], ["export", bad, "--csv", str(runs_dir / "x.csv")]):
        out = run_cli(*command, runs_dir=runs_dir)
        assert out.returncode == 2, out.stderr
        assert "not a run id" in out.stderr
    assert not (runs_dir / "x.csv").exists()


def test_resume_refuses_unknown_and_finished_runs(runs_dir):
    run_cli("run", "--no-ui", "--steps", "200", *TINY, runs_dir=runs_dir)
    out = run_cli("resume", "20990101-000000-abcdef", runs_dir=runs_dir)
    assert out.returncode == 2 and "no run" in out.stderr
    out = run_cli("resume", only_run(runs_dir)["run_id"], runs_dir=runs_dir)
    assert out.returncode == 2 and "already finished" in out.stderr
