"""Prioritized replay trained end to end: through the trainer, a population and the CLI, each
update's TD errors come back as the priorities of the slots it sampled, its importance weights
reach the fused update, and a PER run stopped and resumed continues exactly."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from conftest import TINY, run_cli
from test_buffer_per import LEAF_RTOL, leaves
from test_resume import config as resume_config
from test_resume import outcome, stop_after

from ddpg.algorithm.fused import FusedDDPG
from ddpg.buffers import ReplayBuffer
from ddpg.checkpoints.files import LATEST, load_checkpoint
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Finished
from ddpg.run.population import Population
from ddpg.run.trainer import Trainer, resume, train

PER = {"kind": "per", "alpha": 0.6, "beta0": 0.4, "eps": 1e-3}
UNIFORM = {"kind": "uniform"}


def config(seed: int, strategy: dict, **buffer) -> RunConfig:
    return RunConfig.model_validate({
        "agent": {"hidden": [32, 32], "batch_size": 32},
        "buffer": {"size": 2000, "strategy": strategy, **buffer},  # no wrap: a slot's priority is its last update's
        "train": {"steps": 400, "warmup_steps": 100, "eval_every": 400, "eval_episodes": 1, "seed": seed},
    })


@pytest.fixture
def seen(monkeypatch) -> dict[str, list]:
    """Every batch a buffer hands out, as (buffer, batch), and every fused update, as
    (weights it was given, its stats), in order: spies on the real methods."""
    seen: dict[str, list] = {"batches": [], "updates": []}
    sample, update = ReplayBuffer.sample, FusedDDPG.update

    def sampled(self, batch_size):
        batch = sample(self, batch_size)
        seen["batches"].append((self, batch))
        return batch

    def updated(self, obs, action, reward, next_obs, terminated, weights=None):
        stats = update(self, obs, action, reward, next_obs, terminated, weights)
        seen["updates"].append((weights, stats))
        return stats

    monkeypatch.setattr(ReplayBuffer, "sample", sampled)
    monkeypatch.setattr(FusedDDPG, "update", updated)
    return seen


@pytest.mark.parametrize("learner", ["trainer", "population"])
def test_td_errors_become_priorities_and_weights_reach_the_fused_update(seen, learner):
    if learner == "trainer":  # a run alone: the trainer is its own learner
        members = [Trainer(config(3, PER))]
        events = [e for e in members[0].run()]
    else:  # a PER member beside a uniform one: one batched update for both
        population = Population([config(1, PER), config(2, UNIFORM)])
        members = population.members
        events = [e for _, e in population.run()]
    assert [e.status for e in events if isinstance(e, Finished)] == ["finished"] * len(members)
    k_members = len(members)
    batches, updates = seen["batches"], seen["updates"]
    assert len(updates) == 400 - 100 and len(batches) == k_members * len(updates)  # one a step after warm-up

    last_td: list[dict[int, float]] = [{} for _ in members]
    for u, (weights, stats) in enumerate(updates):
        drawn = batches[u * k_members:(u + 1) * k_members]
        assert [buffer for buffer, _ in drawn] == [m.buffer for m in members]
        expected = torch.stack([b.weights if b.weights is not None else torch.ones(32) for _, b in drawn])
        torch.testing.assert_close(weights, expected, atol=0, rtol=0)  # the batches' own weights
        for k, (_, batch) in enumerate(drawn):
            last_td[k].update(zip(batch.indices.tolist(), stats.td_errors[k].tolist()))  # the last one wins

    weights, stats = updates[-1]
    td = stats.td_errors
    assert weights[0].min() < 0.9  # the PER member's weights are not all one...
    torch.testing.assert_close(stats.critic_loss, (weights * td * td).mean(dim=1))  # ...and weigh its loss
    assert not torch.allclose(stats.critic_loss[0], (td[0] * td[0]).mean(), rtol=1e-3)

    buffer = members[0].buffer
    slots = np.array(sorted(last_td[0]))
    assert len(slots) > 200  # most of the 400 stored transitions were sampled at least once
    priorities = np.abs(np.array([last_td[0][s] for s in slots])) + PER["eps"]
    np.testing.assert_allclose(leaves(buffer)[slots], priorities ** PER["alpha"], rtol=2 * LEAF_RTOL)
    assert len(np.unique(leaves(buffer)[slots])) > 100


def test_a_stopped_and_resumed_per_run_equals_the_uninterrupted_run(tmp_path):
    base = resume_config("uniform", steps=600)  # a 300-slot ring that wraps: evictions at max priority
    cfg = RunConfig.model_validate({**base.model_dump(), "buffer": {"size": 300, "strategy": PER}})
    reference = outcome(train(cfg))

    first = outcome(train(cfg, should_stop=stop_after(2), checkpoint_dir=tmp_path))
    assert first[-1] == ("finished", "interrupted", 400, 2)
    second = outcome(resume(tmp_path / LATEST, checkpoint_dir=tmp_path))
    assert first[:-1] + second == reference


@pytest.mark.slow
def test_the_cli_trains_a_per_population_whose_checkpoints_hold_the_fed_back_priorities(runs_dir):
    out = run_cli("run", "--no-ui", "--json", "--strategy", "per", "--population", "2", "--steps", "300",
                  "--seed", "4", *TINY, runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    events = [json.loads(line) for line in out.stdout.splitlines()]
    started = [e for e in events if e["event"] == "run_started"]
    assert [e["strategy"] for e in started] == ["per alpha=0.6 beta0=0.4"] * 2
    assert [e["status"] for e in events if e["event"] == "finished"] == ["finished"] * 2
    for e in started:
        _, meta, tensors = load_checkpoint(runs_dir / e["run_id"] / LATEST)
        sampler = tensors["buffer"]["sampler"]
        stored = sampler["leaves"].numpy()
        assert meta["step"] == 300 and len(stored) == 300
        # Every transition enters at the largest priority seen (1 at first); only the TD
        # errors fed back make them differ, and raise the largest above 1.
        assert len(np.unique(stored)) > 100
        assert sampler["max_priority"] > 1.0
