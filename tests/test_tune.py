"""`ddpg-tui tune` and `ddpg-tui studies` through the entry point: a study of the shipped
softmax space stopped, resumed and extended, its best preset trained again; pruned and failed
trials; bad spaces. In-process tests of the parts are in test_spaces.py."""

import json
import os
import signal
import sqlite3
import subprocess
import tomllib
from pathlib import Path

import optuna
import pytest
from conftest import CLI, ROOT, TINY, run_cli, wait_until

pytestmark = pytest.mark.slow  # the CLI, its training processes

STEPS = 2000  # 10 Pendulum episodes a run: the fewest the final return (the last 10) allows
SHORT = [*TINY, "--set", "train.eval_every=1000", "--set", "train.checkpoint_every=2", "--set", "buffer.size=5000"]
TRIAL_KEYS = {"event", "study_id", "trial", "params", "value", "state", "run_ids"}


def _db(runs_dir: Path) -> sqlite3.Connection:
    db = sqlite3.connect(f"{(runs_dir / 'runs.sqlite').resolve().as_uri()}?mode=ro", uri=True)
    db.row_factory = sqlite3.Row
    return db


def _trials(runs_dir: Path) -> list[sqlite3.Row]:
    with _db(runs_dir) as db:
        return db.execute("SELECT * FROM study_trials ORDER BY trial").fetchall()


def _runs(runs_dir: Path, trial: int) -> list[sqlite3.Row]:
    with _db(runs_dir) as db:
        return db.execute("SELECT r.* FROM study_runs s JOIN runs r USING (run_id) WHERE s.trial = ? ORDER BY s.seed",
                          (trial,)).fetchall()


def _returns(runs_dir: Path, run_id: str) -> list[float]:
    with _db(runs_dir) as db:
        return [r[0] for r in db.execute("SELECT return FROM episodes WHERE run_id = ? ORDER BY episode", (run_id,))]


def _episode_numbers(runs_dir: Path, run_id: str) -> list[int]:
    with _db(runs_dir) as db:
        return [r[0] for r in db.execute("SELECT episode FROM episodes WHERE run_id = ? ORDER BY episode", (run_id,))]


def _lines(done: subprocess.CompletedProcess) -> list[dict]:
    """stdout under --json: JSON lines and nothing else."""
    return [json.loads(line) for line in done.stdout.splitlines()]


def _optuna_trials(runs_dir: Path, study_id: str) -> list[optuna.trial.FrozenTrial]:
    return optuna.load_study(study_name=study_id, storage=f"sqlite:///{runs_dir / 'optuna.sqlite'}").trials


def _trial_running(runs_dir: Path, trial: int, episodes: int) -> bool:
    """Whether the trial's run has stored ``episodes`` episodes and a checkpoint (the store may not exist yet)."""
    try:
        runs = _runs(runs_dir, trial)
    except sqlite3.OperationalError:
        return False
    return bool(runs) and runs[0]["episodes"] >= episodes and runs[0]["checkpoint_step"] is not None


def mark_episode_1(runs_dir: Path, run_id: str) -> None:
    """A mark on episode 1 that only a run continued from its checkpoint keeps (one started
    over would write the episode again); steps/s counts in no value."""
    with sqlite3.connect(runs_dir / "runs.sqlite") as db:
        db.execute("UPDATE episodes SET steps_per_second = -1 WHERE run_id = ? AND episode = 1", (run_id,))


def kept_mark(runs_dir: Path, run_id: str) -> bool:
    with _db(runs_dir) as db:
        return db.execute("SELECT steps_per_second FROM episodes WHERE run_id = ? AND episode = 1",
                          (run_id,)).fetchone()[0] == -1


def check_complete_trials(runs_dir: Path, study_id: str, lines: list[dict], seeds: int = 1) -> list[sqlite3.Row]:
    """Every trial of the study complete, one a ``trial`` JSON line, each of its runs (one a
    seed, 1 or 2) finished with episodes 1..10 once, the trial valued by them, Optuna's record
    the store's."""
    trials = _trials(runs_dir)
    assert [t["state"] for t in trials] == ["complete"] * len(lines)
    by_trial = {line["trial"]: line for line in lines}
    for t in trials:
        runs = _runs(runs_dir, t["trial"])
        assert [run["run_id"] for run in runs] == [f"{study_id}-{t['trial']:04d}-s{seed}" for seed in range(seeds)]
        for run in runs:
            assert run["status"] == "finished" and _episode_numbers(runs_dir, run["run_id"]) == list(range(1, 11))
            assert json.loads(run["config_json"])["buffer"]["strategy"]["beta"] == json.loads(t["params_json"])[
                "buffer.strategy.beta"]
        # A run's final return is the mean of its last 10 stored returns; the IQM of one or
        # two values (none trimmed) is their mean.
        finals = [sum(_returns(runs_dir, run["run_id"])[-10:]) / 10 for run in runs]
        assert t["value"] == pytest.approx(sum(finals) / len(finals))
        line = by_trial[t["trial"]]
        assert set(line) == TRIAL_KEYS
        assert (line["value"], line["state"], line["run_ids"]) == (t["value"], "complete", [r["run_id"] for r in runs])
    told = _optuna_trials(runs_dir, study_id)  # Optuna's record agrees with the store's
    assert [(o.number, o.state.name, o.value, o.params) for o in told] == [
        (t["trial"], "COMPLETE", t["value"], json.loads(t["params_json"])) for t in trials]
    return trials


