"""Sum tree: prefix-sum sampling over non-negative leaf weights, vectorized with numpy.

Generic on purpose: softmax replay and prioritized replay both use it. One
``SumTree`` holds ``channels`` independent trees over the same slots in a single heap
array: channel ``c``'s root is node ``channels + c`` and its leaves follow each other at
the bottom. So one vectorized descent can serve queries aimed at different channels, and
each query starts at its own channel's root (no precision lost to another channel's total).

With ``leaves`` (a function of slots and channel) the leaf weights are not stored: the
tree keeps only its internal nodes (half the memory) and computes leaves when it needs
them. Its owner calls ``refresh`` for slots whose weight changed, ``refresh_all`` when
every weight did.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

# Below this many updated slots a plain Python walk up the tree beats numpy's per-call cost.
_SCALAR_UPDATE_LIMIT = 16
_INF = float("inf")


def _check_weights(values: np.ndarray) -> None:
    # min() is NaN if any value is NaN, and NaN >= 0 is False.
    if values.size and not (values.min() >= 0.0 and values.max() < _INF):
        raise ValueError("sum tree weights must be finite and >= 0")


class SumTree:
    def __init__(self, capacity: int, channels: int = 1,
                 leaves: Callable[[np.ndarray, int | np.ndarray], np.ndarray] | None = None) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        if channels < 1 or channels & (channels - 1):
            raise ValueError(f"channels must be a power of two, got {channels}")
        self.capacity = capacity
        self.channels = channels
        self._depth = (capacity - 1).bit_length()  # levels below each channel's root
        self._width = 1 << self._depth  # leaves per channel (>= capacity; the rest stay 0)
        self._leaves = leaves
        # Heap layout: node i's children are 2i and 2i+1; leaves from channels * width on.
        # (A one-slot tree keeps its leaf: it is the root.)
        stored = leaves is None or self._depth == 0
        self._nodes = np.zeros((2 if stored else 1) * channels * self._width)

    def _leaf(self, slots, channel) -> np.ndarray:
        return (self.channels + np.asarray(channel, dtype=np.int64)) * self._width + slots

    def _channel(self, channel: int) -> int:
        if not 0 <= channel < self.channels:
            raise IndexError(f"channel {channel} outside [0, {self.channels})")
        return channel

    def total(self, channel: int = 0) -> float:
        return float(self._nodes[self.channels + self._channel(channel)])

    def get(self, slots: np.ndarray, channel: int | np.ndarray = 0) -> np.ndarray:
        """Leaf values at ``slots`` (``channel`` may be an array aligned with ``slots``)."""
        slots = np.asarray(slots, dtype=np.int64)
        if self._leaves is not None:
            return self._leaves(slots, channel)
        return self._nodes[self._leaf(slots, channel)]

    def _implicit_leaves(self, leaf_nodes: np.ndarray, channel) -> np.ndarray:
        """Weights of leaf node indices (0 past ``capacity``), from the ``leaves`` function."""
        slots = leaf_nodes - (self.channels + np.asarray(channel, dtype=np.int64)) * self._width
        inside = slots < self.capacity
        values = self._leaves(np.minimum(slots, self.capacity - 1), channel)
        return np.where(inside, values, 0.0)

    def refresh(self, slots: np.ndarray, channel: int = 0) -> None:
        """Recompute the ancestors of ``slots`` from the ``leaves`` function."""
        slots = np.asarray(slots, dtype=np.int64).reshape(-1)
        if slots.size == 0:
            return
        if slots.min() < 0 or slots.max() >= self.capacity:
            raise IndexError(f"slots must lie in [0, {self.capacity})")
        if self._depth == 0:  # the only slot's leaf is the root
            self.refresh_all(channel)
            return
        first_leaf = (self.channels + self._channel(channel)) * self._width
        if slots.size <= _SCALAR_UPDATE_LIMIT:  # a Python walk up beats numpy's per-call cost
            parents = np.array(sorted({(first_leaf + s) >> 1 for s in slots.tolist()}), dtype=np.int64)
        else:
            parents = np.unique((first_leaf + slots) >> 1)
        pair = self._implicit_leaves(np.concatenate([2 * parents, 2 * parents + 1]), channel)
        _check_weights(pair)
        nodes = self._nodes
        nodes[parents] = pair[: parents.size] + pair[parents.size:]
        if parents.size <= _SCALAR_UPDATE_LIMIT:
            root_level = self.channels
            for i in (parents >> 1).tolist():
                while i >= root_level:
                    nodes[i] = nodes[2 * i] + nodes[2 * i + 1]
                    i >>= 1
            return
        for _ in range(self._depth - 1):
            parents = np.unique(parents >> 1)
            nodes[parents] = nodes[2 * parents] + nodes[2 * parents + 1]

    def refresh_all(self, channel: int = 0) -> None:
        """Recompute every node of ``channel`` from the ``leaves`` function; O(capacity)."""
        values = self._leaves(np.arange(self.capacity, dtype=np.int64), self._channel(channel))
        self.set_all(values, channel)

    def set(self, slots: np.ndarray, values: np.ndarray, channel: int = 0) -> None:
        """Set leaves and refresh their ancestors. A repeated slot keeps its last value."""
        if self._leaves is not None:
            raise TypeError("this tree computes its leaves: refresh() the changed slots instead")
        slots = np.asarray(slots, dtype=np.int64).reshape(-1)
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if values.shape != slots.shape:
            values = np.broadcast_to(values, slots.shape)
        if slots.size == 0:
            return
        nodes = self._nodes
        if slots.size <= _SCALAR_UPDATE_LIMIT:
            root_level = self.channels
            first_leaf = (root_level + self._channel(channel)) * self._width
            for slot, value in zip(slots.tolist(), values.tolist()):
                if not 0 <= slot < self.capacity:
                    raise IndexError(f"slot {slot} outside [0, {self.capacity})")
                if not 0.0 <= value < _INF:
                    raise ValueError(f"sum tree weights must be finite and >= 0, got {value}")
                leaf = first_leaf + slot
                nodes[leaf] = value
                i = leaf >> 1
                while i >= root_level:
                    nodes[i] = nodes[2 * i] + nodes[2 * i + 1]
                    i >>= 1
            return
        _check_weights(values)
        if slots.min() < 0 or slots.max() >= self.capacity:
            raise IndexError(f"slots must lie in [0, {self.capacity})")
        leaves = self._leaf(slots, self._channel(channel))
        # Last occurrence wins: unique over the reversed order keeps the first (= last) one.
        leaves, first = np.unique(leaves[::-1], return_index=True)
        nodes[leaves] = values[::-1][first]
        parents = leaves
        for _ in range(self._depth):
            parents = np.unique(parents >> 1)
            nodes[parents] = nodes[2 * parents] + nodes[2 * parents + 1]

    def set_all(self, values: np.ndarray, channel: int = 0) -> None:
        """Replace every leaf of ``channel`` (missing trailing slots become 0); O(capacity)."""
        values = np.asarray(values, dtype=np.float64)
        if values.ndim != 1 or values.size > self.capacity:
            raise ValueError(f"expected at most {self.capacity} values, got shape {values.shape}")
        _check_weights(values)
        root = self.channels + self._channel(channel)
        nodes = self._nodes
        if self._depth == 0:  # one slot: the root is the leaf
            nodes[root] = values[0] if values.size else 0.0
            return
        if self._leaves is None:
            first_leaf = root << self._depth
            nodes[first_leaf : first_leaf + values.size] = values
            nodes[first_leaf + values.size : first_leaf + self._width] = 0.0
            bottom = self._depth - 1
        else:  # the lowest internal level sums pairs of leaves straight from ``values``
            lo, n = root << (self._depth - 1), 1 << (self._depth - 1)
            padded = np.zeros(2 * n)
            padded[: values.size] = values
            np.add(padded[0::2], padded[1::2], out=nodes[lo : lo + n])
            bottom = self._depth - 2
        for level in range(bottom, -1, -1):
            lo, n = root << level, 1 << level
            children = nodes[2 * lo : 2 * lo + 2 * n]
            np.add(children[0::2], children[1::2], out=nodes[lo : lo + n])

    def find(self, prefix: np.ndarray, channel: int | np.ndarray = 0) -> np.ndarray:
        """For each prefix ``u`` in ``[0, total)``, the slot ``i`` with
        ``sum(leaves[:i]) <= u < sum(leaves[:i+1])``: slot ``i`` comes out with probability
        ``leaf_i / total`` when ``u`` is uniform. ``channel`` may be an array aligned with
        ``prefix``. Float rounding (or ``u >= total``) can land on a zero-valued slot;
        callers that must never return one check ``get(slots, channel) > 0``.
        """
        u = np.array(prefix, dtype=np.float64, copy=True).reshape(-1)
        node = np.empty(u.size, dtype=np.int64)
        node[:] = self.channels + np.asarray(channel, dtype=np.int64)
        left_sum = np.empty(u.size)
        go_right = np.empty(u.size, dtype=bool)
        nodes = self._nodes
        for level in range(self._depth):
            np.left_shift(node, 1, out=node)
            if self._leaves is not None and level == self._depth - 1:  # children are leaves
                left_sum[:] = self._implicit_leaves(node, channel)
            else:
                nodes.take(node, out=left_sum)
            np.greater_equal(u, left_sum, out=go_right)
            np.multiply(left_sum, go_right, out=left_sum)
            np.subtract(u, left_sum, out=u)
            np.add(node, go_right, out=node)
        slots = node & (self._width - 1)
        return np.minimum(slots, self.capacity - 1, out=slots)
