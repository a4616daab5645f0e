"""`ddpg-tui tune --backend ray` through the entry point, on a real local Ray: a study of the
shipped softmax space stopped by Ctrl-C to the CLI's process group and resumed on Ray, which
must end as the local backend's study does (the same store tables, runs, Optuna record and
best preset); ASHA's prunes recorded as the median pruner's, and a Ray study continued on the
local backend; --address without Ray."""

import json
import os
import signal
import subprocess
from types import SimpleNamespace

import pytest
from conftest import CLI, ROOT, run_cli, wait_until
from test_tune import (PRUNING_SPACE, SHORT, STEPS, _db, _episode_numbers, _lines, _optuna_trials, _returns, _runs,
                       _trial_running, _trials, check_complete_trials, check_finished_line, check_pruned_and_failed,
                       check_the_best_preset_trains_the_best_run, kept_mark, mark_episode_1)

from app import stats

pytestmark = pytest.mark.slow  # studies on Ray

SPACE = str(ROOT / "presets" / "spaces" / "pendulum-softmax-beta.toml")
RAY = ["--backend", "ray", "--workers", "2"]
RAY_START_S = 400  # for a trial's first episodes: Ray starts slowly on a busy machine


@pytest.mark.parametrize("args", [[SPACE], ["--resume", "study-x"]])
def test_address_without_the_ray_backend_exits_2_and_writes_nothing(runs_dir, args):
    done = run_cli("tune", *args, "--address", "auto", runs_dir=runs_dir)
    assert done.returncode == 2, done.stderr
    assert "--address: only for --backend ray" in done.stderr
    assert not runs_dir.exists()


@pytest.fixture(scope="module")
def stopped_and_resumed(tmp_path_factory) -> SimpleNamespace:
    """Three trials of two seeds, two trials at once on Ray, each trial's fresh seeds as one
    population: Ctrl-C to the CLI's process group (as a terminal sends it) while trial 0
    trains, the stopped study as it was, then `tune --resume --backend ray`, which continues
    trial 0's seeds one after another from their checkpoints."""
    pytest.importorskip("ray")
    runs_dir = tmp_path_factory.mktemp("ray-study") / "runs"
    env = {**os.environ, "DDPG_TUI_RUNS_DIR": str(runs_dir), "COLUMNS": "120"}
    out, log = runs_dir.with_name("driver.jsonl"), runs_dir.with_name("driver.err")
    with out.open("w") as stdout, log.open("w") as stderr:
        driver = subprocess.Popen([CLI, "tune", SPACE, *RAY, "--trials", "3", "--seeds", "2", "--steps", str(STEPS),
                                   *SHORT, "--json"], env=env, stdout=stdout, stderr=stderr, start_new_session=True)
    try:
        wait_until(lambda: _trial_running(runs_dir, 0, 3), "trial 0's run at episode 3 with a checkpoint",
                   timeout=RAY_START_S)
        os.killpg(driver.pid, signal.SIGINT)
        code = driver.wait(300)
    finally:
        if driver.poll() is None:
            driver.kill()
    with _db(runs_dir) as db:
        study_id, status = db.execute("SELECT study_id, status FROM studies").fetchone()
    stopped = SimpleNamespace(code=code, log=log.read_text(), status=status, trials=_trials(runs_dir),
                              lines=[json.loads(line) for line in out.read_text().splitlines()],
                              runs=_runs(runs_dir, 0), optuna=_optuna_trials(runs_dir, study_id))
    for run in stopped.runs:
        mark_episode_1(runs_dir, run["run_id"])
    resumed = run_cli("tune", "--resume", study_id, *RAY, "--json", runs_dir=runs_dir, timeout=540)
    return SimpleNamespace(runs_dir=runs_dir, study_id=study_id, stopped=stopped, resumed=resumed)


