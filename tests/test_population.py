"""K agents in one process: each its own run; K = 1 is exactly a normal run."""

import json

import pytest
import torch

from ddpg.checkpoints.files import BUFFER_FILES, LATEST, load_checkpoint
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Episode, Eval, Finished
from ddpg.run.population import Population, train_population
from ddpg.run.population_rules import check_population
from ddpg.run.trainer import resume, train


def config(seed=0, strategy=None, warmup=150, **agent) -> RunConfig:
    return RunConfig.model_validate({
        "agent": {"hidden": [32, 32], "batch_size": 32, **agent},
        "buffer": {"size": 2000, "strategy": strategy or {"kind": "uniform"}},
        "train": {"steps": 800, "warmup_steps": warmup, "eval_every": 400, "eval_episodes": 1, "seed": seed},
    })


def returns(events) -> list[float]:
    return [e.return_ for e in events if isinstance(e, Episode)]


def by_member(pairs, k: int) -> list:
    return [e for member, e in pairs if member == k]


@pytest.mark.parametrize("algorithm", ["ddpg", "td3"])
def test_a_population_of_one_is_a_normal_run(algorithm):
    single = list(train(config(seed=3, algorithm=algorithm)))
    pairs = list(train_population([config(seed=3, algorithm=algorithm)]))
    assert {k for k, _ in pairs} == {0}
    assert returns(by_member(pairs, 0)) == returns(single)
    evals = lambda events: [e.returns for e in events if isinstance(e, Eval)]  # noqa: E731
    assert evals(by_member(pairs, 0)) == evals(single)


def test_members_keep_their_own_seed_strategy_and_learning_rate():
    # Members learn once all of them can (a stratified buffer only after its first episode),
    # so the first episode here is all warm-up: each member's own random actions.
    configs = [config(seed=1, warmup=200), config(seed=2, warmup=200, strategy={"kind": "stratified", "x": 0.0}),
               config(seed=3, warmup=200, strategy={"kind": "softmax", "beta": 2.0}, critic_lr=3e-3)]
    pairs = list(train_population(configs))
    for k, cfg in enumerate(configs):
        events = by_member(pairs, k)
        assert isinstance(events[-1], Finished) and events[-1].status == "finished" and events[-1].step == 800
        assert len(returns(events)) == 4
        fills = [e.fill for e in events if isinstance(e, Episode)]
        assert set(fills[-1]) == ({"good", "bad"} if cfg.buffer.strategy.kind == "stratified" else {"all"})
    for k, cfg in enumerate(configs):
        assert returns(by_member(pairs, k))[0] == returns(train(cfg))[0]
    assert len({returns(by_member(pairs, k))[1] for k in range(3)}) == 3


def same_state(a, b) -> bool:
    """Checkpoint contents equal bit for bit: nested dicts and lists of tensors and plain values."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same_state(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(map(same_state, a, b))
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    return a == b


def test_population_checkpoints_resume_as_normal_runs(tmp_path):
    configs = [config(seed=1), config(seed=2)]
    population, uninterrupted, at_stop = Population(configs), [], None
    for k, event in population.run():
        uninterrupted.append((k, event))
        if k == 1 and isinstance(event, Episode) and event.episode == 2:
            at_stop = population.members[1].state()  # what a stop here checkpoints
    dirs = [tmp_path / "a", tmp_path / "b"]
    stop_after = iter([False] * 1 + [True] * 100)
    pairs = list(train_population(configs, should_stop=lambda: next(stop_after), checkpoint_dirs=dirs))
    assert [e.status for _, e in pairs if isinstance(e, Finished)] == ["interrupted", "interrupted"]
    expected, before = by_member(uninterrupted, 1), by_member(pairs, 1)
    assert returns(before) == returns(expected)[:2]  # stopped after episode 2

    _, meta, tensors = load_checkpoint(dirs[1] / LATEST)
    assert json.dumps(meta, sort_keys=True) == json.dumps(at_stop[0], sort_keys=True)
    assert tensors.pop(BUFFER_FILES)["folder"] == str(dirs[1] / "buffer")  # where its rows were read from
    assert same_state(tensors, at_stop[1])  # the member's state, exactly
    resumed = list(resume(dirs[1] / LATEST))
    assert resumed[-1].status == "finished" and resumed[-1].step == 800
    # Resumed alone, the member's update is a batch of 1 where it was one of 2: the same
    # arithmetic, rounded differently (test_fused), which the episodes after amplify (to
    # about 3e-4 relative here). A state the checkpoint lost (a random stream, the buffer,
    # the noise, an optimizer) changes the returns by percents.
    assert returns(before + resumed) == pytest.approx(returns(expected), rel=2e-3)
    evals = lambda events: [r for e in events if isinstance(e, Eval) for r in e.returns]  # noqa: E731
    assert evals(before + resumed) == pytest.approx(evals(expected), rel=2e-3)


@pytest.mark.parametrize("change, field", [
    ({"agent": {"hidden": [16]}}, "agent.hidden"),
    ({"train": {"warmup_steps": 10}}, "train.warmup_steps"),
    ({"env": {"id": "BipedalWalker-v3"}}, "env.id"),
])
def test_members_must_share_shapes_and_schedule(change, field):
    other = RunConfig.model_validate({**config().model_dump(), **{k: {**config().model_dump()[k], **v} for k, v in change.items()}})
    with pytest.raises(ValueError, match=field):
        check_population([config(), other])
