"""Statistical checks of the sampled distributions (uniform, softmax) and of the sum tree.

Chi-square goodness of fit with the p-value from a regularized incomplete gamma function
written here (scipy is not a dependency). Seeds are fixed, so each check is deterministic;
the thresholds still leave room for a correct sampler while a wrong formula fails by many
orders of magnitude (the "rejects" tests show it).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ddpg.buffers.level_tree import TOP_NODES
from ddpg.buffers.sumtree import SumTree
from ddpg.strategies.make_buffer import make_buffer

P_MIN = 1e-3  # a correct sampler's p-value stays above this
P_WRONG = 1e-8  # a wrong formula's p-value falls below this


# -- chi-square machinery -------------------------------------------------------------------


def gamma_q(a: float, x: float) -> float:
    """Regularized upper incomplete gamma Q(a, x) (Numerical Recipes' gser / gcf)."""
    if a <= 0 or x < 0:
        raise ValueError("need a > 0 and x >= 0")
    if x == 0:
        return 1.0
    log_prefactor = -x + a * math.log(x) - math.lgamma(a)
    if x < a + 1:  # series for P(a, x)
        term = total = 1.0 / a
        ap = a
        for _ in range(100_000):
            ap += 1
            term *= x / ap
            total += term
            if abs(term) < abs(total) * 1e-16:
                break
        return max(0.0, 1.0 - total * math.exp(log_prefactor))
    tiny = 1e-300  # continued fraction for Q(a, x), modified Lentz
    b = x + 1 - a
    c, d = 1 / tiny, 1 / b
    h = d
    for i in range(1, 100_000):
        an = -i * (i - a)
        b += 2
        d = an * d + b
        d = tiny if abs(d) < tiny else d
        c = b + an / c
        c = tiny if abs(c) < tiny else c
        d = 1 / d
        h *= d * c
        if abs(d * c - 1) < 1e-16:
            break
    return math.exp(log_prefactor) * h


def chi2_sf(stat: float, dof: int) -> float:
    return gamma_q(dof / 2, stat / 2)


def chi_square_pvalue(counts: np.ndarray, weights: np.ndarray) -> float:
    """Goodness of fit of ``counts`` to ``weights`` (any scale). Bins with expected count
    below 5 are merged, smallest first, so the chi-square approximation holds."""
    counts = np.asarray(counts, dtype=np.float64)
    expected = counts.sum() * np.asarray(weights, dtype=np.float64) / np.sum(weights)
    observed_groups, expected_groups = [], []
    acc_obs = acc_exp = 0.0
    for i in np.argsort(expected, kind="stable"):
        acc_obs += counts[i]
        acc_exp += expected[i]
        if acc_exp >= 5:
            observed_groups.append(acc_obs)
            expected_groups.append(acc_exp)
            acc_obs = acc_exp = 0.0
    if acc_obs or acc_exp:  # leftover small bins join the last group
        if not expected_groups:
            raise ValueError("too few samples for a chi-square test")
        observed_groups[-1] += acc_obs
        expected_groups[-1] += acc_exp
    o, e = np.array(observed_groups), np.array(expected_groups)
    if len(o) < 2:
        return 1.0 if o[0] == e[0] else 0.0
    return chi2_sf(float(np.sum((o - e) ** 2 / e)), len(o) - 1)


def test_chi2_sf_matches_known_values():
    assert chi2_sf(3.841458820694124, 1) == pytest.approx(0.05, rel=1e-9)
    assert chi2_sf(18.307038053275146, 10) == pytest.approx(0.05, rel=1e-9)
    assert chi2_sf(124.34211340400407, 100) == pytest.approx(0.05, rel=1e-7)
    assert chi2_sf(6.634896601021214, 1) == pytest.approx(0.01, rel=1e-9)
    for x in (0.1, 1.0, 7.0, 40.0):  # dof 2 is exactly exp(-x/2)
        assert chi2_sf(x, 2) == pytest.approx(math.exp(-x / 2), rel=1e-12)
    assert chi2_sf(0.0, 5) == 1.0


def test_chi_square_accepts_true_and_rejects_wrong_distribution():
    rng = np.random.default_rng(1)
    p = rng.random(40) ** 3
    p /= p.sum()
    counts = rng.multinomial(100_000, p)
    assert chi_square_pvalue(counts, p) > P_MIN
    wrong = p.copy()
    wrong[:4] *= 1.2  # a 20% error on 4 of 40 bins
    assert chi_square_pvalue(counts, wrong) < P_WRONG


# -- helpers ----------------------------------------------------------------------------------


def filled_buffer(strategy, rewards, capacity, seed=0, sample_every=0):
    """Buffer after adding one transition per reward (obs = [step]); optionally sample in between
    so lazy tree updates and anchor rebuilds happen mid-stream."""
    buf = make_buffer(strategy, capacity=capacity, obs_dim=1, act_dim=1, seed=seed)
    for step, r in enumerate(rewards):
        buf.add([step], [0.0], float(r), [step + 1], False)
        if sample_every and step % sample_every == sample_every - 1:
            buf.sample(8)
    return buf


def slot_counts(buf, n_batches, batch_size=2_000):
    counts = np.zeros(buf.capacity, dtype=np.int64)
    for _ in range(n_batches):
        batch = buf.sample(batch_size)
        counts += np.bincount(batch.indices, minlength=buf.capacity)
    return counts


def stored_rewards(rewards, capacity):
    """Reward held by each slot after FIFO writes of ``rewards`` (slot = write index % capacity)."""
    rewards = np.asarray(rewards, dtype=np.float64)
    by_slot = np.full(min(len(rewards), capacity), np.nan)
    for step, r in enumerate(rewards):
        by_slot[step % capacity] = r
    return by_slot


def softmax_weights(rewards, beta, mu=None):
    z = np.abs(rewards - (rewards.mean() if mu is None else mu)) / beta
    return np.exp(z - z.max())


# -- uniform ----------------------------------------------------------------------------------


def test_uniform_frequencies_after_eviction():
    capacity = 100
    rewards = np.arange(250.0)
    buf = filled_buffer({"kind": "uniform"}, rewards, capacity)
    counts = slot_counts(buf, 50)
    assert chi_square_pvalue(counts, np.ones(capacity)) > P_MIN
    tilted = np.ones(capacity)
    tilted[:10] = 1.15
    assert chi_square_pvalue(counts, tilted) < P_WRONG


def test_uniform_samples_only_filled_slots():
    buf = filled_buffer({"kind": "uniform"}, np.arange(30.0), capacity=1000)
    counts = slot_counts(buf, 20)
    assert counts[30:].sum() == 0
    assert chi_square_pvalue(counts[:30], np.ones(30)) > P_MIN


# -- softmax ----------------------------------------------------------------------------------

REWARDS = np.random.default_rng(7).uniform(-1.0, 1.0, 60) + 0.3 * np.linspace(0, 1, 60) ** 4


@pytest.mark.parametrize("beta", [0.05, 0.3, 1.0, 10.0])
def test_softmax_matches_formula(beta, tree_top):
    buf = filled_buffer({"kind": "softmax", "beta": beta}, REWARDS, capacity=64)
    counts = slot_counts(buf, 300)
    assert counts[len(REWARDS):].sum() == 0
    counts = counts[: len(REWARDS)]
    assert chi_square_pvalue(counts, softmax_weights(REWARDS, beta)) > P_MIN


@pytest.mark.parametrize("beta", [0.3, 1.0, 10.0])
def test_softmax_check_rejects_wrong_formulas(beta):
    buf = filled_buffer({"kind": "softmax", "beta": beta}, REWARDS, capacity=64)
    counts = slot_counts(buf, 100)[: len(REWARDS)]
    signed = np.exp((REWARDS - REWARDS.mean()) / beta)  # r instead of |r - mu|
    assert chi_square_pvalue(counts, signed) < P_WRONG
    assert chi_square_pvalue(counts, np.ones_like(REWARDS)) < P_WRONG
    if beta <= 1.0:  # near-uniform at beta=10: telling 10 from 13 would take far more samples
        assert chi_square_pvalue(counts, softmax_weights(REWARDS, beta * 1.3)) < P_WRONG


def bipedal_rewards(n=400, falls=6, seed=3):
    rng = np.random.default_rng(seed)
    rewards = np.clip(rng.normal(0.05, 0.4, n), -1.0, 1.0)
    rewards[rng.choice(n, falls, replace=False)] = -100.0
    return rewards


@pytest.mark.parametrize("beta", [1e-3, 1.0, 20.0, 1e3])
def test_softmax_bipedal_like_rewards_are_stable_and_exact(beta, tree_top):
    rewards = bipedal_rewards()
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        buf = filled_buffer({"kind": "softmax", "beta": beta}, rewards, capacity=400)
        counts = slot_counts(buf, 50)
    assert chi_square_pvalue(counts, softmax_weights(rewards, beta)) > P_MIN
    if beta <= 1.0:  # the falls carry essentially all of the mass
        assert counts[rewards == -100.0].sum() == counts.sum()


def test_softmax_mean_is_over_stored_transitions_only():
    capacity, beta = 64, 0.5
    rng = np.random.default_rng(11)
    evicted = np.full(150, 3.0)  # would move an all-time mean far from the stored one
    kept = rng.uniform(-1.0, 1.0, capacity)
    rewards = np.concatenate([evicted, kept])
    buf = filled_buffer({"kind": "softmax", "beta": beta}, rewards, capacity, sample_every=7)
    by_slot = stored_rewards(rewards, capacity)
    counts = slot_counts(buf, 100)
    assert chi_square_pvalue(counts, softmax_weights(by_slot, beta)) > P_MIN
    all_time_mu = rewards.mean()
    assert chi_square_pvalue(counts, softmax_weights(by_slot, beta, mu=all_time_mu)) < P_WRONG


def test_softmax_exact_through_anchor_rebuilds(tree_top):
    """Rising records force rebuilds (a reward beyond the tree's reach). Later rewards stay
    within reach, and evicting the high ones leaves the reach far beyond every stored reward's
    distance from the centre, which the drift and recentring rules must repair."""
    capacity, beta = 300, 0.05
    rng = np.random.default_rng(5)
    first = rng.uniform(-1.0, 1.0, capacity)
    first[[0, 1]] = -1.0, 1.0
    first[2::3] = np.linspace(5.0, 10.0, len(first[2::3]))
    later = rng.uniform(-1.0, 1.0, capacity + 37)
    rewards = np.concatenate([first, later])
    buf = filled_buffer({"kind": "softmax", "beta": beta}, rewards, capacity, sample_every=13)
    buf.sample(1)
    # White box: the reach (once beyond 9) is again MARGIN*beta beyond the stored rewards'
    # distance from the centre, which lies within their range [-1, 1].
    assert buf._sampler._reach <= 2.0 + 32 * beta
    weights = softmax_weights(stored_rewards(rewards, capacity), beta)
    assert chi_square_pvalue(slot_counts(buf, 100), weights) > P_MIN


def test_softmax_lazy_updates_with_interleaved_sampling(tree_top):
    capacity, beta = 3000, 0.2
    rng = np.random.default_rng(9)
    rewards = np.concatenate([rng.normal(0, 0.3, 4500), [2.5, -2.0], rng.normal(0, 0.3, 700)])
    buf = filled_buffer({"kind": "softmax", "beta": beta}, rewards, capacity, sample_every=3)
    weights = softmax_weights(stored_rewards(rewards, capacity), beta)
    assert chi_square_pvalue(slot_counts(buf, 100), weights) > P_MIN


def test_softmax_exact_while_the_mean_drifts_from_the_centre(tree_top):
    """Writes after the tree was built move the mean off the tree's centre, within the
    recentring tolerance: rejection makes the draws follow the softmax around the mean, which
    the softmax around the centre does not fit."""
    rng = np.random.default_rng(2)
    rewards = np.concatenate([rng.normal(0.0, 1.0, 300), np.full(15, 0.8)])
    buf = filled_buffer({"kind": "softmax", "beta": 1.0}, rewards[:300], capacity=400, seed=3)
    buf.sample(1)  # the tree, centred on the mean of the first 300
    for r in rewards[300:]:
        buf.add([0.0], [0.0], float(r), [0.0], False)
    sampler = buf._sampler
    centre = sampler._center
    assert 0.02 < abs(sampler.mean_reward() - centre) < 0.05  # inside the tolerance: no rebuild
    counts = slot_counts(buf, 100)[: len(rewards)]
    assert sampler._center == centre
    stored = rewards.astype(np.float32).astype(np.float64)
    assert chi_square_pvalue(counts, softmax_weights(stored, 1.0)) > P_MIN
    assert chi_square_pvalue(counts, softmax_weights(stored, 1.0, mu=centre)) < P_WRONG
    assert sampler._accept_rate > 0.9


def test_softmax_one_slot_leaf_is_its_batch_leaf():
    """The one-slot leaf a step's refresh uses is the batch leaves' value (0 past the stored)."""
    rewards = np.random.default_rng(4).normal(-3.0, 2.0, 50)
    sampler = filled_buffer({"kind": "softmax", "beta": 0.7}, rewards, capacity=64)._sampler
    sampler.sample_indices(1, np.random.default_rng(0))  # centre and reach set
    slots = np.arange(64)
    batch = sampler._leaf_weights(slots)
    one = [sampler._leaf_weight(int(slot)) for slot in slots]
    assert one == pytest.approx(batch, rel=1e-15, abs=0) and batch[50:].max() == 0.0 < batch[:50].min()


def test_softmax_equal_rewards_is_uniform():
    buf = filled_buffer({"kind": "softmax", "beta": 0.01}, np.full(40, -0.5), capacity=40)
    assert chi_square_pvalue(slot_counts(buf, 30), np.ones(40)) > P_MIN


# -- sum tree ---------------------------------------------------------------------------------


# Trees searched from the root alone, from a few top nodes, and (small trees) as a whole.
TOPS = [1, 4, TOP_NODES]


@settings(max_examples=60, deadline=None)
@given(
    leaves=st.lists(st.integers(0, 50), min_size=1, max_size=70).filter(lambda v: sum(v) > 0),
    data=st.data(),
    top_nodes=st.sampled_from(TOPS),
)
def test_sumtree_find_matches_prefix_sums(leaves, data, top_nodes):
    """Integer weights make every sum exact, so find must equal searchsorted exactly."""
    values = np.array(leaves, dtype=np.float64)
    tree = SumTree(len(values), top_nodes=top_nodes)
    half = len(values) // 2
    tree.set_all(values[:half])
    tree.set(np.arange(half, len(values)), values[half:])  # incremental path too
    cumulative = np.cumsum(values)
    assert tree.total() == cumulative[-1]
    prefixes = np.array(data.draw(st.lists(st.integers(0, int(cumulative[-1]) - 1), min_size=1)))
    prefixes = prefixes + data.draw(st.sampled_from([0.0, 0.5]))
    expected = np.searchsorted(cumulative, prefixes, side="right")
    np.testing.assert_array_equal(tree.find(prefixes), expected)
    assert np.all(tree.get(tree.find(prefixes)) > 0)


@pytest.mark.parametrize("top_nodes", TOPS)
def test_sumtree_tiny_weights_keep_their_own_intervals(top_nodes):
    tiny = SumTree(5, top_nodes=top_nodes)
    tiny.set_all(np.array([0, 1e-200, 0, 3e-200, 0]))
    assert tiny.total() == pytest.approx(4e-200, rel=1e-12)
    np.testing.assert_array_equal(tiny.find(np.array([0.5e-200, 2e-200, 3.9e-200])), [1, 3, 3])


@pytest.mark.parametrize("top_nodes", TOPS)
def test_sumtree_incremental_equals_rebuild_and_last_write_wins(top_nodes):
    rng = np.random.default_rng(0)
    capacity = 1000
    tree, fresh = SumTree(capacity, top_nodes=top_nodes), SumTree(capacity, top_nodes=top_nodes)
    values = np.zeros(capacity)
    for size in (1, 3, 16, 17, 200, 5):  # both the scalar and the vectorized update paths
        slots = rng.integers(0, capacity, size)
        new = rng.random(size) * 10.0 ** rng.integers(-30, 3, size)
        tree.set(slots, new)
        for s, v in zip(slots, new):
            values[s] = v
    fresh.set_all(values)
    np.testing.assert_array_equal(tree._nodes, fresh._nodes)
    np.testing.assert_array_equal(tree.get(np.arange(capacity)), values)


def test_sumtree_rejects_bad_weights():
    tree = SumTree(8)
    for bad in ([-1.0], [np.nan], [np.inf]):
        with pytest.raises(ValueError):
            tree.set([0], bad)
        with pytest.raises(ValueError):
            tree.set(np.arange(20) % 8, np.full(20, bad[0]))
        with pytest.raises(ValueError):
            tree.set_all(np.array(bad))
    with pytest.raises(IndexError):
        tree.set([8], [1.0])


@pytest.mark.parametrize("top_nodes", TOPS)
@pytest.mark.parametrize("capacity", [1, 2, 3, 1000])
def test_a_tree_that_computes_its_leaves_matches_one_that_stores_them(capacity, top_nodes):
    rng = np.random.default_rng(capacity)
    weights = rng.exponential(size=capacity)
    stored = SumTree(capacity, top_nodes=top_nodes)
    computed = SumTree(capacity, leaves=lambda slots: weights[slots], top_nodes=top_nodes)
    # and one that refreshes a few slots from their leaves one by one, in Python floats
    scalar = SumTree(capacity, leaves=lambda slots: weights[slots], leaf=lambda slot: float(weights[slot]),
                     top_nodes=top_nodes)
    one = SumTree(capacity, leaves=lambda slots: weights[slots], leaf=lambda slot: float(weights[slot]),
                  top_nodes=top_nodes)
    assert computed._nodes.size < stored._nodes.size or capacity == 1
    stored.set_all(weights)
    for tree in (computed, scalar, one):
        tree.refresh_all()
    for change in range(3):
        assert computed.total() == pytest.approx(stored.total(), rel=1e-12)
        prefix = rng.random(5_000) * stored.total()
        assert np.array_equal(computed.find(prefix), stored.find(prefix))
        assert np.array_equal(computed.get(np.arange(capacity)), weights)
        slots = rng.integers(0, capacity, 1 + change * 40)  # some weights change, some become 0
        weights[slots] = rng.exponential(size=slots.size) * (change != 1)
        stored.set(slots, weights[slots])
        computed.refresh(slots)
        scalar.refresh(slots)
        for slot in slots.tolist():  # the one-slot refresh of an env step's write
            one.refresh([slot])
        assert np.array_equal(scalar._nodes, computed._nodes)
        assert np.array_equal(one._nodes, computed._nodes)
        assert scalar.total() == computed.total()
        # one slot at a time shifts the prefix sums slot by slot: the same nodes, rounded apart
        assert one.total() == pytest.approx(computed.total(), rel=1e-12)
    with pytest.raises(TypeError, match="refresh"):
        computed.set([0], [1.0])
    with pytest.raises(IndexError):
        one.refresh([capacity])
