"""Stratified replay: episode routing by return against mean + x*std, staging, batch split."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ddpg.strategies.make_buffer import make_buffer


class Episodes:
    """Adds episodes whose transitions carry obs = [episode id, step] so batches can be traced."""

    def __init__(self, buf, ratio):
        self.buf = buf
        self.ratio = ratio
        self.count = 0

    def run(self, rewards, end=True):
        for step, r in enumerate(rewards):
            self.buf.add([self.count, step], [0.0], float(r), [self.count, step + 1], False)
        if end:
            self.buf.end_episode()
        self.count += 1
        return self.count - 1


def stratified(capacity=1_000, x=0.5, ratio=0.7, window=50, seed=0):
    strategy = {"kind": "stratified", "x": x, "ratio": ratio, "window": window}
    buf = make_buffer(strategy, capacity=capacity, obs_dim=2, act_dim=1, seed=seed)
    return buf, Episodes(buf, ratio)


def episode_ids(batch):
    return batch.obs[:, 0].numpy().astype(int)


def classify(buf, ep, rewards, b=4_000):
    """Run one episode; 'good' or 'bad' by where its rows land in a batch (good rows first)."""
    eid = ep.run(rewards)
    fill = buf.fill()
    if fill["bad"] == 0:
        n_good = b
    elif fill["good"] == 0:
        n_good = 0
    else:
        n_good = math.floor(ep.ratio * b + 0.5)
    ids = episode_ids(buf.sample(b))
    in_good, in_bad = (ids[:n_good] == eid).any(), (ids[n_good:] == eid).any()
    assert in_good != in_bad, "an episode must land in exactly one part"
    return "good" if in_good else "bad"


def test_first_two_episodes_are_good_whatever_their_return():
    buf, ep = stratified()
    assert buf.threshold is None
    assert classify(buf, ep, [-50.0, -50.0]) == "good"
    assert buf.threshold == -math.inf
    assert classify(buf, ep, [-1000.0]) == "good"  # history [-100]: still < 2 episodes
    assert buf.threshold == -math.inf


@pytest.mark.parametrize(
    "x, g, expected",
    [
        # history [10, -5]: mean 2.5, std (ddof=0) 7.5
        (0.5, 6.0, "bad"),  # t = 6.25
        (0.5, 6.5, "good"),
        (0.5, 6.25, "bad"),  # G == t goes bad
        (-1.0, -5.0, "bad"),  # t = -5
        (-1.0, -4.5, "good"),
        (0.0, 2.5, "bad"),  # t = mean
        (0.0, 2.75, "good"),
    ],
)
def test_threshold_mean_plus_x_std(x, g, expected):
    buf, ep = stratified(x=x)
    ep.run([4.0, 6.0])
    ep.run([-5.0])
    assert classify(buf, ep, [g / 2, g / 2]) == expected
    assert buf.threshold == 2.5 + x * 7.5


def test_std_is_population_std():
    # history [0, 2]: ddof=0 std 1 (t = 2); ddof=1 would give sqrt(2) (t = 2.414)
    buf, ep = stratified(x=1.0)
    ep.run([0.0])
    ep.run([2.0])
    assert classify(buf, ep, [2.2]) == "good"
    assert buf.threshold == 2.0


def test_threshold_excludes_the_episode_itself_then_appends_it():
    buf, ep = stratified(x=1.0)
    for g in (1.0, 2.0, 3.0):
        ep.run([g])
    # history [1, 2, 3]: t = 2 + sqrt(2/3) = 2.8165
    assert classify(buf, ep, [2.8]) == "bad"
    assert buf.threshold == pytest.approx(2.0 + math.sqrt(2 / 3), abs=1e-12)
    # history [1, 2, 3, 2.8]: mean 2.2, std sqrt(0.62) -> t = 2.9874
    assert classify(buf, ep, [2.95]) == "bad"
    assert buf.threshold == pytest.approx(2.2 + math.sqrt(0.62), abs=1e-12)
    # history [1, 2, 3, 2.8, 2.95]: mean 2.35, std sqrt(0.5860) -> t = 3.1155
    assert classify(buf, ep, [3.1]) == "bad"
    assert buf.threshold == pytest.approx(2.35 + math.sqrt(0.586), abs=1e-12)
    # history [1, 2, 3, 2.8, 2.95, 3.1]: mean 2.475, std 0.7527 -> t = 3.2277
    assert classify(buf, ep, [3.3]) == "good"


def test_window_keeps_only_the_last_returns():
    buf, ep = stratified(x=0.5, window=3)
    for g in (100.0, 0.0, 0.0, 0.0):
        ep.run([g])
    # last 3 returns [0, 0, 0] -> t = 0; with the full history t would be 25 + 0.5*43.3
    assert classify(buf, ep, [0.5]) == "good"
    assert buf.threshold == 0.0
    ep.run([10.0])  # window now [0, 0.5, 10]
    assert classify(buf, ep, [7.0]) == "good"
    hist = np.array([0.0, 0.5, 10.0])
    assert buf.threshold == pytest.approx(hist.mean() + 0.5 * hist.std(), abs=1e-12)


def test_end_episode_without_transitions_is_a_no_op():
    buf, ep = stratified(x=0.0)
    buf.end_episode()
    assert buf.threshold is None and buf.fill() == {"good": 0, "bad": 0}
    ep.run([1.0])
    buf.end_episode()
    buf.end_episode()
    ep.run([3.0])
    buf.end_episode()
    assert buf.threshold == -math.inf  # the empty calls added no history entries
    assert classify(buf, ep, [2.0]) == "bad"  # t = mean(1, 3) = 2
    assert buf.threshold == 2.0


def test_staged_transitions_are_not_sampleable():
    buf, ep = stratified(x=0.0)
    ep.run([1.0] * 5, end=False)
    assert len(buf) == 0 and buf.fill() == {"good": 0, "bad": 0}
    with pytest.raises(ValueError, match="end_episode"):
        buf.sample(4)
    buf.end_episode()
    assert len(buf) == 5
    running = ep.run([1.0] * 7, end=False)
    assert len(buf) == 5 and buf.fill() == {"good": 5, "bad": 0}
    assert running not in set(episode_ids(buf.sample(5_000)).tolist())
    buf.end_episode()
    assert running in set(episode_ids(buf.sample(5_000)).tolist())


def two_part_buffer(ratio, seed=0):
    """Good part: episodes 0 and 1 (6 transitions); bad part: episode 2 (4 transitions)."""
    buf, ep = stratified(ratio=ratio, x=0.0, seed=seed)
    ep.run([1.0] * 3)
    ep.run([1.0] * 3)
    ep.run([0.0] * 4)  # bad: 0 <= t = 3
    assert buf.fill() == {"good": 6, "bad": 4}
    return buf


@pytest.mark.parametrize(
    "ratio, b, n_good",
    [(0.7, 256, 179), (0.5, 256, 128), (0.25, 256, 64), (0.7, 101, 71), (0.5, 255, 128),
     (0.25, 255, 64), (0.25, 3, 1), (0.5, 1, 1), (0.25, 1, 0), (0.0, 256, 0), (1.0, 255, 255)],
)
def test_batch_split(ratio, b, n_good):
    assert n_good == math.floor(ratio * b + 0.5)
    buf = two_part_buffer(ratio)
    batch = buf.sample(b)
    ids = episode_ids(batch)
    assert len(batch) == b and batch.obs.shape == (b, 2)
    assert np.isin(ids[:n_good], [0, 1]).all()  # good rows come first
    assert (ids[n_good:] == 2).all()


def test_draws_within_a_part_are_uniform():
    buf = two_part_buffer(0.5)
    counts = np.bincount(buf.sample(200_000).indices, minlength=10)
    np.testing.assert_allclose(counts[:6] / 100_000, 1 / 6, atol=0.006)
    np.testing.assert_allclose(counts[6:] / 100_000, 1 / 4, atol=0.006)


def test_one_part_empty_takes_everything_from_the_other():
    buf, ep = stratified(capacity=10, ratio=0.7, x=0.0)
    ep.run([1.0] * 5)
    ep.run([1.0] * 5)
    assert buf.fill() == {"good": 10, "bad": 0}
    assert np.isin(episode_ids(buf.sample(101)), [0, 1]).all()
    assert classify(buf, ep, [0.0] * 10) == "bad"  # evicts both good episodes
    assert buf.fill() == {"good": 0, "bad": 10}
    assert (episode_ids(buf.sample(101)) == 2).all()


def test_fifo_eviction_removes_slots_from_their_part():
    buf, ep = stratified(capacity=10, x=0.0)
    ep.run([1.0] * 6)  # good, slots 0-5
    ep.run([1.0] * 6, end=False)  # overwrites slots 0-1 of episode 0
    assert buf.fill() == {"good": 4, "bad": 0}
    buf.end_episode()  # good (history < 2), slots 6-9, 0-1
    assert buf.fill() == {"good": 10, "bad": 0}
    assert classify(buf, ep, [0.0] * 3) == "bad"  # t = 6; overwrites slots 2-4 (episode 0)
    assert buf.fill() == {"good": 7, "bad": 3}
    batch = buf.sample(20_000)
    seen = {tuple(row) for row in batch.obs.numpy().astype(int).tolist()}
    assert seen == {(0, 5)} | {(1, s) for s in range(6)} | {(2, s) for s in range(3)}


def test_episode_longer_than_capacity_counts_every_reward():
    buf, ep = stratified(capacity=10, x=0.5)
    ep.run([20.0])
    ep.run([30.0])  # t = 25 + 0.5 * 5 = 27.5
    long = ep.run([1.2] * 25)  # G = 30 > 27.5 (the 10 survivors alone sum to 12)
    assert buf.threshold == 27.5
    assert buf.fill() == {"good": 10, "bad": 0}
    batch = buf.sample(5_000)
    assert (episode_ids(batch) == long).all()
    assert set(batch.obs[:, 1].numpy().astype(int).tolist()) == set(range(15, 25))
    assert classify(buf, ep, [29.0]) == "bad"  # history [20, 30, 30]: t = 26.67 + 0.5*4.71
