"""ReplayBuffer.state_dict / load_state_dict: exact continuation after a checkpoint, through a
real torch.save / torch.load(weights_only=True) file, and refusal of states that do not fit."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from ddpg.strategies.make_buffer import make_buffer

OBS, ACT = 5, 2
UNIFORM = {"kind": "uniform"}
STRATIFIED = {"kind": "stratified", "x": -0.5, "ratio": 0.7, "window": 5}


def roundtrip(state: dict, path) -> dict:
    torch.save(state, path)
    return torch.load(path, weights_only=True)


def script(seed: int, steps: int, max_len: int = 60) -> list[tuple]:
    """BipedalWalker-like: small shaped rewards, -100 and episode end on a fall (~2% of
    steps), otherwise episodes end at max_len; a batch of 32 every 5th step."""
    rng = np.random.default_rng(seed)
    ops, t = [], 0
    for i in range(steps):
        fall = rng.random() < 0.02
        reward = -100.0 if fall else float(rng.normal(0.05, 0.3))
        obs = rng.standard_normal(OBS).astype(np.float32)
        ops.append(("add", obs, rng.uniform(-1, 1, ACT), reward, obs + 1, fall))
        t += 1
        if fall or t == max_len:
            ops.append(("end",))
            t = 0
        if i % 5 == 4:
            ops.append(("sample", 32))
    return ops


def step(buf, op) -> tuple:
    """Apply one op; what it shows: sizes, threshold, and for a sample the batch (and the
    softmax tree's nodes, which the restored buffer rebuilds rather than loads)."""
    if op[0] == "add":
        buf.add(*op[1:])
    elif op[0] == "end":
        buf.end_episode()
    seen = (len(buf), buf.fill(), buf.threshold)
    if op[0] != "sample" or len(buf) == 0:
        return seen
    b = buf.sample(op[1])
    tree = getattr(buf._sampler, "_tree", None)
    nodes = None if tree is None else tree._nodes.copy()
    return seen + (b.indices, b.obs, b.action, b.reward, b.next_obs, b.terminated, nodes)


def assert_same(a: tuple, b: tuple, where: str) -> None:
    assert len(a) == len(b), where
    for x, y in zip(a, b):
        if isinstance(x, (np.ndarray, torch.Tensor)):
            assert np.array_equal(np.asarray(x), np.asarray(y)), where
        else:
            assert x == y, where


def assert_same_state(a, b, where: str) -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for key in a:
            assert_same_state(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b), where
    else:
        assert type(a) is type(b) and a == b, where


def check_continuation(strategy, capacity, ops, cuts, tmp_path, *, apply=None, other_history=None,
                       dims=(OBS, ACT)) -> list[dict]:
    """Run ``ops`` on one buffer, checkpointing before each op index in ``cuts``; another
    buffer (other seed, ``other_history(cut)`` first) loaded from each checkpoint must hold that
    state, and show exactly what the original showed for the rest of ``ops``, ending in the same
    state. ``apply(buf, op)`` performs an op and returns what it shows (``step`` by default).
    Returns the checkpoints, for checks of what they cover."""
    apply = apply or step
    other_history = other_history or (lambda cut: script(cut, 50))
    original = make_buffer(strategy, capacity, *dims, seed=7)
    seen, states = [], {}
    for i, op in enumerate(ops):
        if i in cuts:
            states[i] = roundtrip(original.state_dict(), tmp_path / f"cut{i}.pt")
        seen.append(apply(original, op))
    for cut, state in states.items():
        restored = make_buffer(strategy, capacity, *dims, seed=123)
        for op in other_history(cut):
            apply(restored, op)
        restored.load_state_dict(state)
        reference = torch.load(tmp_path / f"cut{cut}.pt", weights_only=True)
        assert_same_state(restored.state_dict(), reference, f"cut {cut}: loaded")
        for i in range(cut, len(ops)):
            assert_same(apply(restored, ops[i]), seen[i], f"cut {cut}, op {i} {ops[i][0]}")
        assert_same_state(restored.state_dict(), original.state_dict(), f"cut {cut}: end")
    return list(states.values())


def test_uniform_continues_exactly(tmp_path):
    ops = script(0, 700)
    check_continuation(UNIFORM, 300, ops, {0, 1, 200, 500, len(ops) - 40}, tmp_path)


@pytest.mark.parametrize("beta", [0.05, 1.0])
def test_softmax_continues_exactly(beta, tmp_path):
    ops = script(1, 900)
    states = check_continuation({"kind": "softmax", "beta": beta}, 300, ops,
                                set(range(0, len(ops), 47)), tmp_path)
    samplers = [s["sampler"] for s in states]
    wrapped = [s for s in states if s["storage"]["size"] == 300]
    assert any(s["stale"] for s in samplers)
    assert any(not s["stale"] and len(s["dirty"]) for s in samplers)  # pending tree updates
    assert len({s["accept_rate"] for s in samplers}) > 2
    assert any(s["sampler"]["writes_since_resum"] < 100 for s in wrapped)  # re-summed lately
    assert len({(s["center"], s["reach"]) for s in samplers if not s["stale"]}) > 1


def test_softmax_state_of_the_two_anchor_sampler_loads_and_rebuilds(tmp_path):
    """A checkpoint written before the sampler had one centred tree holds two anchors instead
    of a centre and a reach: it loads, keeps its counts and rewards, and rebuilds the tree, so
    sampling goes on from the same distribution."""
    from test_buffer_sampling import P_MIN, chi_square_pvalue, softmax_weights

    buf = make_buffer({"kind": "softmax", "beta": 0.5}, 100, OBS, ACT, seed=0)
    for op in script(4, 80, max_len=15):
        step(buf, op)
    state = buf.state_dict()
    sampler = {k: v for k, v in state["sampler"].items() if k not in ("center", "reach")}
    rewards = state["storage"]["reward"][: len(buf)].double().numpy()
    sampler.update(anchor_high=float(rewards.max()) + 16.0, anchor_low=float(rewards.min()) - 16.0)
    restored = make_buffer({"kind": "softmax", "beta": 0.5}, 100, OBS, ACT, seed=1)
    restored.load_state_dict(roundtrip({**state, "sampler": sampler}, tmp_path / "old.pt"))
    assert len(restored) == len(buf) and restored.state_dict()["sampler"]["stale"]
    assert restored._sampler.mean_reward() == buf._sampler.mean_reward()
    counts = np.zeros(100, dtype=np.int64)
    for _ in range(50):
        counts += np.bincount(restored.sample(2_000).indices, minlength=100)
    assert counts[len(buf):].sum() == 0
    assert chi_square_pvalue(counts[: len(buf)], softmax_weights(rewards, 0.5)) > P_MIN


@pytest.mark.parametrize("capacity, max_len", [(300, 60), (50, 80)])  # 80 > 50: self-wrapping
def test_stratified_continues_exactly(capacity, max_len, tmp_path):
    ops = script(2, 800, max_len)
    states = check_continuation(STRATIFIED, capacity, ops, set(range(0, len(ops), 37)), tmp_path)
    wrapped = [s for s in states if s["storage"]["size"] == capacity]
    staged = [s for s in wrapped if s["sampler"]["episode_length"] > 0]
    assert staged and any(len(s["sampler"]["good"]) and len(s["sampler"]["bad"]) for s in staged)
    assert any(s["sampler"]["threshold"] not in (None, -np.inf) for s in staged)
    if max_len > capacity:
        assert any(s["sampler"]["episode_length"] > capacity for s in staged)


@pytest.mark.parametrize("strategy", [UNIFORM, {"kind": "softmax", "beta": 1.0}, STRATIFIED])
def test_state_holds_only_the_filled_slots(strategy, tmp_path):
    empty = make_buffer(strategy, 10**6, 24, 4, seed=0)  # BipedalWalker sizes
    torch.save(empty.state_dict(), tmp_path / "empty.pt")
    assert (tmp_path / "empty.pt").stat().st_size < 10_000
    buf = make_buffer(strategy, 10**6, OBS, ACT, seed=0)
    for op in script(3, 100):
        step(buf, op)
    state = roundtrip(buf.state_dict(), tmp_path / "some.pt")
    assert state["storage"]["obs"].shape == (100, OBS)
    assert (tmp_path / "some.pt").stat().st_size < 30_000
    json.loads(state["rng"])


# -- refusals -------------------------------------------------------------------------------

SOFTMAX = {"kind": "softmax", "beta": 0.5}


def _set(path: str, value):
    def tamper(state):
        *parents, key = path.split(".")
        for p in parents:
            state = state[p]
        if value is KeyError:
            del state[key]
        else:
            state[key] = value(state[key]) if callable(value) else value
    return tamper


BAD_STATES = [
    (UNIFORM, _set("kind", "softmax"), "'softmax' buffer"),
    (UNIFORM, _set("capacity", 64), "capacity=64"),
    (UNIFORM, _set("obs_dim", OBS + 1), "obs_dim"),
    (UNIFORM, _set("act_dim", True), "act_dim"),
    (UNIFORM, _set("format", 2), "format"),
    (UNIFORM, _set("rng", KeyError), "missing keys \\['rng'\\]"),
    (UNIFORM, _set("extra", 1), "unexpected keys"),
    (UNIFORM, _set("rng", "{not json"), "rng"),
    (UNIFORM, _set("rng", json.dumps({"bit_generator": "MT19937"})), "rng"),
    (UNIFORM, _set("storage", [1, 2]), "expected a dict"),
    (UNIFORM, _set("storage.cursor", KeyError), "missing keys \\['cursor'\\]"),
    (UNIFORM, _set("storage.obs", lambda t: t.double()), "obs must be a torch.float32"),
    (UNIFORM, _set("storage.obs", lambda t: t[:, :-1]), "obs must be .* shape"),
    (UNIFORM, _set("storage.obs", lambda t: t.numpy()), "obs must be"),
    (UNIFORM, _set("storage.reward", lambda t: t[:-1]), "reward must be"),
    (UNIFORM, _set("storage.size", 101), "size must be an int in \\[0, 100\\]"),
    (UNIFORM, _set("storage.size", -1), "size must be"),
    (UNIFORM, _set("storage.size", 40.0), "size must be"),
    (UNIFORM, _set("storage.cursor", lambda c: c - 1), "cursor"),
    (UNIFORM, _set("storage.reward", lambda t: t.fill_(float("nan"))), "finite"),
    (UNIFORM, _set("sampler.count", lambda n: n + 1), "count"),
    (SOFTMAX, _set("sampler.beta", 0.25), "beta"),
    (SOFTMAX, _set("sampler.rewards", torch.zeros(3, dtype=torch.float64)), "rewards"),  # the old layout
    (SOFTMAX, _set("storage.reward", lambda t: t.fill_(1e6)), "reach must be finite and cover"),
    (SOFTMAX, _set("sampler.dirty", torch.tensor([0, 400])), "dirty"),
    (SOFTMAX, _set("sampler.reach", -1e9), "reach"),
    (SOFTMAX, _set("sampler.center", float("nan")), "center"),
    (SOFTMAX, _set("sampler.anchor_high", 1.0), "unexpected keys"),
    (SOFTMAX, _set("sampler.accept_rate", 0.1), "accept_rate"),
    (SOFTMAX, _set("sampler.stale", 1), "stale must be a bool"),
    (STRATIFIED, _set("sampler.ratio", 0.5), "ratio"),
    (STRATIFIED, _set("sampler.part", lambda t: t.fill_(7)), "part labels"),
    (STRATIFIED, _set("sampler.good", lambda t: torch.cat([t, t[:1]])), "good pool"),
    (STRATIFIED, _set("sampler.good", lambda t: t[1:]), "good pool"),
    (STRATIFIED, _set("sampler.bad", torch.tensor([0])), "bad pool"),
    (STRATIFIED, _set("sampler.episode_length", lambda n: n + 1), "staged slots"),
    (STRATIFIED, _set("sampler.last_slot", 100), "last_slot"),
    (STRATIFIED, _set("sampler.returns", torch.zeros(9, dtype=torch.float64)), "returns"),
    (STRATIFIED, _set("sampler.threshold", "high"), "threshold"),
]


@pytest.mark.parametrize("strategy, tamper, match", BAD_STATES)
def test_unfit_states_raise_and_change_nothing(strategy, tamper, match, tmp_path):
    assert_refused_unchanged(strategy, tamper, match, tmp_path)


def assert_refused_unchanged(strategy, tamper, match, tmp_path):
    """A tampered state raises ValueError and leaves the buffer as it was."""
    def filled(seed):
        buf = make_buffer(strategy, 100, OBS, ACT, seed=seed)
        for op in script(4, 43, max_len=15):  # 43 transitions, the last 3 after a sample
            step(buf, op)
        return buf

    state = roundtrip(filled(0).state_dict(), tmp_path / "state.pt")
    tamper(state)
    buf, twin = filled(1), filled(1)
    with pytest.raises(ValueError, match=match):
        buf.load_state_dict(state)
    for op in script(5, 60):  # the failed load left buf as it was
        assert_same(step(buf, op), step(twin, op), op[0])
