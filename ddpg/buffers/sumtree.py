"""Sum tree: prefix-sum sampling over non-negative leaf weights, vectorized with numpy.

Generic on purpose: softmax replay and prioritized replay both use it (``LevelTree`` has the
layout).

Why it is exact. ``find(u)`` must return slot ``i`` with ``S_i <= u < S_i + w_i``, ``S_i`` the
sum of the weights before ``i``: then a uniform ``u`` in ``[0, total)`` draws ``i`` with
probability ``w_i / total``. The top level's inclusive prefix sums ``P`` (one ``np.cumsum``,
redone once after any change) are searched in one call: node ``j`` with ``P[j-1] <= u < P[j]``,
and ``u - P[j-1]`` is where ``u`` falls inside node ``j``'s weight. From there each level down
goes right exactly when the remainder is at least the left child's weight, and subtracts it.
So every slot owns one interval of ``[0, total)`` as long as its weight, and a slot of weight 0
owns none. The only departure is float64 rounding of those sums: ``total`` is ``P``'s last
value, and ``P`` (a cumsum, or shifted by single changes between cumsums, see _top_changed)
stays within about 1,024 ulps of twice the total, so a slot whose weight is below about
``2^-42`` of the total (one draw in 10^12) gets an interval that rounding may shrink, grow or
close. Rounding (or ``u >= total``) can land on a zero-weight slot; callers that must never
return one check ``get(slots) > 0``.

Cost: a descent is one search of at most ``TOP_NODES`` prefix sums and then ~5 numpy calls per
level below the top (10 levels for 10^6 slots, 14 for 10^7), where a binary heap walked from
its root takes 6 calls for each of its 20 or 24 levels (``python -m bench.descent_floor``
times the parts).
"""

from __future__ import annotations

import operator

import numpy as np

from ddpg.buffers.compiled import kernels
from ddpg.buffers.level_tree import SCALAR_UPDATE_LIMIT, Leaf, Leaves, LevelTree

_INF = float("inf")
_RESUM_EVERY = 1024


def _check_weights(values: np.ndarray) -> None:
    # min() is NaN if any value is NaN, and NaN >= 0 is False.
    if values.size and not (values.min() >= 0.0 and values.max() < _INF):
        raise ValueError("sum tree weights must be finite and >= 0")


class SumTree(LevelTree):
    combine = np.add
    climb = "climb_sum"
    combine_scalar = operator.add
    identity = 0.0
    dtype = np.float64

    def __init__(self, capacity: int, leaves: Leaves | None = None, top_nodes: int | None = None,
                 leaf: Leaf | None = None) -> None:
        super().__init__(capacity, leaves, top_nodes, leaf)
        self._prefix = np.zeros(self.sizes[self.top] + 1)  # 0, then the top level's inclusive prefix sums
        self._shifts = 0
        self._peak = 0.0

    def check(self, values: np.ndarray) -> None:
        _check_weights(values)

    def check_scalar(self, value: float) -> None:
        if not 0.0 <= value < _INF:  # NaN fails both
            raise ValueError("sum tree weights must be finite and >= 0")

    def _top_changed(self, nodes: list[int], before: list[float]) -> None:
        # A few changed nodes shift the prefix sums after them instead of a new cumsum. Each
        # shift rounds at the scale of the largest total since the last cumsum, so a cumsum is
        # redone after _RESUM_EVERY shifts, or once the total has fallen to half that largest
        # one: the sums then stay within _RESUM_EVERY ulps of (twice) the current total.
        if self._top_dirty or self._shifts >= _RESUM_EVERY:
            self._top_dirty = True
            return
        top, prefix = self.level(self.top), self._prefix
        for node, old in zip(nodes, before):
            change = top[node] - old
            if change:
                prefix[node + 1 :] += change
        self._shifts += 1
        self._peak = max(self._peak, prefix[-1])
        if not prefix[-1] >= 0.5 * self._peak:
            self._top_dirty = True

    def _prefix_sums(self) -> np.ndarray:
        prefix = self._prefix
        if self._top_dirty:
            np.cumsum(self.top_values(), out=prefix[1:])
            self._top_dirty = False
            self._shifts = 0
            self._peak = prefix[-1]
        return prefix

    def total(self) -> float:
        return float(self._prefix_sums()[-1])

    def set(self, slots: np.ndarray, values: np.ndarray) -> None:
        """Set leaves and refresh their ancestors. A repeated slot keeps its last value."""
        if self._leaves is not None:
            raise TypeError("this tree computes its leaves: refresh() the changed slots instead")
        slots = np.asarray(slots, dtype=np.int64).reshape(-1)
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if values.shape != slots.shape:
            values = np.broadcast_to(values, slots.shape)
        if slots.size == 0:
            return
        _check_weights(values)
        if slots.min() < 0 or slots.max() >= self.capacity:
            raise IndexError(f"slots must lie in [0, {self.capacity})")
        leaves = self.level(self.depth)
        if slots.size <= SCALAR_UPDATE_LIMIT:
            for slot, value in zip(slots.tolist(), values.tolist()):
                leaves[slot] = value
        else:  # last occurrence wins: unique over the reversed order keeps the first (= last) one
            slots, first = np.unique(slots[::-1], return_index=True)
            leaves[slots] = values[::-1][first]
        if self.top == self.depth:
            self._top_dirty = True
        else:
            self._update_from(self.depth - 1, slots >> 1)

    def find(self, prefix: np.ndarray) -> np.ndarray:
        """For each prefix ``u`` in ``[0, total)``, the slot ``i`` with
        ``sum(leaves[:i]) <= u < sum(leaves[:i+1])`` (see the module's docstring for why that
        is exact)."""
        u = np.array(prefix, dtype=np.float64, copy=True).reshape(-1)
        return self._descend(u, self._top_node(u))

    def _top_node(self, u: np.ndarray) -> np.ndarray:
        """Each ``u``'s node in the top level; ``u`` becomes its remainder inside that node."""
        prefix = self._prefix_sums()
        node = np.searchsorted(prefix[1:], u, side="right")
        np.minimum(node, prefix.size - 2, out=node)  # u >= total: the last node
        np.subtract(u, prefix.take(node), out=u)
        return node

    def _descend(self, u: np.ndarray, node: np.ndarray) -> np.ndarray:
        compiled = kernels()
        if compiled is not None and self._rows:  # the same steps, without numpy's cost per call
            compiled["descend_rows"](self._nodes, self._starts[1:], u, node)
        else:
            self._descend_rows(u, node)
        if self.top + len(self._rows) < self.depth:  # the leaves, computed
            np.left_shift(node, 1, out=node)
            np.add(node, u >= self.children(self.depth, node), out=node)
        return np.minimum(node, self.capacity - 1, out=node)

    def _descend_rows(self, u: np.ndarray, node: np.ndarray) -> None:
        left = np.empty(u.size)
        go_right = np.empty(u.size, dtype=bool)
        for row in self._rows:  # the stored levels below the top
            np.left_shift(node, 1, out=node)
            row.take(node, out=left)
            np.greater_equal(u, left, out=go_right)
            np.subtract(u, left, out=u, where=go_right)
            np.add(node, go_right, out=node)
