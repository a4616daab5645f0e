"""Proportional prioritized replay (``per``): sampled frequencies follow p_i^alpha, importance
weights follow (N P(i))^-beta / max_j (N P(j))^-beta, new and overwriting transitions get the
largest priority seen, beta anneals from beta0 to 1, state dicts continue exactly, configs
validate. Chi-square machinery and state-dict helpers come from the sibling test modules."""

from __future__ import annotations

import numpy as np
import pydantic
import pytest
import torch
from pydantic import ValidationError
from test_buffer_sampling import P_MIN, P_WRONG, chi_square_pvalue
from test_buffer_state import _set, assert_refused_unchanged, check_continuation, roundtrip

from ddpg.buffers import Batch, ReplayBuffer
from ddpg.configuration.builder import build_config
from ddpg.configuration.models import RunConfig
from ddpg.configuration.presets import describe_errors
from ddpg.strategies.make_buffer import make_buffer
from ddpg.strategies.per import DEFAULT_BETA_STEPS, PerStrategy

OBS, ACT = 3, 2


def per(**kw) -> dict:
    return {"kind": "per", **kw}


def filled(strategy, n, capacity, seed=0, **kw) -> ReplayBuffer:
    """n transitions; transition t has obs [t, t, t] and reward t % 5."""
    buf = make_buffer(strategy, capacity, OBS, ACT, seed=seed, **kw)
    for t in range(n):
        buf.add(np.full(OBS, t), np.zeros(ACT), float(t % 5), np.full(OBS, t + 1), False)
    return buf


def slot_counts(buf, n_batches, batch_size=4_000) -> np.ndarray:
    counts = np.zeros(buf.capacity, dtype=np.int64)
    for _ in range(n_batches):
        counts += np.bincount(buf.sample(batch_size).indices, minlength=buf.capacity)
    return counts


def leaves(buf) -> np.ndarray:
    return buf._sampler.priorities()


LEAF_RTOL = 2**-24  # leaves are stored as float32: p^alpha to the nearest float32


# -- frequencies ------------------------------------------------------------------------------


@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0])
def test_frequencies_follow_priorities_to_the_alpha(alpha, tree_top):
    capacity = 60
    buf = filled(per(alpha=alpha, eps=1e-3), 150, capacity, seed=int(alpha * 10))  # wrapped
    rng = np.random.default_rng(0)
    td = rng.normal(0, 1, capacity) * rng.exponential(1.0, capacity) * 3  # some near 0
    buf.update_priorities(np.arange(capacity), td)
    # A second, partial update with a repeated slot: the last value wins.
    buf.update_priorities(np.array([3, 7, 3]), np.array([10.0, -0.5, 0.25]))
    td[[3, 7]] = [0.25, -0.5]
    p = np.abs(td) + 1e-3
    counts = slot_counts(buf, 50)  # 200,000 draws
    assert chi_square_pvalue(counts, p**alpha) > P_MIN
    wrong = p ** (alpha + 0.25)  # a quarter off in alpha
    assert chi_square_pvalue(counts, wrong) < P_WRONG
    if alpha > 0:
        assert chi_square_pvalue(counts, np.ones(capacity)) < P_WRONG  # not uniform


def test_new_transitions_are_drawn_at_the_largest_priority_seen():
    buf = filled(per(alpha=1.0), 20, 40)
    buf.update_priorities(np.arange(20), np.linspace(0.0, 1.5, 20))
    for t in range(20, 30):  # ten new ones at max priority 1.5 + eps
        buf.add(np.full(OBS, t), np.zeros(ACT), 0.0, np.full(OBS, t), False)
    expected = np.concatenate([np.linspace(0.0, 1.5, 20) + 1e-6, np.full(10, 1.5 + 1e-6)])
    counts = slot_counts(buf, 25)[:30]
    assert chi_square_pvalue(counts, expected) > P_MIN
    assert slot_counts(buf, 1)[30:].sum() == 0  # never a slot that holds nothing


# -- priorities -------------------------------------------------------------------------------


