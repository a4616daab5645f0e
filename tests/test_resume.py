"""A run stopped at an episode boundary and resumed from its checkpoint continues exactly."""

import numpy as np
import pytest

from ddpg.checkpoints.files import LATEST, load_checkpoint
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Episode, Eval, Finished
from ddpg.run.trainer import resume, train

STRATEGIES = {
    "uniform": {"kind": "uniform"},
    "softmax": {"kind": "softmax", "beta": 0.5},
    "stratified": {"kind": "stratified", "x": -0.5, "ratio": 0.7, "window": 3},
    "lap": {"kind": "lap"},
}


# The paper's critic (Lillicrap et al. 2015): weight decay, and the action at the second layer.
PAPER_CRITIC = {"critic_weight_decay": 1e-2, "critic_action_layer": 2}


def config(strategy, env="Pendulum-v1", noise="gaussian", steps=1400, agent=None, **extra) -> RunConfig:
    return RunConfig.model_validate({
        "env": {"id": env},
        "agent": {"hidden": [32, 32], "batch_size": 32, "noise": {"kind": noise}, **(agent or {})},
        "buffer": {"size": 500, "strategy": STRATEGIES[strategy]},  # small: the ring wraps
        "train": {"steps": steps, "warmup_steps": 150, "eval_every": 300, "eval_episodes": 1,
                  "checkpoint_every": 2, "seed": 11, **extra},
    })


def outcome(events):
    """What a resumed run must reproduce: every episode's return and length, every eval."""
    rows = []
    for e in events:
        if isinstance(e, Episode):
            rows.append(("episode", e.episode, e.step, e.return_, e.length, tuple(sorted(e.fill.items())), e.threshold))
        elif isinstance(e, Eval):
            rows.append(("eval", e.step, e.returns, e.q_estimate))
        elif isinstance(e, Finished):
            rows.append(("finished", e.status, e.step, e.episode))
    return rows


def stop_after(episodes):
    seen = []

    def should_stop():
        seen.append(1)
        return len(seen) >= episodes

    return should_stop


@pytest.mark.parametrize("strategy, noise, agent", [
    ("uniform", "gaussian", None), ("softmax", "ou", None), ("stratified", "gaussian", None),
    ("uniform", "ou", PAPER_CRITIC), ("uniform", "ou", {**PAPER_CRITIC, "implementation": "autograd"}),
    ("uniform", "gaussian", {"algorithm": "td3"}), ("lap", "gaussian", {"algorithm": "td3", "policy_delay": 3}),
    ("lap", "gaussian", {"algorithm": "td3", "implementation": "autograd"}),
], ids=["uniform", "softmax-ou", "stratified", "paper-critic-fused", "paper-critic-autograd", "td3", "td3-lap-delay-3",
        "td3-lap-autograd"])
def test_interrupted_and_resumed_equals_uninterrupted(tmp_path, strategy, noise, agent):
    cfg = config(strategy, noise=noise, agent=agent)
    reference = outcome(train(cfg))

    first = outcome(train(cfg, should_stop=stop_after(3), checkpoint_dir=tmp_path))
    assert first[-1] == ("finished", "interrupted", 600, 3)
    assert load_checkpoint(tmp_path / LATEST)[0] == cfg  # the options travel with the checkpoint
    second = outcome(resume(tmp_path / LATEST, checkpoint_dir=tmp_path))
    assert first[:-1] + second == reference


def in_three_pieces(cfg, checkpoints):
    """The run uninterrupted, and trained in three pieces (stopped after episodes 2 and 3,
    resumed from ``checkpoints`` each time), each an outcome."""
    reference = outcome(train(cfg))
    pieces = outcome(train(cfg, should_stop=stop_after(2), checkpoint_dir=checkpoints))[:-1]
    pieces += outcome(resume(checkpoints / LATEST, should_stop=stop_after(3), checkpoint_dir=checkpoints))[:-1]
    pieces += outcome(resume(checkpoints / LATEST, checkpoint_dir=checkpoints))
    return reference, pieces


def test_resume_twice_and_episode_budget(tmp_path):
    reference, pieces = in_three_pieces(config("stratified", steps=None, episodes=7), tmp_path)
    assert pieces == reference
    assert [r[1] for r in pieces if r[0] == "episode"] == [1, 2, 3, 4, 5, 6, 7]


def test_bipedal_walker_resumes_exactly(tmp_path):
    """Box2D terrain and falls: the env's own random stream is restored before its reset.
    An episodes budget, as a walker's episodes end when it falls: stopped after its second of
    three episodes, the first run is interrupted whatever their lengths, with an evaluation
    (every 100 steps) on either side of the stop."""
    cfg = config("uniform", env="BipedalWalker-v3", steps=None, episodes=3, warmup_steps=100, eval_every=100)
    reference = outcome(train(cfg))
    first = outcome(train(cfg, should_stop=stop_after(2), checkpoint_dir=tmp_path))
    second = outcome(resume(tmp_path / LATEST, checkpoint_dir=tmp_path))
    second_episode = next(r for r in reference if r[:2] == ("episode", 2))
    assert first[-1] == ("finished", "interrupted", second_episode[2], 2)
    assert any(r[0] == "eval" for r in first) and any(r[0] == "eval" for r in second)
    assert first[:-1] + second == reference


def test_checkpoint_holds_the_whole_state(tmp_path):
    list(train(config("stratified", steps=400), checkpoint_dir=tmp_path))
    config_back, meta, tensors = load_checkpoint(tmp_path / LATEST)
    assert config_back == config("stratified", steps=400)
    assert meta["step"] == 400 and meta["episode"] == 2
    assert set(meta["random"]["numpy"]) == {"trainer", "env", "action_space", "eval_env", "eval_action_space"}
    assert {"actor", "critic", "actor_target", "critic_target", "actor_opt", "critic_opt",
            "buffer", "torch_rng"} <= set(tensors)
    assert np.isfinite(tensors["actor"]["net.0.weight"].numpy()).all()
