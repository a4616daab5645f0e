"""The layout SumTree and PER's MinTree share: a binary tree kept level by level, cut off below
its top, for fast vectorized updates and descents with numpy.

Level ``depth`` holds the ``capacity`` leaves, level ``k`` the ``ceil(capacity / 2^(depth-k))``
nodes that cover them in order: node ``j``'s children are ``2j`` and ``2j + 1`` one level down
(pads past the real nodes hold the combine's identity). No level is rounded up to a power of
two, so the internal nodes take about ``capacity`` entries however the capacity falls
(a power-of-two heap takes up to twice that).

The tree stops at the ``top`` level: the deepest with at most ``top_nodes`` nodes (the leaves
themselves for a small capacity). Nothing above it is stored; owners read the top level whole
(``top_values``), which a subclass reduces once per change (SumTree: its prefix sums, searched
in one ``np.searchsorted`` call instead of a numpy call per level).

The stored levels lie in one array (``_nodes``; ``level(k)`` are views into it), each below the
top allocated twice the length of the one above, so every node, a pad too, has both children.

With ``leaves`` (a function of slots) the leaf level is not stored: the tree computes leaves
when it needs them, and its owner calls ``refresh`` for slots whose weight changed (a list of
a few Python ints, such as the one slot an env step writes, takes the scalar path), and
``refresh_all`` when every weight did. ``leaf`` (one slot to a Python
float, the same values) lets a refresh of a few slots run without numpy's cost per call, which
is most of a one-slot refresh.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ddpg.buffers.compiled import kernels

# The top level's largest size. A cumsum of 1,024 values cost about what 2-3 levels of a
# descent cost here (numpy calls on a batch), and it replaces the 10 levels above it.
TOP_NODES = 1024
# Below this many changed slots a Python walk up the tree beats numpy's per-call cost.
SCALAR_UPDATE_LIMIT = 16

Leaves = Callable[[np.ndarray], np.ndarray]
Leaf = Callable[[int], float]


def level_sizes(capacity: int) -> list[int]:
    """Nodes per level, the leaves last: each level covers the one below two by two."""
    sizes = [capacity]
    while sizes[-1] > 1:
        sizes.append((sizes[-1] + 1) // 2)
    return sizes[::-1]


class LevelTree:
    """Subclasses set ``combine`` (a numpy ufunc), ``combine_scalar`` (the same on two
    numbers), ``identity``, ``dtype`` and ``climb``, the name of ``ddpg.buffers.compiled``'s
    kernel that combines the same way."""

    climb: str
    combine: np.ufunc
    combine_scalar: Callable[[float, float], float]
    identity: float
    dtype: type

    def __init__(self, capacity: int, leaves: Leaves | None = None, top_nodes: int | None = None,
                 leaf: Leaf | None = None) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = capacity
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
        self.allocated = {k: sizes[self.top] << (k - self.top) for k in range(self.top, len(sizes))}
        last = self.depth if leaves is None else self.depth - 1
        stored = range(self.top, last + 1)
        self._nodes = np.full(sum(self.allocated[k] for k in stored), self.identity, dtype=self.dtype)
        self._levels, at = {}, 0
        for k in stored:
            self._levels[k] = self._nodes[at : at + self.allocated[k]]
            at += self.allocated[k]
        self._stack = [self._levels[k] for k in stored]  # the stored levels from the top down
        self._rows = self._stack[1:]  # those below the top, which a descent reads
        # Where each stored level starts in _nodes, then its end: the compiled loops' rows.
        self._starts = np.cumsum([0] + [level.size for level in self._stack], dtype=np.int64)
        self._top_dirty = True

    # -- reading ---------------------------------------------------------------------------
    def level(self, k: int) -> np.ndarray:
        return self._levels[k]

    def get(self, slots: np.ndarray) -> np.ndarray:
        """Leaf values at ``slots``."""
        slots = np.asarray(slots, dtype=np.int64)
        if self._leaves is not None:
            return self._leaves(slots)
        return self.level(self.depth)[slots]

    def children(self, k: int, nodes: np.ndarray) -> np.ndarray:
        """Values at level ``k`` (> top) of ``nodes`` (any shape): stored, or computed from the
        leaves function (the identity past ``capacity``)."""
        if k < self.depth or self._leaves is None:
            return self.level(k).take(nodes)
        inside = nodes < self.capacity
        values = self._leaves(np.minimum(nodes, self.capacity - 1))
        return np.where(inside, values, self.identity)

    def top_values(self) -> np.ndarray:
        """The top level's ``sizes[top]`` values, in order."""
        n = self.sizes[self.top]
        if self.top == self.depth and self._leaves is not None:
            values = self._leaves(np.arange(n, dtype=np.int64))
            self.check(values)
            return values
        return self.level(self.top)[:n]

    def check(self, values: np.ndarray) -> None:
        """Raise ValueError for leaf values the tree cannot hold (subclasses narrow it)."""

    def check_scalar(self, value: float) -> None:
        """``check`` for one value."""

    def _leaf_value(self, slot: int) -> float:
        if slot >= self.capacity:
            return self.identity
        value = self._leaf(slot)
        self.check_scalar(value)
        return value

    # -- writing ---------------------------------------------------------------------------
    def _pair_up(self, k: int, parents: np.ndarray) -> None:
        """Level ``k``'s ``parents`` from their two children one level down."""
        n = parents.size
        below = self.children(k + 1, np.concatenate([2 * parents, 2 * parents + 1]))
        if k + 1 == self.depth and self._leaves is not None:
            self.check(below)
        self.level(k)[parents] = self.combine(below[:n], below[n:])

    def _update_from(self, k: int, parents: np.ndarray) -> None:
        """Recompute ``parents`` at level ``k`` and their ancestors up to the top."""
        if parents.size > SCALAR_UPDATE_LIMIT:
            self._pair_up(k, parents)
            compiled = kernels()
            if compiled is not None:  # the same additions (minimums), without numpy's cost per call
                compiled[self.climb](self._nodes, self._starts[: k - self.top + 2], np.array(parents, dtype=np.int64))
                self._top_dirty = True
                return
            levels = self._stack
            for level in range(k - self.top, 0, -1):  # indices into levels: level k - top is k's
                parents = parents >> 1
                pairs = levels[level].reshape(-1, 2).take(parents, axis=0)
                levels[level - 1][parents] = self.combine(pairs[:, 0], pairs[:, 1])
            self._top_dirty = True
            return
        self._walk_up(k, parents.tolist())

    def _walk_up(self, k: int, parents: list[int]) -> None:
        """``_update_from`` for a few ``parents``: a Python walk up beats numpy's cost per call."""
        levels = self._stack
        tops = sorted({p >> (k - self.top) for p in parents})
        before = [levels[0][t] for t in tops]
        from_leaf = self._leaf is not None and k + 1 == self.depth
        if not from_leaf:
            self._pair_up(k, np.array(parents, dtype=np.int64))
        combine = self.combine_scalar
        for i in sorted(set(parents)):
            if from_leaf:
                levels[k - self.top][i] = combine(self._leaf_value(2 * i), self._leaf_value(2 * i + 1))
            for level in range(k - self.top, 0, -1):
                i >>= 1
                below = levels[level]
                levels[level - 1][i] = combine(below[2 * i], below[2 * i + 1])
        self._top_changed(tops, before)

    def _top_changed(self, nodes: list[int], before: list[float]) -> None:
        """The top level's ``nodes`` changed from ``before``; subclasses may update what they
        derive from the top level instead of redoing it."""
        self._top_dirty = True

    def refresh(self, slots: np.ndarray | list[int]) -> None:
        """Recompute the ancestors of ``slots`` from the ``leaves`` function. A short list of
        Python ints (the writes of a step or a few) is checked and walked up without numpy."""
        if isinstance(slots, list) and len(slots) <= SCALAR_UPDATE_LIMIT:
            if not all(0 <= slot < self.capacity for slot in slots):
                raise IndexError(f"slots must lie in [0, {self.capacity})")
            parents = [slot >> 1 for slot in slots]
        else:
            slots = np.asarray(slots, dtype=np.int64).reshape(-1)
            if slots.size and (slots.min() < 0 or slots.max() >= self.capacity):
                raise IndexError(f"slots must lie in [0, {self.capacity})")
            parents = slots >> 1
        if len(parents) == 0:
            return
        if self.top == self.depth:  # the leaves are the top level
            self._top_dirty = True
        elif isinstance(parents, list):
            self._walk_up(self.depth - 1, parents)
        else:
            self._update_from(self.depth - 1, parents)

    def refresh_all(self) -> None:
        """Recompute every node from the ``leaves`` function; O(capacity)."""
        self.set_all(self._leaves(np.arange(self.capacity, dtype=np.int64)))

    def set_all(self, values: np.ndarray) -> None:
        """Build the tree from its leaf ``values`` (missing trailing slots take the identity);
        O(capacity). A tree that computes its leaves only keeps their ancestors."""
        values = np.asarray(values, dtype=np.float64)
        if values.ndim != 1 or values.size > self.capacity:
            raise ValueError(f"expected at most {self.capacity} values, got shape {values.shape}")
        self.check(values)
        self._top_dirty = True
        if self._leaves is None:
            below = self.level(self.depth)
            below[: values.size] = values
            below[values.size :] = self.identity
        elif self.top == self.depth:  # nothing stored: the leaves are read whole
            return
        else:
            below = np.full(2 * self.level(self.depth - 1).size, self.identity, dtype=self.dtype)
            below[: values.size] = values
        for k in range(self.depth - 1, self.top - 1, -1):
            n = self.sizes[k]
            level = self.level(k)
            self.combine(below[0 : 2 * n : 2], below[1 : 2 * n : 2], out=level[:n])
            below = level
