"""Where a sum-tree draw's time goes, against uniform's, and the floor numpy sets on it:
``python -m bench.descent_floor [--capacity N]``.

Not a test. A ``SumTree`` over ``capacity`` leaves computed from a float32 column, as softmax's
and per's are, and ``QUERIES`` fresh prefixes a call (about what softmax proposes for a batch of
256): the whole ``find``, then its parts alone (the top level's ``searchsorted``, one level's
five numpy calls, the computed leaves at the bottom), and the whole ``find`` again with the
compiled loops of ``ddpg/buffers/compiled.py`` where numba is installed. Uniform's part of a sample, which every
strategy pays as well: 256 indices and the rows gathered from a storage of that capacity
(BipedalWalker's 24 + 4 floats). Wall time: of ``ROUNDS`` interleaved rounds of ``--reps``
calls in all, the least median; the queries' paths out of cache as in training.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from ddpg.buffers import compiled
from ddpg.buffers.storage import RingStorage
from ddpg.buffers.sumtree import SumTree

QUERIES = 290
BATCH = 256
ROUNDS = 5


def _median_us(call, reps: int) -> float:
    times = []
    for _ in range(reps):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e6


def profile(capacity: int, reps: int) -> dict[str, float]:
    rng = np.random.default_rng(0)
    weights = rng.exponential(size=capacity).astype(np.float32)
    tree = SumTree(capacity, leaves=lambda slots: weights[slots].astype(np.float64))
    tree.refresh_all()
    total = tree.total()
    levels = len(tree._rows)  # stored levels below the top: one step of the descent each

    def fresh() -> np.ndarray:
        return rng.random(QUERIES) * total

    u, node = fresh(), rng.integers(0, tree.allocated[tree.depth - 1] // 2, QUERIES)
    row, left, go_right = tree._rows[-1], np.empty(QUERIES), np.empty(QUERIES, dtype=bool)
    child, rest = np.empty_like(node), np.empty_like(u)

    def one_level() -> None:  # the five calls of SumTree._descend's loop, on its deepest row
        np.left_shift(node, 1, out=child)
        row.take(child, out=left)
        np.greater_equal(u, left, out=go_right)
        np.subtract(u, left, out=rest, where=go_right)
        np.add(child, go_right, out=child)

    prefix = tree._prefix_sums()[1:]
    leaf_nodes = rng.integers(0, capacity, QUERIES)
    storage = RingStorage(capacity, 24, 4)
    for column in (storage.obs, storage.action, storage.next_obs):
        column[:] = 1.0  # touch every page, as a full buffer has
    storage.size = capacity
    def find(use_kernels: bool) -> None:
        compiled.set_enabled(use_kernels)
        tree.find(fresh())

    calls = {
        "find": lambda: find(False),
        "compiled": lambda: find(True),
        "top": lambda: np.searchsorted(prefix, fresh(), side="right"),
        "level": one_level,
        "leaves": lambda: tree.children(tree.depth, leaf_nodes),
        "uniform": lambda: storage.gather(rng.integers(0, capacity, BATCH)),
    }
    # Interleaved rounds, the least median of each: a round the machine slowed down weighs on
    # every part alike, and the least is the one it disturbed least.
    medians = {name: [] for name in calls}
    for _ in range(ROUNDS):
        for name, call in calls.items():
            medians[name].append(_median_us(call, max(1, reps // ROUNDS)))
    return {"levels": levels, **{name: min(values) for name, values in medians.items()}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--capacity", type=int, default=1_000_000)
    parser.add_argument("--reps", type=int, default=2_000)
    args = parser.parse_args(argv)
    p = profile(args.capacity, args.reps)
    floor = p["top"] + p["levels"] * p["level"] + p["leaves"]
    print(f"capacity {args.capacity:,}: find({QUERIES}) {p['find']:.1f} us = top search {p['top']:.1f} + "
          f"{p['levels']} levels x {p['level']:.1f} us (five numpy calls each) + leaves {p['leaves']:.1f} "
          f"-> {floor:.1f} us of numpy calls; uniform's sample({BATCH}) {p['uniform']:.1f} us: a sum-tree "
          f"sample costs at least {(p['uniform'] + floor) / p['uniform']:.2f}x uniform's")
    if compiled._build() is not None:
        print(f"capacity {args.capacity:,}: find({QUERIES}) with the compiled loops (ddpg/buffers/compiled.py) "
              f"{p['compiled']:.1f} us, {p['compiled'] / p['find']:.2f}x the numpy find")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