def test_priorities_start_at_one_and_new_ones_take_the_running_max():
    buf = filled(per(alpha=0.5, eps=0.01), 5, 10)
    np.testing.assert_array_equal(leaves(buf), np.ones(5))  # max priority starts at 1
    buf.update_priorities(np.arange(5), np.array([0.5, -2.0, 9.0, 0.1, 0.2]))
    p = np.abs([0.5, -2.0, 9.0, 0.1, 0.2]) + 0.01
    np.testing.assert_allclose(leaves(buf), p**0.5, rtol=LEAF_RTOL)
    assert buf._sampler.max_priority == pytest.approx(9.01)
    buf.update_priorities(np.array([2]), np.array([0.0]))  # the max is the max ever seen
    assert buf._sampler.max_priority == pytest.approx(9.01)
    buf.add(np.zeros(OBS), np.zeros(ACT), 0.0, np.zeros(OBS), False)
    assert leaves(buf)[5] == pytest.approx(9.01**0.5, rel=LEAF_RTOL)
    buf.update_priorities(np.array([0]), np.array([-20.0]))
    buf.add(np.zeros(OBS), np.zeros(ACT), 0.0, np.zeros(OBS), False)
    assert leaves(buf)[6] == pytest.approx(20.01**0.5, rel=LEAF_RTOL)


def test_an_evicted_slot_gets_the_max_priority_and_leaves_the_minimum(tree_top):
    buf = filled(per(alpha=1.0, beta0=1.0), 4, 4)
    buf.update_priorities(np.arange(4), np.array([0.001, 1.0, 2.0, 4.0]))
    batch = buf.sample(4_000)
    # slot 0 is the least likely (p = 0.001 + eps): weight 1; the others P_min / P_i.
    p = np.array([0.001, 1.0, 2.0, 4.0]) + 1e-6
    np.testing.assert_allclose(batch.weights.numpy(), p.min() / p[batch.indices], rtol=1e-6)
    buf.add(np.full(OBS, 9), np.zeros(ACT), 1.0, np.full(OBS, 9), False)  # overwrites slot 0
    assert len(buf) == 4
    p[0] = 4.0 + 1e-6  # the max priority seen
    np.testing.assert_allclose(leaves(buf), p, rtol=LEAF_RTOL)
    batch = buf.sample(4_000)
    np.testing.assert_allclose(batch.weights.numpy(), p.min() / p[batch.indices], rtol=1e-6)
    assert batch.weights.max().item() == 1.0  # slot 1 is the minimum now
    assert chi_square_pvalue(np.bincount(batch.indices, minlength=4), p) > P_MIN


def test_one_slot_writes_leave_both_trees_as_a_rebuild_would(tree_top):
    """add() refreshes its slot's ancestors in Python floats; a batch of priorities takes
    numpy. Node for node, both trees then equal trees rebuilt from the leaves."""
    rng = np.random.default_rng(5)
    buf = filled(per(alpha=0.6), 300, 128)  # wraps around: evicted slots are written again
    for _ in range(20):
        slots = rng.integers(0, 128, int(rng.integers(1, 40)))
        buf.update_priorities(slots, rng.exponential(size=slots.size))
        buf.add(np.zeros(OBS), np.zeros(ACT), 0.0, np.zeros(OBS), False)
    sampler = buf._sampler
    tree, low = sampler._tree._nodes.copy(), sampler._min._nodes.copy()
    sampler._tree.refresh_all()
    sampler._min.refresh_all()
    np.testing.assert_array_equal(sampler._tree._nodes, tree)
    np.testing.assert_array_equal(sampler._min._nodes, low)
    assert sampler._min.min() == leaves(buf).min()


# -- importance weights and beta ------------------------------------------------------------------


def test_weights_follow_the_formula_by_hand():
    """alpha 0.5, beta 0.7 (beta0 = 0.7 after 0 of 1e9 steps, as good as constant):
    p = |delta| + eps; P(i) = p_i^a / sum p^a; w_i = (N P(i))^-b / max_j (N P(j))^-b."""
    eps = 1e-6
    buf = filled(per(alpha=0.5, beta0=0.7, beta_steps=10**9, eps=eps), 4, 8)
    buf.update_priorities(np.arange(4), np.array([1.0, -3.0, 0.0, 7.0]))
    p = np.array([1.0, 3.0, 0.0, 7.0]) + eps
    beta = 0.7 + 0.3 * 4 / 1e9
    P = np.sqrt(p) / np.sqrt(p).sum()
    w_all = (4 * P) ** -beta
    w_all /= w_all.max()  # max over the 4 stored transitions: slot 2's
    assert w_all[2] == 1.0 and w_all[3] == pytest.approx(((1e-6 / 7.000001) ** 0.5) ** 0.7)
    batch = buf.sample(20_000)
    assert batch.weights.dtype == torch.float32 and batch.weights.shape == (20_000,)
    np.testing.assert_allclose(batch.weights.numpy(), w_all[batch.indices], rtol=1e-6)
    # Slot 2 (P ~ 2e-4) is missing from most batches, yet it sets the normalisation.
    small = buf.sample(8)
    if 2 not in small.indices:
        assert small.weights.max().item() < 0.1
    np.testing.assert_allclose(small.weights.numpy(), w_all[small.indices], rtol=1e-6)


