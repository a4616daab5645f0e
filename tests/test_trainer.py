"""The training loop: event stream, episode bookkeeping, terminal handling, evaluation."""

import gymnasium as gym
import numpy as np
import pytest

from app.headless import run_headless
from app.store import RunStore
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Checkpoint, Episode, Eval, Finished, RunStarted, Update
from ddpg.run.trainer import Trainer, train


class CountdownEnv(gym.Env):
    """Terminates after ``horizon`` steps with reward 1 per step; obs is the step count."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, horizon=7, fail_at=None):
        self.horizon, self.fail_at, self.t, self.total = horizon, fail_at, 0, 0

    def _obs(self):
        return np.array([self.t, 1.0], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        self.total += 1
        if self.fail_at is not None and self.total >= self.fail_at:
            raise RuntimeError("simulator exploded")
        return self._obs(), 1.0, self.t >= self.horizon, False, {}


gym.register("TestCountdown-v0", entry_point=CountdownEnv)
gym.register("TestExploding-v0", entry_point=CountdownEnv, kwargs={"fail_at": 150})


def tiny(**train) -> dict:
    return {"agent": {"hidden": [16], "batch_size": 16},
            "train": {"warmup_steps": 50, "eval_every": 100, "eval_episodes": 2, "log_every": 20, **train}}


def config(env="Pendulum-v1", strategy=None, **train) -> RunConfig:
    data = {**tiny(**train), "env": {"id": env}}
    if strategy:
        data["buffer"] = {"strategy": strategy}
    return RunConfig.model_validate(data)


def test_event_stream_order_and_content():
    events = list(train(config(steps=450)))
    assert isinstance(events[0], RunStarted) and events[0].total_steps == 450
    assert isinstance(events[-1], Finished) and events[-1].status == "finished"
    assert events[-1].step == 450
    episodes = [e for e in events if isinstance(e, Episode)]
    assert [(e.episode, e.step, e.length) for e in episodes] == [(1, 200, 200), (2, 400, 200)]
    assert [e.fill for e in episodes] == [{"all": 200}, {"all": 400}]
    evals = [e for e in events if isinstance(e, Eval)]
    assert [e.step for e in evals] == [100, 200, 300, 400, 450]  # every eval_every, and at the end
    assert all(len(e.returns) == 2 and np.isfinite(e.q_estimate) for e in evals)
    updates = [e for e in events if isinstance(e, Update)]
    assert sum(u.updates for u in updates) == 450 - 50  # one update per step after warm-up


def test_episode_budget_counts_episodes():
    events = list(train(config(episodes=3, steps=None)))
    assert [e.episode for e in events if isinstance(e, Episode)] == [1, 2, 3]
    assert events[-1].episode == 3 and events[-1].step == 600


def test_same_seed_same_returns_other_seed_differs():
    def returns(seed):
        return [e.return_ for e in train(config(steps=600, seed=seed)) if isinstance(e, Episode)]

    assert returns(5) == returns(5)
    assert returns(5) != returns(6)


def test_truncation_bootstraps_and_termination_does_not():
    pendulum = Trainer(config(steps=400))
    list(pendulum.run())
    storage = pendulum.buffer.storage
    assert storage.terminated[:400].sum() == 0  # time-limit ends are truncations
    # The stored next state of an episode's last step is its real final state, not a reset.
    assert not np.allclose(storage.next_obs[199], storage.obs[200])

    countdown = Trainer(config(env="TestCountdown-v0", steps=70))
    list(countdown.run())
    flags = countdown.buffer.storage.terminated[:70]
    assert np.array_equal(np.flatnonzero(flags), np.arange(6, 70, 7))


def test_evaluation_compares_q_with_the_observed_discounted_return():
    trainer = Trainer(config(env="TestCountdown-v0", steps=60))
    list(trainer.run())
    ev = trainer.evaluate()
    assert ev.returns == (7.0, 7.0, ) and ev.mean_return == 7.0 and ev.std_return == 0.0
    gamma = trainer.config.agent.gamma
    to_go = [sum(gamma**k for k in range(7 - t)) for t in range(7)]
    assert ev.discounted_return == pytest.approx(np.mean(to_go))


def test_stratified_episode_events_carry_fill_and_threshold():
    events = list(train(config(strategy={"kind": "stratified", "x": 0.0, "ratio": 0.5}, steps=1000)))
    episodes = [e for e in events if isinstance(e, Episode)]
    assert episodes[0].threshold == -np.inf and episodes[1].threshold == -np.inf
    assert episodes[2].threshold == pytest.approx(np.mean([episodes[0].return_, episodes[1].return_]))
    assert all(sum(e.fill.values()) == e.step for e in episodes)
    assert set(episodes[-1].fill) == {"good", "bad"}


def test_a_crash_in_the_env_fails_the_run_and_the_store_keeps_it(tmp_path):
    status, _ = run_headless(config(env="TestExploding-v0", steps=1000), tmp_path, json_out=False)
    assert status == "failed"
    with RunStore(tmp_path) as store:
        (run,) = store.runs()
        assert run.status == "failed" and "simulator exploded" in run.message
        assert run.episodes == len(store.episodes(run.run_id)) > 0


def test_checkpoints_are_written_at_episode_boundaries(tmp_path):
    events = list(train(config(env="TestCountdown-v0", steps=100, checkpoint_every=5), checkpoint_dir=tmp_path))
    checkpoints = [e for e in events if isinstance(e, Checkpoint)]
    assert [c.episode for c in checkpoints] == [5, 10, 14] and checkpoints[-1].step == 100
    assert (tmp_path / "latest.pt").is_file() and not list(tmp_path.glob(".*tmp"))


@pytest.mark.slow
def test_pendulum_uniform_preset_learns():
    """The shipped preset on a CI budget: noise-free evaluation better than -400."""
    from ddpg.configuration.builder import build_config

    # 5,000 steps: seed 0 evaluates at -515 after 3,000 steps, -251 after 4,000, -183 after
    # 5,000 and -166 after 7,000 here, so the bar is cleared a phase of learning early.
    cfg = build_config("pendulum-uniform", {"train": {"steps": 5_000, "eval_every": 5_000, "eval_episodes": 10}})
    (final,) = [e for e in train(cfg) if isinstance(e, Eval)]
    assert final.mean_return > -400, final


class PoisonedEnv(CountdownEnv):
    """Observations turn NaN after ``poison_at`` steps: the losses follow."""

    def __init__(self, poison_at=260):
        super().__init__(horizon=10)
        self.poison_at = poison_at

    def _obs(self):
        obs = super()._obs()
        return obs * np.nan if self.total >= self.poison_at else obs


gym.register("TestPoisoned-v0", entry_point=PoisonedEnv)


def test_nan_losses_fail_the_run_with_the_step_and_keep_the_last_good_checkpoint(tmp_path):
    from ddpg.checkpoints.files import LATEST, load_checkpoint

    events = list(train(config(env="TestPoisoned-v0", steps=2000, checkpoint_every=2, eval_every=10_000),
                        checkpoint_dir=tmp_path))
    final = events[-1]
    assert final.status == "failed" and "non-finite" in final.message
    assert f"step {final.step}" in final.message and 260 < final.step <= 300
    last_checkpoint = [e for e in events if isinstance(e, Checkpoint)][-1]
    assert last_checkpoint.step <= 260
    _, meta, tensors = load_checkpoint(tmp_path / LATEST)
    assert meta["step"] == last_checkpoint.step
    assert all(np.isfinite(t.numpy()).all() for t in tensors["actor"].values())
