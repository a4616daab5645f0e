"""The final evaluation: at a finished run's end its final and its best policy are scored on
train.final_eval_episodes noise-free episodes on env seeds neither training nor the periodic
evaluations use, through the policy files' actors, so the files score the same again; compare
reads them as the metrics final-eval and best-eval."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from app.compare import compare_groups
from app.store import RunStore
from ddpg.checkpoints.policy_files import BEST, FINAL, policy_actor
from ddpg.configuration.builder import build_config
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Episode, FinalEval, Finished, PolicySaved
from ddpg.run.policy_evaluation import FINAL_EVAL_SEED_OFFSET, evaluate_policy
from ddpg.run.trainer import train

SETTINGS = {"agent": {"hidden": [32, 32], "batch_size": 64},
            "train": {"steps": 2000, "warmup_steps": 300, "eval_every": 500, "eval_episodes": 2, "seed": 5,
                      "final_eval_episodes": 4}}


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("run")
    return run_dir, list(train(build_config("pendulum-uniform", SETTINGS), checkpoint_dir=run_dir))


def test_a_finished_run_scores_its_final_and_its_best_policy(finished_run):
    _, events = finished_run
    final, best = [e for e in events if isinstance(e, FinalEval)]
    saved = {e.kind: e for e in events if isinstance(e, PolicySaved)}  # the last best, and the final
    assert (final.policy, final.step) == ("final", 2000) and (best.policy, best.step) == ("best", saved["best"].step)
    for scored in (final, best):
        returns = np.array(scored.returns)
        assert scored.episodes == len(returns) == 4 and scored.first_seed == 5 + FINAL_EVAL_SEED_OFFSET
        assert scored.mean_return == pytest.approx(returns.mean()) and scored.std_return == pytest.approx(returns.std(ddof=1))
        interval = stats.ttest_1samp(returns, 0).confidence_interval()
        assert (scored.low, scored.high) == pytest.approx((interval.low, interval.high))
    # Training's env seed and the periodic evaluations' lie outside the final evaluation's seeds.
    assert not {5, 5 + 1_000_003} & set(range(final.first_seed, final.first_seed + final.episodes))
    assert events[-1] == Finished("finished", 2000, 10)


def test_the_policy_files_score_the_same_returns_on_the_same_seeds(finished_run):
    run_dir, events = finished_run
    for name, scored in zip((FINAL, BEST), [e for e in events if isinstance(e, FinalEval)]):
        actor, info = policy_actor(run_dir / name)
        again = evaluate_policy(actor, info, scored.episodes, scored.first_seed)
        assert again.returns == scored.returns  # to the float
    other = evaluate_policy(*policy_actor(run_dir / FINAL), 4, scored.first_seed + 4)
    assert other.returns != scored.returns  # another seed, another episode


def test_no_final_evaluation_when_asked_for_none_or_when_the_run_is_stopped():
    none = build_config("pendulum-uniform", SETTINGS, {"train": {"final_eval_episodes": 0, "steps": 600}})
    assert not [e for e in train(none) if isinstance(e, FinalEval)]
    stopped = list(train(build_config("pendulum-uniform", SETTINGS), should_stop=lambda: True))
    assert stopped[-1].status == "interrupted" and not [e for e in stopped if isinstance(e, FinalEval)]


def _record(store: RunStore, seed: int, final: float, best: float, message: str | None = None, episodes: int = 12):
    run_id = store.create_run(RunConfig.model_validate({"train": {"seed": seed}}))
    for episode in range(1, episodes + 1):
        store.record(run_id, Episode(episode, episode * 200, -100.0 + seed, 200, {"all": episode * 200}, None, 1.0))
    for policy, mean in (("final", final), ("best", best)):
        store.record(run_id, FinalEval(policy, 2400, 3, mean, 1.0, mean - 2, mean + 2, (mean - 1, mean, mean + 1), 9))
    store.record(run_id, Finished("finished", episodes * 200, episodes, message))
    return run_id


def test_compare_reads_the_final_evaluations_and_says_when_early_stops_cut_the_curves(tmp_path):
    with RunStore(tmp_path) as store:
        ids = [_record(store, seed, final=-50.0 - seed, best=-10.0 - 2 * seed) for seed in range(3)]
        ids.append(_record(store, 3, final=-60.0, best=-20.0, message="stopped early: at step 1,600", episodes=11))
        for metric, expected in (("best-eval", [-10.0, -12.0, -14.0, -20.0]), ("final-eval", [-50, -51, -52, -60])):
            comparison = compare_groups(store, {"runs": ids}, metric=metric)
            (row,) = comparison.rows
            assert comparison.metric == metric and row.estimates[metric].mean == pytest.approx(np.mean(expected))
        assert any("stopped early" in note and "best-eval" in note for note in comparison.notes)
        plain = compare_groups(store, {"runs": ids[:3]})
        assert not any("stopped early" in note for note in plain.notes)


def test_a_run_without_a_final_evaluation_is_named(tmp_path):
    from app.compare import CompareError

    with RunStore(tmp_path) as store:
        run_id = store.create_run(RunConfig())
        for episode in range(1, 13):
            store.record(run_id, Episode(episode, episode * 200, -1.0, 200, {"all": 1}, None, 1.0))
        with pytest.raises(CompareError, match=f"RUN_ID {run_id}: no final evaluation of its best policy"):
            compare_groups(store, {"runs": [run_id]}, metric="best-eval")