def test_ctrl_c_leaves_the_trials_unfinished_and_resume_continues_them_on_ray(stopped_and_resumed):
    stopped, runs_dir = stopped_and_resumed.stopped, stopped_and_resumed.runs_dir
    assert stopped.code == 130, stopped.log
    assert stopped.status == "interrupted"
    # Trial 0's runs stopped at an episode end with a checkpoint, the trial unfinished in the
    # store and in Optuna.
    assert stopped.trials[0]["trial"] == 0 and stopped.trials[0]["state"] == "running"
    for run in stopped.runs:
        assert run["status"] == "interrupted" and run["checkpoint_step"] == run["steps"] >= 600
    states = {"running": "RUNNING", "complete": "COMPLETE"}  # Optuna's record agrees with the store's
    assert {o.number: o.state.name for o in stopped.optuna} == {t["trial"]: states[t["state"]] for t in stopped.trials}

    resumed = stopped_and_resumed.resumed
    assert resumed.returncode == 0, resumed.stderr
    # Continued from their checkpoints: episode 1 kept as it was, each episode stored once.
    for run in _runs(runs_dir, 0):
        assert kept_mark(runs_dir, run["run_id"])
        assert run["status"] == "finished" and _episode_numbers(runs_dir, run["run_id"]) == list(range(1, 11))


def test_a_ray_study_is_recorded_as_a_local_one_and_its_best_preset_trains(stopped_and_resumed):
    """The same store tables, run ids, Optuna study, JSON lines and best preset as the local
    backend's; each trial's value in the store is the one told to Optuna."""
    study = stopped_and_resumed
    runs_dir, study_id, resumed = study.runs_dir, study.study_id, study.resumed
    assert resumed.returncode == 0, resumed.stderr
    # A JSON line as each trial ended, in either session (trial 0 ended in the second).
    before, after = study.stopped.lines, _lines(resumed)
    assert [line["event"] for line in before] == ["trial"] * (len(before) - 1) + ["study_finished"]
    assert before[-1]["status"] == "interrupted"
    assert [line["event"] for line in after] == ["trial"] * (4 - len(before)) + ["study_finished"]
    trials = check_complete_trials(runs_dir, study_id, before[:-1] + after[:-1], seeds=2)
    assert [t["trial"] for t in trials] == [0, 1, 2]
    # The preset trains the best trial's seed-0 run again, alone: a population's batched
    # networks round differently.
    check_the_best_preset_trains_the_best_run(runs_dir, study_id, check_finished_line(after[-1], trials), rel=1e-6)


def test_asha_prunes_as_the_median_pruner_does_and_the_local_backend_goes_on_with_the_study(
        runs_dir, tmp_path, toy_envs):
    """PRUNING_SPACE one trial at a time on Ray: once the base trial is complete, ASHA stops
    the PenalizedPendulum trial at its first rung (episode 2), whose runs stop at that
    episode's end; ExplodingPendulum fails in episode 2. Then a trial more, locally."""
    pytest.importorskip("ray")
    space = tmp_path / "space.toml"
    space.write_text(PRUNING_SPACE)
    done = run_cli("tune", str(space), "--backend", "ray", "--workers", "1", "--steps", str(STEPS), *SHORT,
                   runs_dir=runs_dir, timeout=540)
    check_pruned_and_failed(runs_dir, done)
    assert "(ASHA)" in done.stderr
    # The driver reported each trial's curve to Optuna as the local one does ...
    with _db(runs_dir) as db:
        (study_id,) = [r[0] for r in db.execute("SELECT study_id FROM studies")]
    base = _optuna_trials(runs_dir, study_id)[0]
    returns = _returns(runs_dir, _runs(runs_dir, 0)[0]["run_id"])
    assert base.intermediate_values == pytest.approx({e: stats.rolling_mean(returns[:e])[-1] for e in range(1, 11)})

    # ... so the local backend goes on with the study, its median pruner against Ray's trials.
    more = run_cli("tune", "--resume", study_id, "--trials", "1", "--backend", "local", "--json", runs_dir=runs_dir)
    assert more.returncode == 0, more.stderr
    trials = _trials(runs_dir)
    assert [(t["trial"], t["state"]) for t in trials[3:]] == [(3, "complete")]
    # The resumed sampler draws the base's env (seed 3 + 3 trials); trained locally, the same
    # config and seed as the Ray trial 0 give the same value.
    assert json.loads(trials[3]["params_json"]) == {"env.id": "Pendulum-v1"}
    assert trials[3]["value"] == trials[0]["value"]
    assert [o.state.name for o in _optuna_trials(runs_dir, study_id)][3:] == ["COMPLETE"]