def test_beta_anneals_linearly_from_beta0_to_one_over_beta_steps():
    buf = make_buffer(per(alpha=1.0, beta0=0.4, beta_steps=10), 100, OBS, ACT, seed=0)
    betas = []
    for t in range(1, 26):
        buf.add(np.zeros(OBS), np.zeros(ACT), 0.0, np.zeros(OBS), False)
        betas.append(buf._sampler.beta)
    np.testing.assert_allclose(betas, [0.4 + 0.6 * min(1.0, t / 10) for t in range(1, 26)], rtol=1e-15)
    assert betas[9] == betas[-1] == 1.0
    # At beta = 1 the weights undo the sampling exactly: w_i = P_min / P(i).
    buf.update_priorities(np.arange(25), np.arange(25) + 1.0)
    batch = buf.sample(5_000)
    p = np.arange(25) + 1.0 + 1e-6
    np.testing.assert_allclose(batch.weights.numpy(), p.min() / p[batch.indices], rtol=1e-6)
    # At the start, beta = beta0: one transition, then 4 more (beta 0.4 + 0.6 * 5/10 = 0.7).
    early = make_buffer(per(alpha=1.0, beta0=0.4, beta_steps=10), 100, OBS, ACT, seed=0)
    early.add(np.zeros(OBS), np.zeros(ACT), 0.0, np.zeros(OBS), False)
    assert early._sampler.beta == pytest.approx(0.46)
    for _ in range(4):
        early.add(np.zeros(OBS), np.zeros(ACT), 0.0, np.zeros(OBS), False)
    early.update_priorities(np.arange(5), np.array([1.0, 2.0, 3.0, 4.0, 5.0]))
    batch = early.sample(2_000)
    p = np.arange(1, 6) + 1e-6
    np.testing.assert_allclose(batch.weights.numpy(), (p.min() / p[batch.indices]) ** 0.7, rtol=1e-6)


def test_alpha_zero_is_uniform_with_unit_weights():
    buf = filled(per(alpha=0.0, beta0=0.0), 30, 30)
    buf.update_priorities(np.arange(30), np.linspace(-5, 5, 30))
    batch = buf.sample(1_000)
    assert torch.equal(batch.weights, torch.ones(1_000))


def test_beta_horizon_comes_from_the_strategy_then_the_run_then_the_default():
    def horizon(strategy, **kw):
        return make_buffer(strategy, 10, OBS, ACT, **kw)._sampler.state_dict()["beta_steps"]

    assert horizon(per()) == DEFAULT_BETA_STEPS
    assert horizon(per(), run_steps=20_000) == 20_000
    assert horizon(per(beta_steps=500), run_steps=20_000) == 500
    assert horizon(PerStrategy(beta_steps=7)) == 7
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="run_steps"):
            make_buffer(per(), 10, OBS, ACT, run_steps=bad)
    assert RunConfig().step_budget() == 20_000
    episodes = RunConfig.model_validate({"train": {"episodes": 30}})
    assert episodes.step_budget(200) == 6_000 and episodes.step_budget() is None


# -- buffer API -------------------------------------------------------------------------------


