"""Search spaces (ddpg/configuration/spaces.py), a trial's value and pruning curve (app/tuning/objective.py)
and the seeded sampler (app/tuning/study.py), in-process: `tune` itself is in test_tune.py."""

import math

import numpy as np
import pytest
from scipy.stats import bootstrap, trim_mean
from sweep_helpers import record_episodes

from app.store import RunStore
from app.tuning.objective import SeedMeanCurve, trial_value
from app.tuning.study import OptunaStudy
from ddpg.configuration.builder import build_config
from ddpg.configuration.presets import parse_set
from ddpg.configuration.spaces import (SpaceError, base_values, check_space, load_space, parse_space, space_base,
                                       space_names, trial_configs)

BETA = {"field": "buffer.strategy.beta", "low": 0.1, "high": 100.0, "log": True}


def checked(data: dict, overrides: list[dict] = ()) -> list:
    space = parse_space(data)
    return check_space(space, space_base(space), list(overrides))


def test_the_shipped_spaces_search_their_ranges_from_the_reports_settings():
    assert space_names() == ["bipedal-stratified", "pendulum-softmax-beta", "pendulum-stratified"]
    ranges = {}
    for name in space_names():
        space = load_space(name)
        base = space_base(space)
        assert checked(space.model_dump())
        assert space.base_first
        ranges[name] = {p.field: (p.kind, p.low, p.high, p.log) for p in space.params}
        assert build_config(space.base).env.id == ("BipedalWalker-v3" if name.startswith("bipedal") else "Pendulum-v1")
        first = base_values(space, base, [])
        assert all(p.contains(first[p.field]) for p in space.params)
    assert ranges["pendulum-softmax-beta"] == {"buffer.strategy.beta": ("float", 0.1, 100.0, True)}
    stratified = {"buffer.strategy.x": ("float", -1.0, 1.0, False), "buffer.strategy.ratio": ("float", 0.1, 0.9, False),
                  "buffer.strategy.window": ("int", 10, 100, False)}
    assert ranges["pendulum-stratified"] == ranges["bipedal-stratified"] == stratified
    assert base_values(load_space("pendulum-softmax-beta"), space_base(load_space("pendulum-softmax-beta")), []) == {
        "buffer.strategy.beta": 1.0}  # the report's setting is trial 0
    with pytest.raises(SpaceError, match="no search space 'pendulum-beta'; did you mean 'pendulum-softmax-beta'"):
        load_space("pendulum-beta")
    with pytest.raises(SpaceError, match="no search space 'zzz' \\(shipped spaces: bipedal-stratified, "):
        load_space("zzz")  # nothing near: the shipped ones


