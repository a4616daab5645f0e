"""train.stop_at_return: a run ends once a periodic evaluation reaches the return, finished,
with the reason recorded; a population, which trains every member to one budget, refuses it."""

from __future__ import annotations

import json

import pytest

from conftest import TINY, run_cli
from ddpg.configuration.builder import build_config
from ddpg.run.events import Eval, Finished
from ddpg.run.trainer import train

SETTINGS = {"agent": {"hidden": [32, 32], "batch_size": 64},
            "train": {"steps": 6000, "warmup_steps": 300, "eval_every": 500, "eval_episodes": 2, "seed": 2}}


def _events(stop_at: float | None):
    return list(train(build_config("pendulum-uniform", SETTINGS, {"train": {"stop_at_return": stop_at}})))


def test_a_run_stops_at_the_first_evaluation_that_reaches_the_return():
    whole = [e for e in _events(None) if isinstance(e, Eval)]
    target = whole[2].mean_return - 1e-9  # reached at the third evaluation, or earlier
    first = next(e for e in whole if e.mean_return >= target)
    events = _events(target)
    evals = [e for e in events if isinstance(e, Eval)]
    finished = events[-1]
    assert isinstance(finished, Finished) and finished.status == "finished"
    assert finished.step == first.step < 6000 and evals[-1].step == first.step
    assert [e.mean_return for e in evals] == [e.mean_return for e in whole[:len(evals)]]  # the same run, cut short
    assert finished.message.startswith("stopped early") and f"{first.step:,}" in finished.message
    assert "train.stop_at_return" in finished.message


def test_an_unreached_return_trains_the_whole_budget():
    events = _events(1e9)
    assert events[-1].step == 6000 and events[-1].message is None


@pytest.mark.slow
def test_the_cli_records_why_a_run_stopped_and_a_population_refuses_it(tmp_path):
    runs = tmp_path / "runs"
    out = run_cli("run", "--no-ui", "--json", "--preset", "pendulum-uniform", *TINY, "--steps", "4000",
                  "--set", "train.stop_at_return=-1e9", runs_dir=runs)
    assert out.returncode == 0, out.stderr
    events = [json.loads(line) for line in out.stdout.splitlines()]
    finished = events[-1]
    assert finished["step"] == 200 and finished["message"].startswith("stopped early")  # the first evaluation
    scored = [e for e in events if e["event"] == "final_eval"]  # a run stopped early is finished: both are scored
    assert [(e["policy"], e["episodes"]) for e in scored] == [("final", 2), ("best", 2)]
    (row,) = [json.loads(line) for line in run_cli("runs", "--json", runs_dir=runs).stdout.splitlines()]
    assert row["status"] == "finished" and row["message"] == finished["message"]
    refused = run_cli("run", "--no-ui", "--population", "2", "--preset", "pendulum-uniform", *TINY, "--steps", "400",
                      "--set", "train.stop_at_return=0", runs_dir=tmp_path / "other")
    assert refused.returncode == 2 and "train.stop_at_return" in refused.stderr
    assert not (tmp_path / "other").exists()
