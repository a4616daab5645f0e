"""Loss-adjusted prioritized replay (``lap``): sampled frequencies follow max(|delta|, 1)^alpha,
new and overwriting transitions get the largest priority seen, batches carry no weights, the
critic's loss is Huber, state dicts continue exactly and bad ones are refused, configs
validate. Chi-square machinery and state-dict helpers come from the sibling test modules."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from pydantic import ValidationError
from test_buffer_per import ACT, OBS, filled, leaves, script, slot_counts
from test_buffer_sampling import P_MIN, P_WRONG, chi_square_pvalue
from test_buffer_state import _set, assert_refused_unchanged, check_continuation

from ddpg import strategies
from ddpg.buffers.lap import LapSampler
from ddpg.configuration.builder import build_config
from ddpg.configuration.presets import describe_errors
from ddpg.strategies.lap import LapStrategy
from ddpg.strategies.make_buffer import make_buffer

LEAF_RTOL = 2**-24  # leaves are stored as float32: p^alpha to the nearest float32


def lap(**kw) -> dict:
    return {"kind": "lap", **kw}


def add(buf, n: int) -> None:
    for t in range(n):
        buf.add(np.full(OBS, t), np.zeros(ACT), 0.0, np.full(OBS, t + 1), False)


# -- frequencies ------------------------------------------------------------------------------


@pytest.mark.parametrize("alpha", [0.4, 1.0])
def test_frequencies_follow_clipped_priorities_to_the_alpha(alpha, tree_top):
    capacity = 60
    buf = filled(lap(alpha=alpha), 150, capacity, seed=int(alpha * 10))  # wrapped
    td = np.random.default_rng(0).normal(0, 1.5, capacity)  # about half below 1 in magnitude, some near 0
    assert 20 < (np.abs(td) < 1).sum() < 40
    buf.update_priorities(np.arange(capacity), td)
    # A second, partial update with a repeated slot: the last value wins.
    buf.update_priorities(np.array([3, 7, 3]), np.array([10.0, -0.05, 4.0]))
    td[[3, 7]] = [4.0, -0.05]
    p = np.maximum(np.abs(td), 1.0)
    counts = slot_counts(buf, 50)  # 200,000 draws
    assert chi_square_pvalue(counts, p**alpha) > P_MIN
    assert chi_square_pvalue(counts, (np.abs(td) + 1e-6) ** alpha) < P_WRONG  # no clip at 1 (PER's)
    assert chi_square_pvalue(counts, (np.abs(td) + 1) ** alpha) < P_WRONG  # shifted, not clipped
    assert chi_square_pvalue(counts, np.ones(capacity)) < P_WRONG  # not uniform


def test_new_and_overwriting_transitions_get_the_largest_priority_seen(tree_top):
    buf = filled(lap(alpha=0.5), 20, 30)
    np.testing.assert_array_equal(leaves(buf), np.ones(20))  # the max priority starts at 1
    buf.update_priorities(np.arange(20), np.full(20, 0.25))  # all clipped to 1: the max stays 1
    assert buf._sampler.max_priority == 1.0
    add(buf, 1)
    assert leaves(buf)[20] == 1.0
    td = np.linspace(-3.0, 3.0, 21)
    buf.update_priorities(np.arange(21), td)
    buf.update_priorities(np.array([0, 20]), np.array([0.0, 0.5]))  # the max is the max ever seen: 3
    td[[0, 20]] = [0.0, 0.5]
    assert buf._sampler.max_priority == 3.0
    add(buf, 14)  # 9 new slots, then 5 that overwrite slots 0-4
    p = np.concatenate([np.maximum(np.abs(td), 1.0), np.full(9, 3.0)])
    p[:5] = 3.0
    np.testing.assert_allclose(leaves(buf), p**0.5, rtol=LEAF_RTOL)
    assert chi_square_pvalue(slot_counts(buf, 25), p**0.5) > P_MIN


# -- no weights, a Huber critic ---------------------------------------------------------------


def test_batches_carry_no_weights_but_priorities_are_taken():
    buf = filled(LapStrategy(), 20, 20)
    assert not hasattr(buf._sampler, "sample_weights")
    assert buf.prioritized and buf.fill() == {"all": 20} and buf.threshold is None
    batch = buf.sample(8)
    assert batch.weights is None and len(batch) == 8
    buf.update_priorities(batch.indices, np.full(8, 5.0))
    assert set(np.flatnonzero(leaves(buf) > 1.0)) == set(batch.indices.tolist())


def test_the_critic_loss_is_huber_for_lap_and_mse_for_the_others():
    losses = {kind: strategies.get(kind).critic_loss for kind in strategies.kinds()}
    assert losses.pop("lap") == "huber"
    assert set(losses.values()) == {"mse"}
    config = build_config(None, {"buffer": {"strategy": lap()}})
    assert config.buffer.strategy.critic_loss == "huber"
    assert "critic_loss" not in config.buffer.strategy.model_dump()  # the strategy's, not a setting


# -- priorities -------------------------------------------------------------------------------


def test_update_priorities_refuses_bad_input_and_changes_nothing():
    buf = filled(lap(), 10, 20)
    buf.update_priorities(np.arange(10), np.arange(10.0))
    before = leaves(buf).copy()
    for indices, td, match in [
        (np.arange(3), np.ones(2), "3 indices but 2"),
        (np.array([0, 10]), np.ones(2), "stored slots"),
        (np.array([0.0]), np.ones(1), "integers"),
        (np.array([0, 1]), np.array([1.0, np.nan]), "finite"),
    ]:
        with pytest.raises(ValueError, match=match):
            buf.update_priorities(indices, td)
    np.testing.assert_array_equal(leaves(buf), before)
    assert buf._sampler.max_priority == 9.0


# -- config -----------------------------------------------------------------------------------


@pytest.mark.parametrize("alpha, rule", [(1.5, "less than or equal to 1"), (-0.1, "greater than or equal to 0")])
def test_invalid_alpha_names_the_field(alpha, rule):
    with pytest.raises(ValidationError) as info:
        build_config(None, {"buffer": {"strategy": lap(alpha=alpha)}})
    lines = describe_errors(info.value)
    assert any(line.startswith("buffer.strategy.alpha:") and rule in line for line in lines), lines


def test_defaults_summary_and_form_label():
    c = build_config("pendulum-uniform", strategy_kind="lap")
    assert c.buffer.strategy == LapStrategy() and LapStrategy().alpha == 0.4
    assert c.strategy_summary() == "lap alpha=0.4" and LapStrategy().short_summary() == "lap α=0.4"
    assert LapStrategy.form_fields == {"alpha": "α"}
    assert isinstance(make_buffer(lap(), 10, OBS, ACT)._sampler, LapSampler)


# -- state dicts ------------------------------------------------------------------------------


def step(buf, op) -> tuple:
    """``test_buffer_per.script``'s ops: a sample's Cauchy TD errors go back as priorities, so
    the max priority grows and many errors are clipped at 1."""
    if op[0] == "add":
        buf.add(*op[1:])
    elif op[0] == "end":
        buf.end_episode()
    seen = (len(buf), buf.fill())
    if op[0] != "sample":
        return seen
    b = buf.sample(op[1])
    buf.update_priorities(b.indices, op[2])
    s = buf._sampler
    return seen + (b.indices, b.obs, b.reward, s._tree._nodes.copy(), s.max_priority)


STRATEGY = lap(alpha=0.4)


@pytest.mark.parametrize("capacity", [300, 97])
def test_lap_continues_exactly(capacity, tmp_path, tree_top):
    ops = script(0, 700)
    cuts = set(range(0, len(ops), 61)) | {1, len(ops) - 1}
    states = check_continuation(STRATEGY, capacity, ops, cuts, tmp_path, apply=step,
                                other_history=lambda cut: script(cut + 1, 60), dims=(OBS, ACT))
    assert any(s["storage"]["size"] == capacity for s in states)  # wrapped
    assert any(s["sampler"]["max_priority"] > 1 for s in states)
    assert any((s["sampler"]["leaves"] == 1).any() and (s["sampler"]["leaves"] > 1).any() for s in states)


BAD_STATES = [
    (_set("kind", "per"), "'per' buffer"),
    (_set("sampler.alpha", 0.5), "alpha"),
    (_set("sampler.alpha", 1), "alpha must be a finite float"),
    (_set("sampler.eps", 1e-6), "unexpected keys"),  # a PER state's keys
    (_set("sampler.max_priority", KeyError), "missing keys \\['max_priority'\\]"),
    (_set("sampler.leaves", lambda t: t.float()), "leaves must be a torch.float64"),
    (_set("sampler.leaves", lambda t: t[1:]), "leaves must be"),
    (_set("sampler.leaves", lambda t: t * 0.5), "at least 1"),  # below the clip
    (_set("sampler.leaves", lambda t: t.index_fill(0, torch.tensor([3]), float("nan"))), "finite"),
    (_set("sampler.leaves", lambda t: t * 1e6), "max_priority"),
    (_set("sampler.max_priority", 0.5), "max_priority"),
    (_set("sampler.max_priority", float("inf")), "max_priority"),
]


@pytest.mark.parametrize("tamper, match", BAD_STATES)
def test_unfit_lap_states_raise_and_change_nothing(tamper, match, tmp_path):
    assert_refused_unchanged(STRATEGY, tamper, match, tmp_path)
