"""make_buffer and the ReplayBuffer surface: validation, batches, determinism, storage FIFO."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pydantic
import pytest
import torch

from ddpg import strategies
from ddpg.buffers import Batch, ReplayBuffer
from ddpg.strategies.make_buffer import make_buffer

KINDS = {kind: {"kind": kind} for kind in strategies.kinds()}  # every registered strategy, at its defaults


def fill(buf, n, obs_dim=3, act_dim=2, episode=10, seed=0):
    """Transition i has obs = i + [0, .1, .2...], action = -i, reward = i % 7 - 3,
    next_obs = obs + 1, terminated on every 10th step (which also ends an episode)."""
    for i in range(n):
        obs = i + np.arange(obs_dim) / 10
        terminated = i % episode == episode - 1
        buf.add(obs, np.full(act_dim, -float(i)), float(i % 7 - 3), obs + 1, terminated)
        if terminated:
            buf.end_episode()


@pytest.mark.parametrize("kind", KINDS)
def test_make_buffer_from_dict_and_model(kind):
    model = strategies.get(kind).model_validate(KINDS[kind])
    for strategy in (KINDS[kind], model):
        buf = make_buffer(strategy, capacity=50, obs_dim=3, act_dim=2, seed=0)
        assert isinstance(buf, ReplayBuffer)
        assert buf.capacity == 50 and len(buf) == 0


@pytest.mark.parametrize(
    "strategy",
    [{"kind": "softmax", "beta": 0}, {"kind": "softmax", "beta": -1.0}, {"kind": "nope"}, {},
     {"kind": "uniform", "beta": 1.0}, {"kind": "stratified", "ratio": 1.5},
     {"kind": "stratified", "window": 1}, {"kind": "softmax", "beta": float("nan")}, "uniform"],
)
def test_invalid_strategy_raises_validation_error(strategy):
    with pytest.raises(pydantic.ValidationError):
        make_buffer(strategy, capacity=10, obs_dim=1, act_dim=1)


@pytest.mark.parametrize("sizes", [(0, 3, 1), (10, 0, 1), (10, 3, 0), (-5, 3, 1), (2.5, 3, 1)])
def test_invalid_sizes_raise_value_error(sizes):
    capacity, obs_dim, act_dim = sizes
    with pytest.raises(ValueError):
        make_buffer({"kind": "uniform"}, capacity=capacity, obs_dim=obs_dim, act_dim=act_dim)


@pytest.mark.parametrize("kind", KINDS)
def test_batch_shapes_dtypes_and_contents(kind):
    buf = make_buffer(KINDS[kind], capacity=100, obs_dim=3, act_dim=2, seed=1)
    fill(buf, 60)
    for b in (256, 1, 7):
        batch = buf.sample(b)
        assert isinstance(batch, Batch) and len(batch) == b
        assert batch.obs.shape == (b, 3) and batch.next_obs.shape == (b, 3)
        assert batch.action.shape == (b, 2)
        assert batch.reward.shape == (b,) and batch.terminated.shape == (b,)
        for t in (batch.obs, batch.action, batch.reward, batch.next_obs, batch.terminated):
            assert isinstance(t, torch.Tensor) and t.dtype == torch.float32
        assert isinstance(batch.indices, np.ndarray) and batch.indices.dtype == np.int64
        assert batch.indices.shape == (b,)
        i = batch.obs[:, 0].round()  # the transition's step
        np.testing.assert_array_equal(batch.indices, i.numpy().astype(np.int64))  # slot = step
        torch.testing.assert_close(batch.obs[:, 1], i + 0.1)
        torch.testing.assert_close(batch.next_obs, batch.obs + 1)
        torch.testing.assert_close(batch.action, -i[:, None].expand(b, 2))
        torch.testing.assert_close(batch.reward, i.remainder(7) - 3)
        torch.testing.assert_close(batch.terminated, (i.remainder(10) == 9).float())
        assert set(batch.terminated.unique().tolist()) <= {0.0, 1.0}


@pytest.mark.parametrize("kind", KINDS)
def test_same_seed_same_batches(kind):
    def run(seed):
        buf = make_buffer(KINDS[kind], capacity=40, obs_dim=3, act_dim=2, seed=seed)
        out = []
        for _ in range(3):
            fill(buf, 25)
            out.append(buf.sample(64))
        return out

    for a, b in zip(run(3), run(3)):
        np.testing.assert_array_equal(a.indices, b.indices)
        assert torch.equal(a.obs, b.obs) and torch.equal(a.reward, b.reward)
    assert any((a.indices != b.indices).any() for a, b in zip(run(3), run(4)))


@pytest.mark.parametrize("kind", KINDS)
def test_sample_on_empty_raises_value_error(kind):
    buf = make_buffer(KINDS[kind], capacity=10, obs_dim=3, act_dim=2)
    with pytest.raises(ValueError, match="no sampleable transitions"):
        buf.sample(4)
    fill(buf, 10)
    with pytest.raises(ValueError):
        buf.sample(0)


@pytest.mark.parametrize("kind", KINDS)
def test_len_fill_and_threshold(kind):
    buf = make_buffer(KINDS[kind], capacity=25, obs_dim=3, act_dim=2)
    fill(buf, 10)
    assert len(buf) == 10
    fill(buf, 35)  # 45 added: the ring keeps the last 25, of which the last 5 are unended
    model = strategies.get(kind)
    # stratified holds the running episode back (it goes to a part when it ends); the others sample it at once
    assert len(buf) == (20 if kind == "stratified" else 25)
    assert list(buf.fill()) == [part.name for part in model.buffer_parts] and sum(buf.fill().values()) == len(buf)
    assert isinstance(buf.threshold, float) if model.buffer_level else buf.threshold is None
    buf.end_episode()
    assert len(buf) == 25


def test_staged_transitions_do_not_count_and_fifo_spans_whole_capacity():
    buf = make_buffer({"kind": "stratified"}, capacity=25, obs_dim=3, act_dim=2)
    fill(buf, 27)  # two episodes ended (20 transitions, 2 of them overwritten), 7 staged
    assert len(buf) == 18 and sum(buf.fill().values()) == 18


@pytest.mark.parametrize("kind", KINDS)
def test_fifo_eviction_keeps_the_newest_transitions(kind):
    buf = make_buffer(KINDS[kind], capacity=20, obs_dim=3, act_dim=2, seed=0)
    fill(buf, 50)  # steps 30..49 stay; every episode ended
    steps = set(buf.sample(5_000).obs[:, 0].round().int().tolist())
    assert steps == set(range(30, 50))


def test_reward_must_be_finite():
    buf = make_buffer({"kind": "softmax", "beta": 1.0}, capacity=10, obs_dim=1, act_dim=1)
    for bad in (float("nan"), float("inf"), -float("inf")):
        with pytest.raises(ValueError):
            buf.add([0.0], [0.0], bad, [0.0], False)
    assert len(buf) == 0


def test_batch_is_a_copy_of_storage():
    buf = make_buffer({"kind": "uniform"}, capacity=5, obs_dim=3, act_dim=2, seed=0)
    fill(buf, 5)
    batch = buf.sample(50)
    batch.obs.zero_()
    assert (buf.sample(50).obs[:, 1] > 0).all()


def test_the_library_stays_headless_and_pickle_free():
    """Every module of ddpg/, at any depth: no import of a terminal UI package or pickle,
    and importing them all loads no UI package."""
    root = Path(__file__).resolve().parents[1]
    banned = {"textual", "typer", "rich", "pickle"}
    sources = sorted((root / "ddpg").rglob("*.py"))
    assert {"ddpg/buffers", "ddpg/strategies"} <= {s.parent.relative_to(root).as_posix() for s in sources}
    for source in sources:
        for node in ast.walk(ast.parse(source.read_text(), str(source))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            assert not {n.split(".")[0] for n in names} & banned, f"{source}:{node.lineno}"
    code = (
        "import importlib, pkgutil, sys, ddpg; "
        "[importlib.import_module(m.name) for m in pkgutil.walk_packages(ddpg.__path__, 'ddpg.')]; "
        "print([m for m in ('textual', 'typer', 'rich') if m in sys.modules])"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
