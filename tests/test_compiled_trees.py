"""The trees' compiled loops (ddpg/buffers/compiled.py) against their numpy paths: the same
slots drawn and the same nodes written, bit for bit, for every layout the trees take (leaves
stored or computed, the top cut at the leaves or above them, pads past the capacity), and the
samplers built on them drawing the same batches either way."""

from __future__ import annotations

import numpy as np
import pytest

from ddpg.buffers import compiled
from ddpg.buffers.per import MinTree
from ddpg.buffers.sumtree import SumTree
from ddpg.strategies.make_buffer import make_buffer

pytestmark = pytest.mark.skipif(compiled._build() is None, reason="numba is not installed")

# Capacities around the top's size (TOP_NODES = 1,024 nodes) and odd ones, which leave pads.
CAPACITIES = [1, 2, 3, 17, 1023, 1024, 1025, 2049, 5_000, 70_001]


@pytest.fixture
def paths():
    """Calls ``fn`` once on the numpy paths and once compiled; restores the default after."""
    def both(fn):
        compiled.set_enabled(False)
        numpy_result = fn()
        compiled.set_enabled(True)
        assert compiled.kernels() is not None
        return numpy_result, fn()
    yield both
    compiled.set_enabled(None)  # the default again (kernels where numba is installed)


def _weights(rng, n):
    """Whole numbers, 0 among them: every sum is exact, so a query on a whole number lands on
    a boundary between slots, where going left or right is decided by ``>=`` exactly."""
    return rng.integers(0, 4, n).astype(np.float64)


def _queries(rng, total):
    """Random prefixes in [0, total), and whole numbers: the boundaries."""
    boundaries = rng.integers(0, max(int(total), 1), 300).astype(np.float64)
    return np.concatenate([rng.random(300) * total, boundaries])


@pytest.mark.parametrize("capacity", CAPACITIES)
@pytest.mark.parametrize("computed", [False, True])
def test_find_and_refresh_match_the_numpy_paths_bit_for_bit(paths, capacity, computed):
    def run():
        rng = np.random.default_rng(capacity)
        leaves = _weights(rng, capacity)
        if computed:
            tree = SumTree(capacity, leaves=lambda s: leaves[s], leaf=lambda s: float(leaves[s]), top_nodes=8)
            tree.refresh_all()
        else:
            tree = SumTree(capacity, top_nodes=8)
            tree.set_all(leaves)
        drawn, nodes = [], []
        for _ in range(5):
            drawn.append(tree.find(_queries(rng, tree.total())))
            slots = rng.integers(0, capacity, 40)
            values = _weights(rng, 40)
            if computed:
                leaves[slots] = values
                tree.refresh(slots)
            else:
                tree.set(slots, values)
            nodes.append(tree._nodes.copy())
            drawn.append(tree.find(np.linspace(0.0, tree.total(), 257)))  # the edges too
        return drawn, nodes, tree.total()

    (numpy_drawn, numpy_nodes, numpy_total), (drawn, nodes, total) = paths(run)
    assert total == numpy_total
    for a, b in zip(numpy_drawn, drawn):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(numpy_nodes, nodes):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("capacity", CAPACITIES)
def test_the_min_tree_climbs_as_numpy_does(paths, capacity):
    def run():
        rng = np.random.default_rng(capacity + 1)
        leaves = rng.uniform(0.01, 3.0, capacity).astype(np.float32)
        tree = MinTree(capacity, leaves=lambda s: leaves[s], leaf=lambda s: float(leaves[s]), top_nodes=8)
        tree.refresh_all()
        seen = []
        for _ in range(5):
            slots = rng.integers(0, capacity, 40)
            leaves[slots] = rng.uniform(0.001, 3.0, 40).astype(np.float32)
            tree.refresh(slots)
            seen.append((tree._nodes.copy(), tree.min()))
        return seen

    numpy_seen, seen = paths(run)
    for (a, min_a), (b, min_b) in zip(numpy_seen, seen):
        np.testing.assert_array_equal(a, b)
        assert min_a == min_b


@pytest.mark.parametrize("kind", ["per", "lap", "softmax"])
def test_a_sampler_draws_the_same_batches_with_or_without_the_kernels(paths, kind):
    def run():
        rng = np.random.default_rng(7)
        buffer = make_buffer({"kind": kind}, 3_000, 3, 1, seed=11)
        batches = []
        for step in range(2_500):
            obs = rng.standard_normal(3).astype(np.float32)
            buffer.add(obs, rng.uniform(-1, 1, 1).astype(np.float32), float(rng.normal()), obs, False)
            if step >= 300 and step % 50 == 0:
                batch = buffer.sample(256)
                batches.append(batch.indices.copy())
                if buffer.prioritized:
                    buffer.update_priorities(batch.indices, rng.normal(0.0, 2.0, 256))
                    batches.append(batch.weights.numpy().copy() if batch.weights is not None else None)
        return batches

    numpy_batches, batches = paths(run)
    assert len(batches) == len(numpy_batches) > 0
    for a, b in zip(numpy_batches, batches):
        if a is None:
            assert b is None
        else:
            np.testing.assert_array_equal(a, b)


def test_the_switch_turns_the_kernels_off(monkeypatch):
    monkeypatch.setenv("DDPG_TUI_NUMBA", "0")
    monkeypatch.setattr(compiled, "_enabled", None)
    assert compiled.kernels() is None
    monkeypatch.setenv("DDPG_TUI_NUMBA", "1")
    monkeypatch.setattr(compiled, "_enabled", None)
    assert compiled.kernels() is not None