def test_a_study_stops_resumes_adds_trials_and_its_best_preset_trains_the_best_run(runs_dir):
    space = str(ROOT / "presets" / "spaces" / "pendulum-softmax-beta.toml")
    env = {**os.environ, "DDPG_TUI_RUNS_DIR": str(runs_dir), "COLUMNS": "120"}
    driver = subprocess.Popen([CLI, "tune", space, "--trials", "1", "--seeds", "1", "--steps", str(STEPS), *SHORT],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:  # Ctrl-C mid-way through trial 0: its run stops at an episode end with a checkpoint
        wait_until(lambda: _trial_running(runs_dir, 0, 3), what="trial 0's run at episode 3 with a checkpoint")
        driver.send_signal(signal.SIGINT)
        assert driver.wait(120) == 130
    finally:
        if driver.poll() is None:
            driver.kill()
    stopped = _trials(runs_dir)
    assert [t["state"] for t in stopped] == ["running"]
    assert json.loads(stopped[0]["params_json"]) == {"buffer.strategy.beta": 1.0}  # base_first: the report's beta
    (stopped_run,) = _runs(runs_dir, 0)
    assert stopped_run["status"] == "interrupted" and stopped_run["checkpoint_step"] >= 600
    with _db(runs_dir) as db:
        study_id, status = db.execute("SELECT study_id, status FROM studies").fetchone()
    assert status == "interrupted"
    mark_episode_1(runs_dir, stopped_run["run_id"])

    # Two trials: the stopped one, continued from its run's checkpoint, and one beyond the
    # study's first target of one.
    resumed = run_cli("tune", "--resume", study_id, "--trials", "2", "--json", runs_dir=runs_dir)
    assert resumed.returncode == 0, resumed.stderr
    lines = _lines(resumed)
    assert [(line["event"], line.get("trial")) for line in lines] == [
        ("trial", 0), ("trial", 1), ("study_finished", None)]

    trials = check_complete_trials(runs_dir, study_id, lines[:2])
    assert kept_mark(runs_dir, stopped_run["run_id"])

    best = check_finished_line(lines[-1], trials)
    nothing_left = run_cli("tune", "--resume", study_id, runs_dir=runs_dir)
    assert nothing_left.returncode == 2 and "has ended its 2 trials; --trials N adds N more" in nothing_left.stderr

    check_the_best_preset_trains_the_best_run(runs_dir, study_id, best)


def check_finished_line(line: dict, trials: list[sqlite3.Row]) -> sqlite3.Row:
    """The session's last JSON line: the study finished, its best trial the best in the store."""
    best = max(trials, key=lambda t: t["value"])
    assert line["best"]["value"] == best["value"]
    assert line["best"]["params"] == json.loads(best["params_json"])
    assert line["status"] == "finished"
    return best


def check_the_best_preset_trains_the_best_run(runs_dir: Path, study_id: str, best: sqlite3.Row,
                                              rel: float = 0) -> None:
    """``rel``: how far the first episode's return may be from the best's seed-0 run's (0: the same run)."""
    preset = runs_dir / f"{study_id}-best.toml"
    best_run = _runs(runs_dir, best["trial"])[0]
    assert tomllib.loads(preset.read_text())["buffer"]["strategy"]["beta"] == json.loads(best["params_json"])[
        "buffer.strategy.beta"]
    again = run_cli("run", "--preset", str(preset), "--steps", "200", "--no-ui", "--json", runs_dir=runs_dir / "again")
    assert again.returncode == 0, again.stderr
    with _db(runs_dir / "again") as db:
        (rerun,) = [r[0] for r in db.execute("SELECT run_id FROM runs")]
    assert _returns(runs_dir / "again", rerun) == pytest.approx(_returns(runs_dir, best_run["run_id"])[:1], rel=rel,
                                                                abs=0)


PRUNING_SPACE = """
description = "a region that cannot win, and one that crashes"
base = "pendulum-uniform"
seeds = 1
trials = 3
seed = 3            # the sampler draws PenalizedPendulum, then ExplodingPendulum, after the base
base_first = true   # trial 0: the base's Pendulum-v1, the one complete trial
[pruner]
startup_trials = 1
warmup_episodes = 2
[[params]]
field = "env.id"
choices = ["Pendulum-v1", "PenalizedPendulum-v0", "ExplodingPendulum-v0"]
"""


def test_pruned_and_failed_trials_are_recorded_and_told(runs_dir, tmp_path, toy_envs):
    """Every episode of PenalizedPendulum returns less than any of Pendulum can, so once the
    base trial is complete a PenalizedPendulum trial is pruned at its first chance (episode 2),
    whatever either learns; ExplodingPendulum raises in episode 2, before it can be pruned."""
    space = tmp_path / "space.toml"
    space.write_text(PRUNING_SPACE)
    check_pruned_and_failed(runs_dir, run_cli("tune", str(space), "--steps", str(STEPS), *SHORT, runs_dir=runs_dir))


def check_pruned_and_failed(runs_dir: Path, done: subprocess.CompletedProcess) -> None:
    """PRUNING_SPACE's study as it must end, whichever backend ran it."""
    assert done.returncode == 1, done.stderr  # a failed trial
    trials = _trials(runs_dir)
    envs = [json.loads(t["params_json"])["env.id"] for t in trials]
    assert envs[0] == "Pendulum-v1" and {"PenalizedPendulum-v0", "ExplodingPendulum-v0"} <= set(envs[1:]), envs
    expected = {"Pendulum-v1": "complete", "PenalizedPendulum-v0": "pruned", "ExplodingPendulum-v0": "failed"}
    assert [t["state"] for t in trials] == [expected[e] for e in envs]
    for t, env_id in zip(trials, envs):  # a line on stderr as each trial ends
        assert f"trial {t['trial']} {t['state']}" in done.stderr and f'env.id="{env_id}"' in done.stderr
    for t, env_id in zip(trials, envs):
        (run,) = _runs(runs_dir, t["trial"])
        if env_id == "Pendulum-v1":  # the same config and seed as trial 0: the same value
            assert t["value"] == trials[0]["value"] and run["status"] == "finished"
        elif env_id == "PenalizedPendulum-v0":
            assert run["status"] == "pruned" and run["episodes"] < 10 and t["value"] is None
            assert run["checkpoint_step"] == run["steps"]  # stopped at an episode end, with a checkpoint
            assert "pruned at episode 2" in run["message"] and "pruned at episode 2" in t["message"]
        else:
            assert run["status"] == "failed" and "exploded" in t["message"]
    (listed,) = _lines(run_cli("studies", "--json", runs_dir=runs_dir))
    states = {"complete": "COMPLETE", "pruned": "PRUNED", "failed": "FAIL"}
    assert [o.state.name for o in _optuna_trials(runs_dir, listed["study_id"])] == [states[t["state"]] for t in trials]
    assert (listed["done"], listed["status"], listed["best_value"]) == (3, "finished", trials[0]["value"])
    assert (listed["complete"], listed["pruned"], listed["failed"]) == (
        envs.count("Pendulum-v1"), envs.count("PenalizedPendulum-v0"), envs.count("ExplodingPendulum-v0"))
    # The result on stdout: the best configuration is the base's; one seed, so no interval (the
    # IQM's BCa bootstrap interval is given from 10 seeds on).
    best = f"best: trial 0, IQM over seeds of the final return {trials[0]['value']:,.1f} (no interval below 10 seeds)"
    assert best in done.stdout and "Pendulum-v1" in done.stdout, done.stdout


BAD_SPACE = """
base = "pendulum-softmax"
[[params]]
{}
"""
BETA = 'field = "buffer.strategy.beta"\n'


@pytest.mark.parametrize("args, body, message", [
    (["SPACE"], 'field = "buffer.strategy.betta"\nlow = 0.1\nhigh = 10.0',
     "params[0] buffer.strategy.betta = 0.1: buffer.strategy.betta: unknown field for strategy 'softmax'; "
     "did you mean 'beta'?"),
    (["SPACE", "--set", "buffer.strategy.beta=2"], BETA + "low = 0.1\nhigh = 10.0",
     "--set buffer.strategy.beta: params[0] buffer.strategy.beta is searched"),
    (["--resume", "study-x", "--seeds", "2"], None, "--seeds: a resumed study keeps its space, budget and settings"),
])
def test_bad_input_exits_2_naming_the_parameter_and_writes_nothing(runs_dir, tmp_path, args, body, message):
    space = tmp_path / "space.toml"
    if body is not None:
        space.write_text(BAD_SPACE.format(body))
    done = run_cli("tune", *(str(space) if a == "SPACE" else a for a in args), runs_dir=runs_dir)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr
    assert not runs_dir.exists()  # neither a run store nor an Optuna storage