def test_batches_carry_weights_only_for_per():
    for strategy in ({"kind": "uniform"}, {"kind": "softmax", "beta": 1.0}):
        buf = filled(strategy, 20, 20)
        batch = buf.sample(8)
        assert batch.weights is None and not buf.prioritized
        buf.update_priorities(batch.indices, np.ones(8))  # a no-op
    buf = filled(PerStrategy(), 20, 20)
    assert buf.prioritized and buf.fill() == {"all": 20} and buf.threshold is None
    batch = buf.sample(8)
    assert isinstance(batch, Batch) and batch.weights.shape == (8,)
    assert Batch(*[getattr(batch, f) for f in ("obs", "action", "reward", "next_obs",
                                               "terminated", "indices")]).weights is None
    td = torch.randn(8, 1, requires_grad=True)  # tensors are taken as they come
    buf.update_priorities(batch.indices, td)
    want = np.abs(td.detach().numpy().reshape(-1).astype(np.float64)) + 1e-6
    got = leaves(buf)[batch.indices]
    last = {s: i for i, s in enumerate(batch.indices)}  # a repeated slot keeps its last value
    np.testing.assert_allclose(got, [want[last[s]] ** 0.6 for s in batch.indices], rtol=LEAF_RTOL)


def test_update_priorities_refuses_bad_input_and_changes_nothing():
    buf = filled(per(), 10, 20)
    before = leaves(buf).copy()
    for indices, td, match in [
        (np.arange(3), np.ones(2), "3 indices but 2"),
        (np.array([0, 10]), np.ones(2), "stored slots"),
        (np.array([-1]), np.ones(1), "stored slots"),
        (np.array([0.0]), np.ones(1), "integers"),
        (np.array([0, 1]), np.array([1.0, np.nan]), "finite"),
        (np.array([0]), np.array([np.inf]), "finite"),
    ]:
        with pytest.raises(ValueError, match=match):
            buf.update_priorities(indices, td)
    np.testing.assert_array_equal(leaves(buf), before)
    buf.update_priorities(np.array([], dtype=np.int64), np.array([]))
    with pytest.raises(ValueError, match="no sampleable"):
        make_buffer(per(), 5, OBS, ACT).sample(1)


def test_large_capacity_sampling_stays_in_the_stored_slots_and_is_seeded():
    big = make_buffer(per(), 2**20, 1, 1, seed=3)
    for t in range(3_000):
        big.add([t], [0.0], 0.0, [t], False)
    big.update_priorities(np.arange(3_000), np.arange(3_000) % 17)
    a = big.sample(256)
    assert a.indices.max() < 3_000
    twin = make_buffer(per(), 2**20, 1, 1, seed=3)
    for t in range(3_000):
        twin.add([t], [0.0], 0.0, [t], False)
    twin.update_priorities(np.arange(3_000), np.arange(3_000) % 17)
    b = twin.sample(256)
    assert np.array_equal(a.indices, b.indices) and torch.equal(a.weights, b.weights)


# -- config -----------------------------------------------------------------------------------


@pytest.mark.parametrize("override, path, rule", [
    ({"alpha": 2}, "buffer.strategy.alpha", "less than or equal to 1"),
    ({"alpha": -0.1}, "buffer.strategy.alpha", "greater than or equal to 0"),
    ({"beta0": 1.5}, "buffer.strategy.beta0", "less than or equal to 1"),
    ({"beta_steps": 0}, "buffer.strategy.beta_steps", "greater than or equal to 1"),
    ({"eps": 0}, "buffer.strategy.eps", "greater than 0"),
    ({"eps": float("nan")}, "buffer.strategy.eps", "finite"),
])
def test_invalid_per_values_name_the_field(override, path, rule):
    with pytest.raises(ValidationError) as info:
        build_config(None, {"buffer": {"strategy": per(**override)}})
    lines = describe_errors(info.value)
    assert any(line.startswith(f"{path}:") and rule in line for line in lines), lines
    with pytest.raises(pydantic.ValidationError):
        make_buffer(per(**override), 10, OBS, ACT)


def test_per_config_typos_summary_and_presets():
    with pytest.raises(ValidationError) as info:
        build_config(None, {"buffer": {"strategy": per(alhpa=0.5)}})
    (line,) = describe_errors(info.value)
    assert line.startswith("buffer.strategy.alhpa: unknown field for strategy 'per'")
    assert "did you mean 'alpha'" in line
    c = build_config("pendulum-uniform", strategy_kind="per")
    assert c.buffer.strategy == PerStrategy() and c.strategy_summary() == "per alpha=0.6 beta0=0.4"
    for name, env in (("pendulum-per", "Pendulum-v1"), ("bipedal-per", "BipedalWalker-v3")):
        c = build_config(name)
        assert c.env.id == env and c.buffer.strategy == PerStrategy()
        uniform = build_config(name.replace("-per", "-uniform"))
        assert c.model_dump(exclude={"description", "buffer"}) == uniform.model_dump(
            exclude={"description", "buffer"})
        assert c.buffer.size == uniform.buffer.size


