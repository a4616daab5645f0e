"""The layout SumTree and PER's MinTree share: a binary tree kept level by level, cut off below
its top, for fast vectorized updates and descents with numpy.

Level ``depth`` holds the ``capacity`` leaves, level ``k`` the ``ceil(capacity / 2^(depth-k))``
nodes that cover them in order: node ``j``'s children are ``2j`` and ``2j + 1`` one level down
(pads past the real nodes hold the combine's identity). No level is rounded up to a power of
two, so the internal nodes take about ``capacity`` entries a channel however the capacity falls
(a power-of-two heap takes up to twice that).

The tree stops at the ``top`` level: the deepest with at most ``top_nodes`` nodes (the leaves
themselves for a small capacity). Nothing above it is stored; owners read the top level whole
(``top_values``), which a subclass reduces once per change (SumTree: its prefix sums, searched
in one ``np.searchsorted`` call instead of a numpy call per level).

``channels`` independent trees share one layout, in one array (``_nodes``; ``level(c, k)`` are
views into it). Each stored level holds channel 0's nodes, then channel 1's, and so on, each
channel's run twice as long as the level above's: so node ``g`` of a whole level (``_rows``:
every channel's nodes in turn) has its children at ``2g`` and ``2g + 1`` of the next, and one
descent serves queries of every channel at once.

With ``leaves`` (a function of slots and channel) the leaf level is not stored: the tree
computes leaves when it needs them, and its owner calls ``refresh`` for slots whose weight
changed, ``refresh_all`` when every weight did. ``leaf`` (one slot and channel to a Python
float, the same values) lets a refresh of a few slots run without numpy's cost per call, which
is most of a one-slot refresh.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

# The top level's largest size. A cumsum of 1,024 values cost about what 2-3 levels of a
# descent cost here (numpy calls on a batch), and it replaces the 10 levels above it.
TOP_NODES = 1024
# Below this many changed slots a Python walk up the tree beats numpy's per-call cost.
SCALAR_UPDATE_LIMIT = 16

Leaves = Callable[[np.ndarray, "int | np.ndarray"], np.ndarray]
Leaf = Callable[[int, int], float]


def level_sizes(capacity: int) -> list[int]:
    """Nodes per level, the leaves last: each level covers the one below two by two."""
    sizes = [capacity]
    while sizes[-1] > 1:
        sizes.append((sizes[-1] + 1) // 2)
    return sizes[::-1]


class LevelTree:
    """Subclasses set ``combine`` (a numpy ufunc), ``combine_scalar`` (the same on two
    numbers), ``identity`` and ``dtype``."""

    combine: np.ufunc
    combine_scalar: Callable[[float, float], float]
    identity: float
    dtype: type

    def __init__(self, capacity: int, channels: int = 1, leaves: Leaves | None = None,
                 top_nodes: int | None = None, leaf: Leaf | None = None) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        if channels < 1:
            raise ValueError(f"channels must be >= 1, got {channels}")
        self.capacity = capacity
        self.channels = channels
        self._leaves = leaves
        self._leaf = leaf if leaves is not None else None
        sizes = level_sizes(capacity)
        self.depth = len(sizes) - 1  # the leaves' level
        top_nodes = TOP_NODES if top_nodes is None else top_nodes
        self.top = max(k for k, n in enumerate(sizes) if n <= top_nodes)
        self.sizes = sizes
        # Below the top, each level is allocated twice the one above, so every node (a pad too,
        # which rounding may reach) has both children: sizes[top] complete subtrees, whose
        # slots past ``capacity`` are pads (fewer than capacity / sizes[top] of them).
        allocated = {k: sizes[self.top] << (k - self.top) for k in range(self.top, len(sizes))}
        self.allocated = allocated
        last = self.depth if leaves is None else self.depth - 1
        stored = range(self.top, last + 1)
        offsets, total = {}, 0
        for k in stored:
            for c in range(channels):
                offsets[c, k] = total
                total += allocated[k]
        self._nodes = np.full(total, self.identity, dtype=self.dtype)
        self._levels = {key: self._nodes[at : at + allocated[key[1]]] for key, at in offsets.items()}
        # Per stored level below the top, every channel's nodes in turn (what a descent reads).
        self._rows = [self._nodes[offsets[0, k] : offsets[0, k] + channels * allocated[k]] for k in stored][1:]
        # Per channel, the stored levels from the top down (what a walk up the tree reads).
        self._stack = [[self._levels[c, k] for k in stored] for c in range(channels)]
        self._top_dirty = [True] * channels

    # -- reading ---------------------------------------------------------------------------
    def level(self, channel: int, k: int) -> np.ndarray:
        return self._levels[self._channel(channel), k]

    def _channel(self, channel: int) -> int:
        if not 0 <= channel < self.channels:
            raise IndexError(f"channel {channel} outside [0, {self.channels})")
        return channel

    def get(self, slots: np.ndarray, channel: int | np.ndarray = 0) -> np.ndarray:
        """Leaf values at ``slots`` (``channel`` may be an array aligned with ``slots``)."""
        slots = np.asarray(slots, dtype=np.int64)
        if self._leaves is not None:
            return self._leaves(slots, channel)
        if np.ndim(channel) == 0:
            return self.level(int(channel), self.depth)[slots]
        out = np.empty(slots.shape, dtype=self.dtype)
        for c in range(self.channels):
            mine = channel == c
            out[mine] = self.level(c, self.depth)[slots[mine]]
        return out

    def children(self, channel: int, k: int, nodes: np.ndarray) -> np.ndarray:
        """Values at level ``k`` (> top) of ``nodes`` (any shape): stored, or computed from the
        leaves function (the identity past ``capacity``)."""
        if k < self.depth or self._leaves is None:
            return self.level(channel, k).take(nodes)
        inside = nodes < self.capacity
        values = self._leaves(np.minimum(nodes, self.capacity - 1), channel)
        return np.where(inside, values, self.identity)

    def top_values(self, channel: int) -> np.ndarray:
        """The top level's ``sizes[top]`` values of ``channel``, in order."""
        n = self.sizes[self.top]
        if self.top == self.depth and self._leaves is not None:
            values = self._leaves(np.arange(n, dtype=np.int64), channel)
            self.check(values)
            return values
        return self.level(channel, self.top)[:n]

    def check(self, values: np.ndarray) -> None:
        """Raise ValueError for leaf values the tree cannot hold (subclasses narrow it)."""

    def check_scalar(self, value: float) -> None:
        """``check`` for one value."""

    def _leaf_value(self, slot: int, channel: int) -> float:
        if slot >= self.capacity:
            return self.identity
        value = self._leaf(slot, channel)
        self.check_scalar(value)
        return value

    # -- writing ---------------------------------------------------------------------------
    def _pair_up(self, channel: int, k: int, parents: np.ndarray) -> None:
        """Level ``k``'s ``parents`` from their two children one level down."""
        n = parents.size
        below = self.children(channel, k + 1, np.concatenate([2 * parents, 2 * parents + 1]))
        if k + 1 == self.depth and self._leaves is not None:
            self.check(below)
        self.level(channel, k)[parents] = self.combine(below[:n], below[n:])

    def _update_from(self, channel: int, k: int, parents: np.ndarray) -> None:
        """Recompute ``parents`` at level ``k`` and their ancestors up to the top."""
        if parents.size > SCALAR_UPDATE_LIMIT:
            self._pair_up(channel, k, parents)
            levels = self._stack[channel]
            for level in range(k - self.top, 0, -1):  # indices into levels: level k - top is k's
                parents = parents >> 1
                pairs = levels[level].reshape(-1, 2).take(parents, axis=0)
                levels[level - 1][parents] = self.combine(pairs[:, 0], pairs[:, 1])
            self._top_dirty[channel] = True
            return
        self._walk_up(channel, k, parents.tolist())

    def _walk_up(self, channel: int, k: int, parents: list[int]) -> None:
        """``_update_from`` for a few ``parents``: a Python walk up beats numpy's cost per call."""
        levels = self._stack[channel]
        tops = sorted({p >> (k - self.top) for p in parents})
        before = [levels[0][t] for t in tops]
        from_leaf = self._leaf is not None and k + 1 == self.depth
        if not from_leaf:
            self._pair_up(channel, k, np.array(parents, dtype=np.int64))
        combine = self.combine_scalar
        for i in sorted(set(parents)):
            if from_leaf:
                pair = self._leaf_value(2 * i, channel), self._leaf_value(2 * i + 1, channel)
                levels[k - self.top][i] = combine(*pair)
            for level in range(k - self.top, 0, -1):
                i >>= 1
                below = levels[level]
                levels[level - 1][i] = combine(below[2 * i], below[2 * i + 1])
        self._top_changed(channel, tops, before)

    def _top_changed(self, channel: int, nodes: list[int], before: list[float]) -> None:
        """The top level's ``nodes`` of ``channel`` changed from ``before``; subclasses may
        update what they derive from the top level instead of redoing it."""
        self._top_dirty[channel] = True

    def refresh(self, slots: np.ndarray, channel: int = 0) -> None:
        """Recompute the ancestors of ``slots`` from the ``leaves`` function."""
        slots = np.asarray(slots, dtype=np.int64).reshape(-1)
        if slots.size == 0:
            return
        if slots.min() < 0 or slots.max() >= self.capacity:
            raise IndexError(f"slots must lie in [0, {self.capacity})")
        self._channel(channel)
        if self.top == self.depth:  # the leaves are the top level
            self._top_dirty[channel] = True
            return
        self._update_from(channel, self.depth - 1, slots >> 1)

    def refresh_slot(self, slot: int, channel: int = 0) -> None:
        """``refresh`` of one slot, a Python int: the write of one env step, without the
        numpy calls that checking an array of slots costs."""
        if not 0 <= slot < self.capacity:
            raise IndexError(f"slot {slot} outside [0, {self.capacity})")
        self._channel(channel)
        if self.top == self.depth:
            self._top_dirty[channel] = True
            return
        self._walk_up(channel, self.depth - 1, [slot >> 1])

    def refresh_all(self, channel: int = 0) -> None:
        """Recompute every node of ``channel`` from the ``leaves`` function; O(capacity)."""
        values = self._leaves(np.arange(self.capacity, dtype=np.int64), self._channel(channel))
        self.set_all(values, channel)

    def set_all(self, values: np.ndarray, channel: int = 0) -> None:
        """Build ``channel`` from its leaf ``values`` (missing trailing slots take the
        identity); O(capacity). A tree that computes its leaves only keeps their ancestors."""
        values = np.asarray(values, dtype=np.float64)
        if values.ndim != 1 or values.size > self.capacity:
            raise ValueError(f"expected at most {self.capacity} values, got shape {values.shape}")
        self.check(values)
        self._channel(channel)
        self._top_dirty[channel] = True
        if self._leaves is None:
            below = self.level(channel, self.depth)
            below[: values.size] = values
            below[values.size :] = self.identity
        elif self.top == self.depth:  # nothing stored: the leaves are read whole
            return
        else:
            below = np.full(2 * self.level(channel, self.depth - 1).size, self.identity, dtype=self.dtype)
            below[: values.size] = values
        for k in range(self.depth - 1, self.top - 1, -1):
            n = self.sizes[k]
            level = self.level(channel, k)
            self.combine(below[0 : 2 * n : 2], below[1 : 2 * n : 2], out=level[:n])
            below = level
