"""The ray backend through the CLI: a sweep on a real local Ray whose trial's worker is
killed (Ray retries it), Ctrl-C and --resume, a bad --address, no Ray."""

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from conftest import CLI, TINY, run_cli
from test_sweep import SMALL_GRID, _episode_numbers

from bench.faults import kill9, store_rows, trainer_pids, trial_rows, wait_until
from ddpg.checkpoints.files import LATEST

STEPS = 2000  # 10 episodes per trial
RAY_START_S = 400  # for a trial's first episodes: Ray starts slowly on a busy machine

pytestmark = pytest.mark.slow  # sweeps on Ray


@pytest.fixture
def grid_file(tmp_path: Path) -> Path:
    path = tmp_path / "small.toml"
    path.write_text(SMALL_GRID)
    return path


@pytest.mark.parametrize("address, message", [
    ("127.0.0.1:1", "--address 127.0.0.1:1: no Ray cluster answers there"),
    ("nonsense", "--address nonsense: give auto or HOST:PORT"),
])
def test_a_bad_address_exits_2_and_writes_nothing(runs_dir, address, message):
    pytest.importorskip("ray")
    done = run_cli("sweep", "seed-figure1", "--backend", "ray", "--address", address, runs_dir=runs_dir, timeout=60)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr
    assert not runs_dir.exists()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def token_cluster():
    """A Ray head that wants a token, with its own port, temp dir and process group: what
    `ray start --head` on a cluster's head node is by default (token authentication)."""
    pytest.importorskip("ray")
    temp = Path(tempfile.mkdtemp(prefix="ray-", dir="/tmp"))  # Ray's socket paths must stay short
    port = free_port()
    env = {**os.environ, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": "0123456789abcdef" * 2, "HOME": str(temp)}
    ray = str(Path(sys.executable).with_name("ray"))
    head = subprocess.Popen([ray, "start", "--head", "--port", str(port), "--num-cpus", "1", "--temp-dir", str(temp / "r"),
                             "--include-dashboard=false", "--disable-usage-stats"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        _, err = head.communicate(timeout=180)
        assert head.returncode == 0, err
        yield f"127.0.0.1:{port}"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(head.pid, signal.SIGKILL)  # the head's daemons stay in the group `ray start` began
        shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.parametrize("token", ["wrong", "missing"])
def test_a_wrong_or_missing_ray_token_exits_2_and_writes_nothing(runs_dir, tmp_path, token_cluster, token):
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_AUTH")} | {"HOME": str(tmp_path)}
    if token == "wrong":
        env |= {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": "f" * 32}
    done = run_cli("sweep", "seed-figure1", "--backend", "ray", "--address", token_cluster, runs_dir=runs_dir,
                   timeout=120, env=env)
    assert done.returncode == 2, done.stderr
    assert f"--address {token_cluster}: cannot join the Ray cluster" in done.stderr
    assert "token" in done.stderr.lower()
    assert not runs_dir.exists()


def test_without_ray_the_message_says_how_to_install(runs_dir, tmp_path, monkeypatch):
    blocked = tmp_path / "no-ray" / "ray"  # found before site-packages: `import ray` fails as if absent
    blocked.mkdir(parents=True)
    (blocked / "__init__.py").write_text("raise ImportError(\"No module named 'ray'\")\n")
    monkeypatch.setenv("PYTHONPATH", str(blocked.parent))
    done = run_cli("sweep", "seed-figure1", "--backend", "ray", runs_dir=runs_dir)
    assert done.returncode == 2, done.stderr
    assert "pip install 'ddpg-tui[ray]'" in done.stderr
    assert not runs_dir.exists()


# -- faults: the small grid with one seed, two trials at once ------------------------------------

def returns_by_configuration(runs_dir: Path) -> dict[str, list[float]]:
    return {t["configuration"]: [r["return"] for r in store_rows(
        runs_dir, "SELECT return FROM episodes WHERE run_id = ? ORDER BY episode", (t["run_id"],))]
        for t in trial_rows(runs_dir)}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> dict[str, list[float]]:
    """The two trials' returns on the local backend, never interrupted: what every fault
    below must leave (a Ray trial trains as a local one does)."""
    root = tmp_path_factory.mktemp("uninterrupted")
    (root / "small.toml").write_text(SMALL_GRID)
    done = run_cli("sweep", str(root / "small.toml"), "--seeds", "1", "--steps", str(STEPS), "--workers", "2",
                   *TINY, runs_dir=root / "runs")
    assert done.returncode == 0, done.stderr
    return returns_by_configuration(root / "runs")


def start_ray_sweep(runs_dir: Path, grid_file: Path, out: Path) -> subprocess.Popen:
    """The driver, its --json lines into ``out`` and its stderr next to it."""
    env = {**os.environ, "DDPG_TUI_RUNS_DIR": str(runs_dir), "COLUMNS": "120"}
    args = [CLI, "sweep", str(grid_file), "--seeds", "1", "--steps", str(STEPS), "--backend", "ray", "--workers", "2",
            "--json", *TINY]
    with out.open("w") as stdout, out.with_suffix(".err").open("w") as stderr:
        return subprocess.Popen(args, env=env, stdout=stdout, stderr=stderr)


def wait_driver(driver: subprocess.Popen, out: Path) -> tuple[int, list[dict]]:
    """The driver's exit code and its stdout, every line of which must be JSON (also once
    Ray has reported a dead worker)."""
    try:
        code = driver.wait(540)  # Ray is slow to start and to stop on a busy machine
    finally:
        if driver.poll() is None:
            driver.kill()
    assert code in (0, 130), out.with_suffix(".err").read_text()
    return code, [json.loads(line) for line in out.read_text().splitlines()]


def each_trial_has(runs_dir: Path, episodes: int) -> list:
    rows = trial_rows(runs_dir)
    return rows if len(rows) == 2 and all(r["episodes"] >= episodes for r in rows) else []


def check_nothing_lost(runs_dir: Path, uninterrupted: dict[str, list[float]]) -> None:
    rows = trial_rows(runs_dir)
    assert [r["status"] for r in rows] == ["finished", "finished"], [r["message"] for r in rows]
    for r in rows:
        assert _episode_numbers(runs_dir, r["run_id"]) == list(range(1, STEPS // 200 + 1))
    assert returns_by_configuration(runs_dir) == uninterrupted


@pytest.mark.slow
def test_a_ray_sweep_trains_as_the_local_one_and_retries_a_killed_worker_from_its_checkpoint(
        runs_dir, grid_file, tmp_path, uninterrupted):
    """Every trial a Tune trial on a fresh local Ray, its --json lines (nothing else on
    stdout) and exit 0 as the local backend's, Tune's records in runs/ray/; and a trial whose
    worker is killed mid-run is retried by Ray from its last checkpoint, losing nothing."""
    pytest.importorskip("ray")
    out = tmp_path / "sweep.jsonl"
    driver = start_ray_sweep(runs_dir, grid_file, out)
    try:
        (victim,) = wait_until(lambda: [r for r in trial_rows(runs_dir) if r["trial"] == 0 and r["episodes"] >= 3],
                               "trial 0's third episode", timeout=RAY_START_S)
        (pid,) = trainer_pids(runs_dir / victim["run_id"])  # its Ray worker
        assert kill9(pid)
    except BaseException:
        driver.kill()
        raise
    code, lines = wait_driver(driver, out)
    assert code == 0
    assert {line["trial"] for line in lines if line["event"] == "episode"} == {0, 1}
    assert list((runs_dir / "ray").iterdir()), "Tune's experiment lives in the runs folder"

    events = [line for line in lines if line["trial"] == 0]
    first, retry = [i for i, line in enumerate(events) if line["event"] == "run_started"]
    before = events[first:retry]
    checkpointed = max(e["episode"] for e in before if e["event"] == "checkpoint")
    reached = max(e["episode"] for e in before if e["event"] == "episode")
    # The retry continued from the checkpoint the killed worker wrote last, not from the start:
    # at least the one reported before the last episode seen at the kill (one per episode),
    # at most the one after the last episode it reported.
    assert victim["episodes"] - 1 <= checkpointed <= events[retry]["start_episode"] <= reached
    check_nothing_lost(runs_dir, uninterrupted)


@pytest.mark.slow
def test_a_stopped_ray_sweep_leaves_every_trial_resumable_one_awaiting_its_retry_too(
        runs_dir, grid_file, tmp_path, uninterrupted):
    """Ctrl-C to the driver while one trial's worker is dead and Ray's retry of it has not
    begun: the retry finds the sweep stopping and returns at once. That trial must be
    `interrupted`, as the other is, and `--resume` on Ray must lose nothing. The worker is
    frozen (SIGSTOP) through the stop and killed after it, so the retry begins after the stop."""
    pytest.importorskip("ray")
    out = tmp_path / "sweep.jsonl"
    driver = start_ray_sweep(runs_dir, grid_file, out)
    frozen = None
    try:
        rows = wait_until(lambda: each_trial_has(runs_dir, 1), "an episode of each trial", timeout=RAY_START_S)
        # Freeze the trial further on: the other, which the stop ends gracefully, has more to go.
        victim, other = sorted(rows, key=lambda r: -r["episodes"])
        (frozen,) = trainer_pids(runs_dir / victim["run_id"])
        os.kill(frozen, signal.SIGSTOP)
        driver.send_signal(signal.SIGINT)
        wait_until(lambda: [r for r in trial_rows(runs_dir)
                            if r["trial"] == other["trial"] and r["status"] != "running"], "the other trial's stop")
        assert kill9(frozen)
    except BaseException:
        driver.kill()
        if frozen is not None:
            kill9(frozen)  # stopped, it would never exit
        raise
    code, _ = wait_driver(driver, out)
    assert code == 130
    stopped = {r["trial"]: r for r in trial_rows(runs_dir)}
    assert stopped[other["trial"]]["status"] == "interrupted"
    assert stopped[victim["trial"]]["status"] == "interrupted", stopped[victim["trial"]]["message"]
    assert "sweep --resume" in stopped[victim["trial"]]["message"]
    (sweep,) = store_rows(runs_dir, "SELECT sweep_id, status FROM sweeps")
    assert sweep["status"] == "interrupted"

    resumed = run_cli("sweep", "--resume", sweep["sweep_id"], "--backend", "ray", "--workers", "2", "--json",
                      runs_dir=runs_dir)
    assert resumed.returncode == 0, resumed.stderr
    lines = [json.loads(line) for line in resumed.stdout.splitlines()]
    starts = [line["start_episode"] for line in lines if line["event"] == "run_started"]
    assert len(starts) == 2 and min(starts) > 0, "both continued from a checkpoint"
    check_nothing_lost(runs_dir, uninterrupted)


@pytest.mark.slow
def test_a_retried_trial_that_cannot_see_its_checkpoint_fails_and_says_so(runs_dir, tmp_path):
    """As on a node that does not share the runs folder: the worker is frozen, its checkpoint
    taken away, then it is killed; each retry finds Ray's checkpoint but not the file."""
    pytest.importorskip("ray")
    grid = tmp_path / "one.toml"
    grid.write_text(SMALL_GRID.replace(', { kind = "softmax", beta = 0.5 }]', "]").replace(', "softmax"]', "]"))
    out = tmp_path / "sweep.jsonl"
    driver = start_ray_sweep(runs_dir, grid, out)
    try:
        (trial,) = wait_until(lambda: [r for r in trial_rows(runs_dir) if r["episodes"] >= 2], "episode 2",
                              timeout=RAY_START_S)
        run_dir = runs_dir / trial["run_id"]
        (worker,) = trainer_pids(run_dir)
        os.kill(worker, signal.SIGSTOP)
        (run_dir / LATEST).rename(tmp_path / LATEST)
        assert kill9(worker)
        code = driver.wait(RAY_START_S)
    finally:
        if driver.poll() is None:
            driver.kill()
    assert code == 1, out.with_suffix(".err").read_text()
    (failed,) = trial_rows(runs_dir)
    assert failed["status"] == "failed"
    assert "Ray gave up on the trial" in failed["message"]
    assert "the runs folder must be on storage that every Ray node shares" in failed["message"]