@pytest.mark.parametrize("data, message", [
    ({"base": "pendulum-softmax", "params": [{**BETA, "field": "buffer.strategy.betta"}]},
     "params[0] buffer.strategy.betta = 0.1: buffer.strategy.betta: unknown field for strategy 'softmax'; "
     "did you mean 'beta'?"),
    ({"base": "pendulum-uniform", "params": [BETA]}, "buffer.strategy.beta: unknown field for strategy 'uniform'"),
    ({"base": "pendulum-softmax", "params": [{**BETA, "low": 100.0, "high": 0.1}]},
     "params[0] buffer.strategy.beta: empty range: low (100.0) must be below high (0.1)"),
    ({"base": "pendulum-softmax", "params": [{**BETA, "low": 1.0, "high": 1.0}]}, "empty range"),
    ({"base": "pendulum-softmax", "params": [{**BETA, "low": 0.0}]},
     "params[0] buffer.strategy.beta: log: low must be above 0"),
    ({"base": "pendulum-softmax", "params": [{**BETA, "low": "0.1"}]},
     "params[0] buffer.strategy.beta: low: must be a number (got '0.1')"),
    ({"base": "pendulum-stratified", "params": [{"field": "buffer.strategy.window", "low": 10.0, "high": 100.0}]},
     "params[0] buffer.strategy.window = 44.38: buffer.strategy.window: Input should be a valid integer"),
    ({"base": "pendulum-stratified", "params": [{"field": "buffer.strategy.ratio", "low": 0.1, "high": 1.5}]},
     "params[0] buffer.strategy.ratio = 1.5: buffer.strategy.ratio: Input should be less than or equal to 1"),
    ({"base": "pendulum-uniform", "params": [{"field": "agent.tau", "choices": [0.01, "fast"]}]},
     "params[0] agent.tau = 'fast': agent.tau"),
    ({"base": "pendulum-uniform", "params": [{"field": "agent.tau", "choices": [{"a": 1}]}]},
     "params[0] agent.tau: choices: a choice is a number, a string or a boolean"),
    ({"base": "pendulum-uniform", "params": [{"field": "agent.tau", "choices": [0.1], "low": 0.0}]},
     "params[0] agent.tau: give either choices or a range, not both"),
    ({"base": "pendulum-uniform", "params": [{"field": "agent.tau", "low": 0.1, "high": 0.5, "step": 0.15}]},
     "must be a multiple of step"),
    ({"base": "pendulum-uniform", "params": [{"field": "agent.tau", "low": 0.1, "high": 0.5, "step": 0.1,
                                              "log": True}]}, "log and step: give one"),
    ({"base": "pendulum-uniform", "params": [{"field": "agent.tau", "low": 0.1, "high": 0.5},
                                             {"field": "agent", "choices": ["x"]}]},
     "params[1] agent: params[0] searches agent.tau already"),
    ({"base": "pendulum-uniform", "set": {"agent.tau": 0.1},
      "params": [{"field": "agent.tau", "low": 0.1, "high": 0.5}]},
     "params[0] agent.tau: [set] fixes agent.tau"),
    ({"base": "pendulum-uniform", "params": []}, "params: List should have at least 1 item"),
    ({"base": "pendulum-uniform", "params": [{"low": 0.1, "high": 0.5}]}, "params[0]: field: Field required"),
    ({"base": "no-such-preset", "params": [BETA]}, "space base: no preset named 'no-such-preset'"),
    ({"base": "pendulum-softmax", "base_first": True, "params": [{**BETA, "low": 2.0}]},
     "base_first: the base's buffer.strategy.beta = 1.0 is not in params[0] (2.0 .. 100.0 (log))"),
    ({"base": "pendulum-softmax", "seeds": 0, "params": [BETA]}, "seeds: Input should be greater than or equal to 1"),
])
def test_bad_spaces_name_the_parameter_and_the_rule(data, message):
    with pytest.raises(SpaceError) as caught:
        checked(data)
    assert message in " | ".join(caught.value.lines)


def test_a_set_on_a_searched_field_is_refused_and_other_overrides_reach_every_trial():
    space = {"base": "pendulum-softmax", "params": [BETA]}
    for assignment in ("buffer.strategy.beta=2", "buffer.strategy={beta=2.0}"):
        with pytest.raises(SpaceError, match=r"^--set buffer.strategy.*params\[0\] buffer.strategy.beta is searched"):
            checked(space, [parse_set(assignment)])
    with pytest.raises(SpaceError, match="the base with \\[set\\] and --set: agent.gama: unknown field"):
        checked(space, [parse_set("agent.gama=0.9")])
    parsed = parse_space({**space, "seeds": 3, "set": {"train.steps": 600}})
    runs = trial_configs(parsed, space_base(parsed), [parse_set("agent.tau=0.01")], {"buffer.strategy.beta": 3.5},
                         "trial 7")
    assert [(r.index, r.seed, r.config.train.seed) for r in runs] == [(0, 0, 0), (1, 1, 1), (2, 2, 2)]
    for r in runs:
        assert (r.config.buffer.strategy.beta, r.config.agent.tau, r.config.train.steps) == (3.5, 0.01, 600)
        assert r.config.description.startswith("trial 7")


