"""Grids and sweeps: expansion, the local backend through the CLI, bad input, a killed driver."""

import json
import os
import signal
import sqlite3
import subprocess
import tomllib
from pathlib import Path

import pytest
from conftest import CLI, TINY, run_cli, wait_until

from ddpg.configuration.builder import build_config
from ddpg.configuration.grids import GridError, configurations, load_grid, parse_grid, trials

SMALL_GRID = """
description = "two strategies, for tests"
base = "pendulum-uniform"
seeds = 2
[set]
"buffer.size" = 5000
"train.checkpoint_every" = 1
[[axes]]
field = "buffer.strategy"
values = [{ kind = "uniform" }, { kind = "softmax", beta = 0.5 }]
labels = ["uniform", "softmax"]
"""


FAULT_STEPS = 2000  # the fault tests' trials: 10 episodes, a stop or kill at episode 3 or 4 leaves room
FAULT_EPISODES = list(range(1, FAULT_STEPS // 200 + 1))


@pytest.fixture
def grid_file(tmp_path: Path) -> Path:
    path = tmp_path / "small.toml"
    path.write_text(SMALL_GRID)
    return path


def test_seed_figure1_is_the_reports_twelve_configurations():
    grid = load_grid("seed-figure1")
    names = [c.name for c in configurations(grid)]
    assert len(names) == 12 and grid.seeds == 30
    for c in configurations(grid):
        preset = build_config(f"fig1-{c.name}")
        assert c.config.model_copy(update={"description": ""}) == preset.model_copy(update={"description": ""})
    planned = trials(grid, seeds=3)
    assert [(t.configuration, t.seed) for t in planned[:4]] == [
        ("sb-uniform", 0), ("sb-uniform", 1), ("sb-uniform", 2), ("sb-softmax-b1", 0)]
    assert [t.config.train.seed for t in planned[:3]] == [0, 1, 2]


def test_seed_start_gives_a_fresh_block_of_seeds_from_the_grid_or_the_caller():
    grid = parse_grid({"seeds": 3, "seed_start": 20, "axes": [{"field": "buffer.size", "values": [5000, 6000]}]})
    assert [(t.configuration, t.seed, t.config.train.seed) for t in trials(grid)] == [
        ("5000", 20, 20), ("5000", 21, 21), ("5000", 22, 22), ("6000", 20, 20), ("6000", 21, 21), ("6000", 22, 22)]
    assert [t.seed for t in trials(grid, seeds=2, seed_start=0)] == [0, 1, 0, 1]
    assert [t.seed for t in trials(load_grid("fig1-claims"), seeds=2)] == [0, 1] * 4  # default: from 0


def test_bipedal_grid_expands():
    assert [c.name for c in configurations(load_grid("bipedal-strategies"))] == [
        "uniform", "softmax-b1", "strat-xm0.5-sr0.5", "per"]


@pytest.mark.parametrize("data, message", [
    ({"axes": [{"field": "buffer.size", "values": [1, 2], "labels": ["a"]}]}, "1 labels for 2 values"),
    ({"axes": [{"field": "buffer.sise", "values": [10]}]}, "configuration '10'.*sise"),
    ({"axes": [{"field": "buffer.size", "values": [0]}]}, "buffer.size"),
    ({"seeds": 0}, "seeds"),
    ({"seed_start": -1}, "seed_start"),
    ({"axis": []}, "axis"),
])
def test_bad_grids_name_the_field(data, message):
    with pytest.raises(GridError, match=message):
        configurations(parse_grid(data))


def _store(runs_dir: Path) -> sqlite3.Connection:
    db = sqlite3.connect(runs_dir / "runs.sqlite")
    db.row_factory = sqlite3.Row
    return db


def _trials(runs_dir: Path) -> list[sqlite3.Row]:
    with _store(runs_dir) as db:
        return db.execute("SELECT t.*, r.status, r.episodes, r.checkpoint_step FROM trials t JOIN runs r USING (run_id)"
                          " ORDER BY trial").fetchall()


def _trials_so_far(runs_dir: Path) -> list[sqlite3.Row]:
    """``_trials`` while a driver starts up: none before its store has its tables."""
    if not (runs_dir / "runs.sqlite").exists():
        return []
    try:
        return _trials(runs_dir)
    except sqlite3.OperationalError:  # the file exists, the schema is not written yet
        return []


def _episode_numbers(runs_dir: Path, run_id: str) -> list[int]:
    with _store(runs_dir) as db:
        return [r[0] for r in db.execute("SELECT episode FROM episodes WHERE run_id = ? ORDER BY episode", (run_id,))]


def check_small_sweep(runs_dir: Path, done: subprocess.CompletedProcess, first_seed: int = 0) -> list[sqlite3.Row]:
    """The small grid's 2 x 2 trials (seeds ``first_seed`` and the next) all finished, each
    with episodes 1..10 stored once, and the JSON lines on stdout (nothing else) tag every trial."""
    assert done.returncode == 0, done.stderr
    rows = _trials(runs_dir)
    a, b = first_seed, first_seed + 1
    assert [(r["configuration"], r["seed"]) for r in rows] == [("uniform", a), ("uniform", b), ("softmax", a), ("softmax", b)]
    for r in rows:
        assert r["status"] == "finished"
        assert _episode_numbers(runs_dir, r["run_id"]) == list(range(1, 11))
    lines = [json.loads(line) for line in done.stdout.splitlines()]
    assert {(line["trial"], line["configuration"]) for line in lines if line["event"] == "finished"} == {
        (0, "uniform"), (1, "uniform"), (2, "softmax"), (3, "softmax")}
    assert all(line["sweep_id"] == rows[0]["sweep_id"] for line in lines)
    return rows


def interrupt_sweep(runs_dir: Path, args: list[str], episodes: int) -> None:
    """Start `sweep ARGS`, Ctrl-C it once a trial has stored ``episodes`` episodes (graceful:
    the trials checkpoint at their episode end), and check it exits 130."""
    env = {**os.environ, "DDPG_TUI_RUNS_DIR": str(runs_dir), "COLUMNS": "120"}
    driver = subprocess.Popen([CLI, "sweep", *args], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_until(lambda: any(r["episodes"] >= episodes for r in _trials_so_far(runs_dir)),
                   what=f"a trial's episode {episodes} in the store")
        driver.send_signal(signal.SIGINT)
        assert driver.wait(60) == 130
    finally:
        if driver.poll() is None:
            driver.kill()


@pytest.mark.slow
def test_local_sweep_stores_every_trial_and_compares(runs_dir, grid_file, tmp_path):
    done = run_cli("sweep", str(grid_file), "--steps", "2000", "--seed-start", "5", "--workers", "2", "--json", *TINY,
                   runs_dir=runs_dir)
    rows = check_small_sweep(runs_dir, done, first_seed=5)  # --seed-start: a fresh block of seeds
    sweep_id = rows[0]["sweep_id"]
    seeds = {r["run_id"]: r["seed"] for r in rows}
    with _store(runs_dir) as db:  # each trial trained with its own seed, single-threaded
        for run_id, config_json, precision in db.execute("SELECT run_id, config_json, precision FROM runs"):
            assert json.loads(config_json)["train"]["seed"] == seeds[run_id]
            assert precision in ("float32", "bfloat16")  # each trial records what it trained with
            rerun = tomllib.loads((runs_dir / run_id / "config.toml").read_text())
            assert rerun["train"]["seed"] == seeds[run_id] and rerun["agent"]["matmul"] == precision

    csv = tmp_path / "cmp.csv"
    compared = run_cli("compare", sweep_id, "--csv", str(csv), runs_dir=runs_dir)
    assert compared.returncode == 0, compared.stderr
    assert "uniform" in compared.stdout and "softmax" in compared.stdout
    assert csv.read_text().count("\n") > 4

    again = run_cli("sweep", "--resume", sweep_id, runs_dir=runs_dir)
    assert again.returncode == 2 and "already finished" in again.stderr


@pytest.mark.slow
@pytest.mark.parametrize("args, message", [
    ([], "give a GRID"),
    (["no-such-grid"], "no grid 'no-such-grid'"),
    (["seed-figure1", "--resume", "sweep-x"], "not both"),
    (["seed-figure1", "--address", "auto"], "--address: only for --backend ray"),
    (["seed-figure1", "--set", "agent.gama=0.9"], "gama"),
    (["seed-figure1", "--workers", "0"], "--workers"),
    (["--resume", "sweep-x", "--seeds", "3"], "keeps its trials' configs"),
    (["--resume", "sweep-x", "--seed-start", "20"], "--seed-start: a resumed sweep keeps its trials' configs"),
    (["seed-figure1", "--seed-start", "-1"], "--seed-start"),
    (["seed-figure1", "--backend", "ray", "--population", "2"], "--population: packs trials on the local backend only"),
    (["seed-figure1", "--population", "0"], "--population"),
])
def test_bad_sweep_input_exits_2_and_writes_nothing(runs_dir, args, message):
    done = run_cli("sweep", *args, runs_dir=runs_dir)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr
    assert not runs_dir.exists()


@pytest.mark.slow
def test_a_killed_driver_resumes_with_each_trial_exactly_once(runs_dir, grid_file):
    env = {**os.environ, "DDPG_TUI_RUNS_DIR": str(runs_dir), "COLUMNS": "120"}
    args = [CLI, "sweep", str(grid_file), "--steps", str(FAULT_STEPS), "--workers", "1", *TINY]
    driver = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    try:
        def one_finished_and_the_next_under_way() -> bool:
            rows = _trials_so_far(runs_dir)
            return any(r["status"] == "finished" for r in rows) and any(
                r["status"] == "running" and r["episodes"] >= 3 for r in rows)

        wait_until(one_finished_and_the_next_under_way, what="a finished trial and the next at episode 3")
        os.kill(driver.pid, signal.SIGKILL)
        driver.wait(10)
    finally:
        if driver.poll() is None:
            driver.kill()
    before = {r["run_id"]: (r["status"], r["episodes"]) for r in _trials(runs_dir)}
    assert "pending" in {s for s, _ in before.values()}
    sweep_id = _trials(runs_dir)[0]["sweep_id"]

    done = run_cli("sweep", "--resume", sweep_id, "--workers", "2", runs_dir=runs_dir)
    assert done.returncode == 0, done.stderr
    for r in _trials(runs_dir):
        assert r["status"] == "finished"
        assert _episode_numbers(runs_dir, r["run_id"]) == FAULT_EPISODES  # once each
    with _store(runs_dir) as db:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert db.execute("SELECT status FROM sweeps").fetchone()[0] == "finished"


@pytest.mark.slow
def test_a_checkpoint_ahead_of_the_stored_episodes_makes_its_trial_start_over(runs_dir, grid_file):
    """A killed driver's child may checkpoint episodes the driver never recorded; resuming
    from that checkpoint would leave them missing."""
    interrupt_sweep(runs_dir, [str(grid_file), "--seeds", "1", "--steps", str(FAULT_STEPS), "--workers", "1", *TINY], 4)
    (first, *_) = [r for r in _trials(runs_dir) if r["status"] == "interrupted"]
    with _store(runs_dir) as db:  # the driver "never saw" the last two episodes
        last = db.execute("SELECT max(episode) FROM episodes WHERE run_id = ?", (first["run_id"],)).fetchone()[0]
        db.execute("DELETE FROM episodes WHERE run_id = ? AND episode > ?", (first["run_id"], last - 2))
    done = run_cli("sweep", "--resume", first["sweep_id"], runs_dir=runs_dir)
    assert done.returncode == 0, done.stderr
    assert f"{first['run_id']}: its checkpoint is ahead of the stored episodes; the trial starts over" in done.stderr
    for r in _trials(runs_dir):
        assert _episode_numbers(runs_dir, r["run_id"]) == FAULT_EPISODES


@pytest.mark.slow
def test_population_packs_fresh_trials_and_a_stopped_pack_resumes_trial_by_trial(runs_dir, grid_file):
    """--population 2: seed-major, the packs are (uniform 0, softmax 0) and (uniform 1,
    softmax 1), each one process (whose output goes to its first trial's train.log). Ctrl-C
    stops a pack at an episode end of both; the resumed trials continue alone."""
    interrupt_sweep(runs_dir, [str(grid_file), "--steps", str(FAULT_STEPS), "--workers", "1", "--population", "2",
                               *TINY], 3)
    stopped = _trials(runs_dir)
    assert [r["status"] for r in stopped] == ["interrupted", "pending", "interrupted", "pending"]
    assert stopped[0]["episodes"] == stopped[2]["episodes"] >= 3  # one pack: stepped together
    logs = [(runs_dir / r["run_id"] / "train.log").exists() for r in stopped]
    assert logs == [True, False, False, False]

    done = run_cli("sweep", "--resume", stopped[0]["sweep_id"], "--workers", "2", "--population", "2",
                   runs_dir=runs_dir)
    assert done.returncode == 0, done.stderr
    for r in _trials(runs_dir):
        assert r["status"] == "finished"
        assert _episode_numbers(runs_dir, r["run_id"]) == FAULT_EPISODES
    logs = [(runs_dir / r["run_id"] / "train.log").exists() for r in _trials(runs_dir)]
    assert logs == [True, True, True, False]  # trials 0 and 2 resumed alone; 1 and 3 a fresh pack


def test_trials_pack_by_what_a_population_shares_up_to_its_size():
    from app.sweeps.local import pack_trials
    from app.sweeps.records import TrialRow

    def trial(index: int, **sets) -> TrialRow:
        config = build_config("pendulum-uniform", {"train": {"steps": 4000, "episodes": None}, **sets})
        return TrialRow(index, "c", 0, f"run-{index}", "pending", 0, 0, None, None, config.model_dump_json())

    trials = [trial(0), trial(1, agent={"hidden": [64, 64]}), trial(2), trial(3), trial(4, buffer={"size": 9000}),
              trial(5, train={"steps": None, "episodes": 5}), trial(6, agent={"hidden": [64, 64]}), trial(7),
              trial(8, agent={"algorithm": "td3"}), trial(9, agent={"algorithm": "td3", "policy_delay": 3}),
              trial(10, agent={"algorithm": "td3"})]
    packs = pack_trials(trials, 3, resumes=lambda t: t.trial == 7)
    # Same env, network shape, algorithm (and TD3's delay) and steps budget pack together
    # whatever their buffers; an episodes budget or a checkpoint to resume from trains alone.
    assert [[t.trial for t in pack] for pack in packs] == [[0, 2, 3], [1, 6], [4], [5], [7], [8, 10], [9]]
    assert [[t.trial for t in pack] for pack in pack_trials(trials, 1, lambda t: False)] == [[i] for i in range(11)]
