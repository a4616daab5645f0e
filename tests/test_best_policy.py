"""The best policy kept: best_policy.pt follows the periodic evaluations that beat every earlier
one, final_policy.pt is the last actor, both weights-only files; a kill between two
improvements leaves the earlier best whole and as recorded, and a resumed run keeps its best."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sqlite3

import pytest
import torch

from conftest import CLI, TINY
from ddpg.checkpoints.policy_files import BEST, FINAL, policy_actor, read_policy
from ddpg.configuration.builder import build_config
from ddpg.run.events import Eval, PolicySaved
from ddpg.run.trainer import Trainer, resume, train

SETTINGS = {"agent": {"hidden": [32, 32], "batch_size": 64},
            "train": {"steps": 3000, "warmup_steps": 300, "eval_every": 500, "eval_episodes": 2, "seed": 2}}


def _config(**train):
    return build_config("pendulum-uniform", SETTINGS, {"train": train})


def _equal(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_best_policy_follows_each_evaluation_that_beats_every_earlier_one(tmp_path):
    trainer = Trainer(_config(), tmp_path)
    evals, saved, actors = [], [], {}
    for event in trainer.run():
        if isinstance(event, Eval):
            evals.append(event)
        if isinstance(event, PolicySaved):
            saved.append(event)
            actors[event.kind, event.step] = trainer.agent.actor_state_dict()  # the actor as it was saved
    best = [e for e in saved if e.kind == "best"]
    expected = [e for i, e in enumerate(evals) if all(e.mean_return > d.mean_return for d in evals[:i])]
    assert [(b.step, b.score) for b in best] == [(e.step, e.mean_return) for e in expected]
    assert len(best) >= 2  # Pendulum improves from its random start: the file was replaced
    state, info = read_policy(tmp_path / BEST)
    assert (info.step, info.score) == (best[-1].step, best[-1].score) and info.env_id == "Pendulum-v1"
    assert _equal(state, actors["best", best[-1].step])
    (final,) = [e for e in saved if e.kind == "final"]
    state, info = read_policy(tmp_path / FINAL)
    assert info.step == final.step == 3000 and info.score is None and _equal(state, trainer.agent.actor_state_dict())
    assert (info.action_low, info.action_high) == ([-2.0], [2.0])


def test_policy_files_load_weights_only_and_act_as_the_trained_actor(tmp_path):
    trainer = Trainer(_config(steps=1000), tmp_path)
    for _ in trainer.run():
        pass
    payload = torch.load(tmp_path / FINAL, weights_only=True)  # refuses anything but tensors and plain values
    assert payload["format"].startswith("ddpg-tui-policy/")
    actor, info = policy_actor(tmp_path / FINAL)
    obs = torch.randn(16, info.obs_dim)
    expected = torch.stack([torch.as_tensor(trainer.agent.act(o.numpy())) for o in obs])
    with torch.no_grad():
        assert torch.allclose(actor(obs), expected, atol=1e-6)


def test_a_resumed_run_keeps_its_best_and_ends_as_an_uninterrupted_one(tmp_path):
    whole = tmp_path / "whole"
    whole_best = [e for e in train(_config(), checkpoint_dir=whole) if isinstance(e, PolicySaved) and e.kind == "best"]
    part = tmp_path / "part"
    episodes = 0

    def stop() -> bool:
        return episodes >= 8  # after the evaluation of step 1500, before the end

    for event in train(_config(), checkpoint_dir=part, should_stop=stop):
        episodes += event.name == "episode"
    before_state, before = read_policy(part / BEST)
    assert before.step <= 1600 and not (part / FINAL).exists()
    (part / BEST).unlink()  # lost, say: the resumed run writes it again from its checkpoint
    events = resume(part / "latest.pt", checkpoint_dir=part)  # restored now, trained as iterated
    again_state, again = read_policy(part / BEST)
    assert (again.step, again.score) == (before.step, before.score) and _equal(again_state, before_state)
    resumed = list(events)
    assert resumed[0].start_step > 0
    later = [e for e in resumed if isinstance(e, PolicySaved) and e.kind == "best"]
    assert all(e.score > before.score for e in later)
    state, info = read_policy(part / BEST)
    reference_state, reference = read_policy(whole / BEST)
    assert (info.step, info.score) == (reference.step, reference.score) == (whole_best[-1].step, whole_best[-1].score)
    assert _equal(state, reference_state)


@pytest.mark.slow
def test_a_kill_between_two_improvements_leaves_the_earlier_best_as_recorded(tmp_path):
    runs = tmp_path / "runs"
    steps, every = 6000, 2000  # seconds between evaluations: the kill lands between them
    args = [CLI, "run", "--no-ui", "--json", "--no-tensorboard", "--preset", "pendulum-uniform", *TINY,
            "--steps", str(steps), "--set", f"train.eval_every={every}", "--set", "train.seed=4"]
    env = {**os.environ, "DDPG_TUI_RUNS_DIR": str(runs)}
    child = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env)
    try:
        for line in child.stdout:
            event = json.loads(line)
            if event["event"] == "policy_saved" and event["kind"] == "best":
                child.send_signal(signal.SIGKILL)
                break
    finally:
        child.kill()
        child.wait(timeout=60)
    assert child.returncode == -signal.SIGKILL, "the run ended before its first best policy"
    run_id = event["run_id"]
    with sqlite3.connect(runs / "runs.sqlite") as db:
        (best_step,) = db.execute("SELECT best_step FROM runs WHERE run_id = ?", (run_id,)).fetchone()
    state, info = read_policy(runs / run_id / BEST)
    assert info.step == best_step == event["step"] and info.score == event["score"]
    # The same run trained again in this process, to that evaluation: the file holds its actor.
    config = build_config("pendulum-uniform", {"agent": {"hidden": [32, 32], "batch_size": 32},
                                               "train": {"steps": steps, "warmup_steps": 100, "eval_every": every,
                                                         "eval_episodes": 1, "log_every": 50, "seed": 4}})
    trainer = Trainer(config)
    for again in trainer.run():
        if isinstance(again, Eval) and again.step == best_step:
            assert again.mean_return == info.score
            assert _equal(state, trainer.agent.actor_state_dict())
            break
    else:
        raise AssertionError(f"no evaluation at step {best_step}")