def test_a_range_is_checked_at_both_ends_and_inside_in_its_own_type():
    window, x, beta, stepped = parse_space({"base": "pendulum-stratified", "params": [
        {"field": "buffer.strategy.window", "low": 10, "high": 100},
        {"field": "buffer.strategy.x", "low": -1, "high": 1.0},
        {"field": "agent.tau", "low": 0.001, "high": 0.1, "log": True},
        {"field": "agent.batch_size", "low": 32, "high": 256, "step": 32}]}).params
    assert (window.kind, window.sample_values()) == ("int", [10, 100])
    assert x.kind == "float" and x.sample_values()[:2] == [-1, 1.0] and -1 < x.sample_values()[2] < 1
    assert not float(x.sample_values()[2]).is_integer()
    inside = beta.sample_values()[2]
    assert 0.001 < inside < 0.1 and math.log(inside) == pytest.approx(math.log(0.001) + 0.382 * math.log(100))
    assert stepped.kind == "int" and stepped.contains(64) and not stepped.contains(65) and not stepped.contains(288)


def test_a_trials_value_is_the_iqm_over_its_runs_of_compares_metric(runs_dir):
    with RunStore(runs_dir) as store:
        all_ids = [store.create_run(build_config("pendulum-uniform", {"train": {"seed": s}}), f"run-{s}")
                   for s in range(10)]
        for trial, run_id in enumerate(all_ids):  # 20 episodes each, an evaluation every 10th
            record_episodes(store, run_id, trial * 3, 1, 20)
        run_ids = all_ids[:5]
        returns = np.array([[row["return"] for row in store.episodes(r)] for r in run_ids])
        last_evals = [store.evals(r)[-1]["mean_return"] for r in run_ids]
        expected = {"final": returns[:, -10:].mean(axis=1), "auc": returns.mean(axis=1), "eval": np.array(last_evals)}
        for metric, values in expected.items():
            estimate = trial_value(store, run_ids, metric)
            # 5 runs: the IQM drops the lowest and the highest and averages the other 3.
            assert estimate.iqm == pytest.approx(trim_mean(values, 0.25))
            assert estimate.iqm == pytest.approx(np.sort(values)[1:4].mean())
            # No interval below 10 runs: a bootstrap of 5 is not a 95% interval.
            assert all(math.isnan(v) for v in estimate.iqm_ci)
        # From 10 runs on, the IQM's BCa bootstrap interval, seeded as compare's --seed.
        values = np.array([np.mean([row["return"] for row in store.episodes(r)][-10:]) for r in all_ids])
        for seed in (0, 4):
            estimate = trial_value(store, all_ids, "final", seed=seed)
            assert estimate.iqm == pytest.approx(trim_mean(values, 0.25))
            bca = bootstrap((values,), lambda sample, axis=-1: trim_mean(sample, 0.25, axis=axis), method="BCa",
                            vectorized=True, axis=-1, n_resamples=10_000, random_state=np.random.default_rng(seed))
            assert estimate.iqm_ci == pytest.approx((bca.confidence_interval.low, bca.confidence_interval.high))
            assert estimate.iqm_ci[0] <= estimate.iqm <= estimate.iqm_ci[1]
        one = trial_value(store, run_ids[:1], "final")
        assert one.iqm == pytest.approx(expected["final"][0]) and all(math.isnan(v) for v in one.iqm_ci)


