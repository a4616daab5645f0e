"""Each training episode's distance, the body's x progress: measured from info["x_position"],
stored with the episode, exported, and drawn on the dashboard's return chart."""

from __future__ import annotations

import csv
import io
import json

import gymnasium as gym
import numpy as np
import pytest
from conftest import TINY, run_cli
from scipy import stats as scipy_stats

from app.store import RunStore, export_csv
from app.tui.history import RunHistory
from ddpg.configuration.models import RunConfig
from ddpg.envs.make import make_env
from ddpg.run.events import Episode, Finished
from ddpg.run.trainer import train

LIMIT = 20
PACE = 0.25  # x gained per step when the action is 0; the action adds to it


class WalkingEnv(gym.Env):
    """Walks along x by PACE + action each step, from x = 3; ``reset_reports`` says whether
    the reset's info carries the start position (MuJoCo's does, some envs' do not)."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float32)
    action_space = gym.spaces.Box(-0.1, 0.1, (1,), np.float32)

    def __init__(self, reset_reports: bool = True):
        self.reset_reports = reset_reports

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = 3.0
        return np.zeros(1, np.float32), ({"x_position": self.x} if self.reset_reports else {})

    def step(self, action):
        self.x += PACE + float(action[0])
        return np.zeros(1, np.float32), 0.0, False, False, {"x_position": self.x}


gym.register("TestWalking-v0", entry_point=WalkingEnv, max_episode_steps=LIMIT)
gym.register("TestWalkingSilentReset-v0", entry_point=WalkingEnv, max_episode_steps=LIMIT,
             kwargs={"reset_reports": False})


def episodes_of(env_id: str, steps: int) -> tuple[list[Episode], np.ndarray]:
    """The Episode events of a short run and the actions the env received, in order."""
    config = RunConfig.model_validate({"env": {"id": env_id}, "agent": {"hidden": [8], "batch_size": 8},
                                       "train": {"steps": steps, "warmup_steps": 30, "eval_every": 10_000}})
    sent: list[float] = []
    original_step = WalkingEnv.step

    def recording_step(self, action):
        sent.append(float(action[0]))
        return original_step(self, action)

    WalkingEnv.step = recording_step
    try:
        events = [e for e in train(config) if isinstance(e, Episode)]
    finally:
        WalkingEnv.step = original_step
    return events, np.array(sent)


def test_an_episodes_distance_is_its_last_position_less_its_reset_position():
    events, actions = episodes_of("TestWalking-v0", 3 * LIMIT)
    assert len(events) == 3
    # Two of the episodes are the policy's, with exploration noise, so every distance differs.
    for k, event in enumerate(events):
        moved = actions[k * LIMIT:(k + 1) * LIMIT]
        assert event.distance == pytest.approx(LIMIT * PACE + moved.sum(), abs=1e-9)
        assert event.to_dict()["distance"] == event.distance


def test_without_a_reset_position_the_first_steps_position_is_the_start():
    events, actions = episodes_of("TestWalkingSilentReset-v0", 2 * LIMIT)
    for k, event in enumerate(events):
        moved = actions[k * LIMIT + 1:(k + 1) * LIMIT]
        assert event.distance == pytest.approx((LIMIT - 1) * PACE + moved.sum(), abs=1e-9)


def test_an_env_with_no_position_has_no_distance():
    events, _ = episodes_of("Pendulum-v1", 400)
    assert [e.distance for e in events] == [None, None]


def test_bipedal_walkers_position_is_its_hulls():
    env = make_env("BipedalWalker-v3", seed=3)
    _, info = env.reset()
    start = env.unwrapped.hull.position.x
    assert info["x_position"] == pytest.approx(start)
    for _ in range(60):
        *_, terminated, truncated, info = env.step(env.action_space.sample())
    assert info["x_position"] == pytest.approx(env.unwrapped.hull.position.x)
    assert info["x_position"] != pytest.approx(start)
    env.close()


def test_a_bipedal_run_stores_and_exports_each_episodes_distance_and_the_chart_draws_it(runs_dir):
    result = run_cli("run", "--preset", "bipedal-uniform", "--steps", "400", *TINY, "--set", "train.warmup_steps=400",
                     "--no-tensorboard", "--no-ui", runs_dir=runs_dir)
    assert result.returncode == 0, result.stderr
    assert "distance (last" in result.stdout
    with RunStore(runs_dir) as store:
        (run,) = store.runs()
        rows = store.episodes(run.run_id)
        out = io.StringIO()
        export_csv(store, [run.run_id], out)
        history = RunHistory.from_store(store, run.run_id)
    distances = [r["distance"] for r in rows]
    assert rows and all(d is not None and abs(d) < 100 for d in distances)  # the course is ~90 long
    assert len(set(distances)) == len(distances)
    exported = [float(r["distance"]) for r in csv.DictReader(io.StringIO(out.getvalue()))]
    assert exported == pytest.approx(distances)
    # The dashboard's rolling mean of the distance, over at most the last 10 episodes.
    assert history.distance.y[-1] == pytest.approx(np.mean(distances[-10:]))


SEEDS = 5
EPISODES = 15


def _record_walk(store, strategy: dict, seed: int, pace: float | None) -> str:
    """EPISODES flat-return episodes whose distances rise by ``pace`` an episode (None: no position)."""
    config = RunConfig.model_validate({"env": {"id": "BipedalWalker-v3"}, "buffer": {"strategy": strategy},
                                       "train": {"seed": seed}})
    run_id = store.create_run(config)
    for ep in range(1, EPISODES + 1):
        distance = None if pace is None else pace * ep + seed
        store.record(run_id, Episode(ep, ep * 100, -100.0, 100, {"all": ep * 100}, None, 1.0, distance))
    store.record(run_id, Finished("finished", EPISODES * 100, EPISODES))
    return run_id


def test_compare_metric_distance_pairs_the_last_ten_episodes_mean_distance_by_seed(runs_dir):
    paces = {"uniform": 1.0, "stratified": 0.2}
    strategies = {"uniform": {"kind": "uniform"}, "stratified": {"kind": "stratified", "x": -0.5, "ratio": 0.5}}
    with RunStore(runs_dir) as store:
        ids = {name: [_record_walk(store, strategies[name], s, paces[name] * (1 + 0.1 * s)) for s in range(SEEDS)]
               for name in paces}
        silent = _record_walk(store, {"kind": "softmax"}, 0, None)
    out = run_cli("compare", *ids["uniform"], *ids["stratified"], "--metric", "distance", "--json", runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    records = {(r["configuration"].split()[0], r["metric"]): r for r in map(json.loads, out.stdout.splitlines())}
    last_ten = np.arange(EPISODES - 9, EPISODES + 1).mean()
    final = {name: np.array([paces[name] * (1 + 0.1 * s) * last_ten + s for s in range(SEEDS)]) for name in paces}
    assert records["uniform", "distance"]["values"] == pytest.approx(list(final["uniform"]))
    versus = records["stratified", "distance"]
    assert (versus["design"], versus["n_pairs"]) == ("paired", SEEDS)
    assert versus["diff"] == pytest.approx(np.mean(final["stratified"] - final["uniform"]))
    paired = scipy_stats.ttest_rel(final["stratified"], final["uniform"])
    assert (versus["test"], versus["p"]) == ("paired-t", pytest.approx(paired.pvalue))
    assert (versus["diff_ci_low"], versus["diff_ci_high"]) == pytest.approx(tuple(paired.confidence_interval()))
    assert versus["other_p"] == pytest.approx(scipy_stats.wilcoxon(final["stratified"], final["uniform"]).pvalue)

    refused = run_cli("compare", *ids["uniform"], silent, "--metric", "distance", runs_dir=runs_dir)
    assert refused.returncode == 2 and refused.stdout == ""
    assert f"RUN_ID {silent}: no distance recorded" in refused.stderr
