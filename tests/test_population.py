"""K agents in one process: each its own run; K = 1 is exactly a normal run."""

import pytest

from ddpg.config import RunConfig
from ddpg.events import Episode, Eval, Finished
from ddpg.population import check_population, train_population
from ddpg.trainer import train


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


def test_a_population_of_one_is_a_normal_run():
    single = list(train(config(seed=3)))
    pairs = list(train_population([config(seed=3)]))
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


def test_population_checkpoints_resume_as_normal_runs(tmp_path):
    from ddpg.checkpoint import LATEST
    from ddpg.trainer import resume

    dirs = [tmp_path / "a", tmp_path / "b"]
    stop_after = iter([False] * 1 + [True] * 100)
    pairs = list(train_population([config(seed=1), config(seed=2)], should_stop=lambda: next(stop_after),
                                  checkpoint_dirs=dirs))
    assert [e.status for _, e in pairs if isinstance(e, Finished)] == ["interrupted", "interrupted"]
    resumed = list(resume(dirs[1] / LATEST))
    assert resumed[-1].status == "finished" and resumed[-1].step == 800


@pytest.mark.parametrize("change, field", [
    ({"agent": {"hidden": [16]}}, "agent.hidden"),
    ({"train": {"warmup_steps": 10}}, "train.warmup_steps"),
    ({"env": {"id": "BipedalWalker-v3"}}, "env.id"),
])
def test_members_must_share_shapes_and_schedule(change, field):
    other = RunConfig.model_validate({**config().model_dump(), **{k: {**config().model_dump()[k], **v} for k, v in change.items()}})
    with pytest.raises(ValueError, match=field):
        check_population([config(), other])