def test_the_pruners_curve_is_the_mean_over_seeds_of_their_rolling_means_once_every_seed_is_there():
    rng = np.random.default_rng(3)
    returns = rng.normal(-800, 200, size=(2, 25))
    curve = SeedMeanCurve(2)
    due = []
    for episode in range(25):
        assert curve.add(0, returns[0, episode]) == []  # seed 1 has not reached the episode yet
        due += curve.add(1, returns[1, episode])
    windows = [returns[:, max(0, e - 10):e].mean(axis=1).mean() for e in range(1, 26)]
    assert [e for e, _ in due] == list(range(1, 26))
    assert [v for _, v in due] == pytest.approx(windows)

    resumed = SeedMeanCurve(2, reported=12)  # a resumed trial: seed 1 finished, seed 0 restarts after episode 8
    resumed.restart(1, returns[1])
    resumed.restart(0, returns[0, :8])
    assert [resumed.add(0, r) for r in returns[0, 8:12]] == [[], [], [], []]  # up to 12: reported already
    assert resumed.add(0, returns[0, 12]) == [(13, pytest.approx(windows[12]))]


def test_a_seeded_study_proposes_the_same_trials_and_a_resumed_one_goes_on_drawing(tmp_path):
    tau = {"field": "agent.tau", "choices": [0.005, 0.01]}
    space = parse_space({"base": "pendulum-softmax", "params": [BETA, tau]})

    def proposals(runs_dir, study_id: str, count: int, load: bool = False) -> list[dict]:
        runs_dir.mkdir(exist_ok=True)
        study = (OptunaStudy.load if load else OptunaStudy.create)(runs_dir, study_id, space, "median", 7)
        out = []
        for _ in range(count):
            trial = study.ask()
            out.append(dict(trial.params))
            study.tell(trial.number, "complete", -math.log(trial.params["buffer.strategy.beta"]))
        return out

    first = proposals(tmp_path / "a", "study-a", 3)
    assert proposals(tmp_path / "b", "study-b", 3) == first
    assert all(0.1 <= p["buffer.strategy.beta"] <= 100 and p["agent.tau"] in (0.005, 0.01) for p in first)
    importances = OptunaStudy.load(tmp_path / "a", "study-a", space, "median", 7).importances()
    assert set(importances) <= {"buffer.strategy.beta", "agent.tau"} and sum(importances.values()) == pytest.approx(1)
    later = proposals(tmp_path / "a", "study-a", 2, load=True)
    assert later == proposals(tmp_path / "b", "study-b", 2, load=True)
    assert not any(p in first for p in later)  # the resumed sampler does not replay the first draws
    assert (tmp_path / "a" / "optuna.sqlite").exists()


def test_studies_are_listed_and_completed_from_the_store_without_writing_it(runs_dir):
    from types import SimpleNamespace

    from app.cli.completion import complete_study_ids
    from app.tuning.listing import read_studies, study_records
    from app.tuning.records import StudyRecords

    space = load_space("pendulum-softmax-beta")
    with RunStore(runs_dir) as store:
        records = StudyRecords(store)
        records.create("study-20260101-000000-test", "pendulum-softmax-beta", "{}", {}, [], "final", "median", 0, 4)
        for trial, (state, value) in enumerate([("complete", -900.0), ("pruned", None), ("complete", -700.0)]):
            runs = trial_configs(space, space_base(space), [], {"buffer.strategy.beta": 1.0 + trial}, f"trial {trial}")
            records.add_trial("study-20260101-000000-test", trial, {"buffer.strategy.beta": 1.0 + trial}, runs)
            records.end_trial("study-20260101-000000-test", trial, state, value, (math.nan, math.nan))
    before = (runs_dir / "runs.sqlite").read_bytes()
    (listed,) = study_records(read_studies(runs_dir))
    assert {k: listed[k] for k in ("study_id", "trials", "done", "complete", "pruned", "failed", "best_value")} == {
        "study_id": "study-20260101-000000-test", "trials": 4, "done": 3, "complete": 2, "pruned": 1, "failed": 0,
        "best_value": -700.0}
    ctx = SimpleNamespace(params={"runs_dir": runs_dir})
    assert complete_study_ids(ctx) == [("study-20260101-000000-test", "pendulum-softmax-beta running")]
    assert (runs_dir / "runs.sqlite").read_bytes() == before