# -- state dicts ------------------------------------------------------------------------------


def script(seed: int, steps: int, max_len: int = 40) -> list[tuple]:
    """Adds with episode ends; every 4th step a batch of 32 whose TD errors (a seeded draw,
    a few large) go back as priorities, as the trainer does after each update."""
    rng = np.random.default_rng(seed)
    ops, t = [], 0
    for i in range(steps):
        obs = rng.standard_normal(OBS).astype(np.float32)
        ops.append(("add", obs, rng.uniform(-1, 1, ACT), float(rng.normal()), obs + 1, False))
        t += 1
        if t == max_len:
            ops.append(("end",))
            t = 0
        if i % 4 == 3:
            ops.append(("sample", 32, rng.standard_cauchy(32)))
    return ops


def step(buf, op) -> tuple:
    if op[0] == "add":
        buf.add(*op[1:])
    elif op[0] == "end":
        buf.end_episode()
    seen = (len(buf), buf.fill(), buf._sampler.beta)
    if op[0] != "sample":
        return seen
    b = buf.sample(op[1])
    buf.update_priorities(b.indices, op[2])
    s = buf._sampler
    return seen + (b.indices, b.weights, b.obs, b.reward, s._tree._nodes.copy(), s._min._nodes.copy(),
                   s.max_priority)


STRATEGY = per(alpha=0.6, beta0=0.4, beta_steps=500)


@pytest.mark.parametrize("capacity", [300, 97])
def test_per_continues_exactly(capacity, tmp_path, tree_top):
    ops = script(0, 700)
    cuts = set(range(0, len(ops), 61)) | {1, len(ops) - 1}
    states = check_continuation(STRATEGY, capacity, ops, cuts, tmp_path, apply=step,
                                other_history=lambda cut: script(cut + 1, 60), dims=(OBS, ACT))
    assert any(s["sampler"]["adds"] > capacity for s in states)  # wrapped
    assert any(s["sampler"]["max_priority"] > 1 for s in states)


def test_per_state_holds_only_the_filled_slots(tmp_path):
    empty = make_buffer(STRATEGY, 10**6, 24, 4, seed=0)
    torch.save(empty.state_dict(), tmp_path / "empty.pt")
    assert (tmp_path / "empty.pt").stat().st_size < 10_000
    state = roundtrip(filled(STRATEGY, 100, 10**6).state_dict(), tmp_path / "some.pt")
    assert state["sampler"]["leaves"].shape == (100,)


BAD_STATES = [
    (_set("kind", "uniform"), "'uniform' buffer"),
    (_set("sampler.alpha", 0.5), "alpha"),
    (_set("sampler.beta_steps", 501), "beta_steps"),
    (_set("sampler.eps", 1e-3), "eps"),
    (_set("sampler.beta0", 1), "beta0 must be a finite float"),
    (_set("sampler.leaves", lambda t: t.float()), "leaves must be a torch.float64"),
    (_set("sampler.leaves", lambda t: t[1:]), "leaves must be"),
    (_set("sampler.leaves", lambda t: t.index_fill(0, torch.tensor([3]), 0.0)), "> 0"),
    (_set("sampler.leaves", lambda t: t.index_fill(0, torch.tensor([3]), float("nan"))), "finite"),
    (_set("sampler.leaves", lambda t: t * 1e6), "max_priority"),
    (_set("sampler.max_priority", 0.5), "max_priority"),
    (_set("sampler.max_priority", float("inf")), "max_priority"),
    (_set("sampler.adds", lambda n: n + 1), "not full"),
    (_set("sampler.adds", 2), "adds must be an int"),
    (_set("sampler.adds", KeyError), "missing keys \\['adds'\\]"),
]


@pytest.mark.parametrize("tamper, match", BAD_STATES)
def test_unfit_per_states_raise_and_change_nothing(tamper, match, tmp_path):
    assert_refused_unchanged(STRATEGY, tamper, match, tmp_path)
