"""Compiled inner loops of the trees (``ddpg.buffers.level_tree``, ``ddpg.buffers.sumtree``),
where numba is installed: the descent through the stored levels and the climb from changed
nodes to the top. Each does the numpy path's arithmetic in its order (the same float64
comparisons and subtractions going down, the same additions or minimums going up), so the
slots drawn and the nodes written are the same bit for bit (tests/test_compiled_trees.py):
a run draws the same batches with or without numba.

Both loops go level by level over every query, as the numpy path does, and not query by
query: one level's loads are independent of each other, so the core keeps many in flight; a
query's own loads are a chain. What numba removes is numpy's cost per call, five calls a
level (docs/speed.md, "Compiled loops").

``DDPG_TUI_NUMBA=0`` turns the kernels off (the numpy paths run); so does a missing numba.
They compile at their first use in a process, from numba's cache after the first time.
"""

from __future__ import annotations

import os

_enabled: bool | None = None  # None: as DDPG_TUI_NUMBA says, read at the first use
_built = None  # the kernels once compiled, False without numba


def _build():
    global _built
    if _built is None:
        _built = _compile() or False
    return _built or None


def kernels():
    """The kernels (``descend_rows``, ``climb_sum``, ``climb_min``), or None without numba or
    with ``DDPG_TUI_NUMBA=0``."""
    global _enabled
    if _enabled is None:
        _enabled = os.environ.get("DDPG_TUI_NUMBA", "1").strip() != "0"
    return _build() if _enabled else None


def set_enabled(enabled: bool | None) -> None:
    """Use the kernels (where numba is installed) or the numpy paths from now on; None: as
    DDPG_TUI_NUMBA says."""
    global _enabled
    _enabled = enabled


def _compile():
    try:
        import numba
    except ImportError:
        return None

    @numba.njit(cache=True, nogil=True)
    def descend_rows(nodes, starts, u, node):
        """``SumTree._descend`` through the stored rows below the top: row r is
        ``nodes[starts[r]:starts[r + 1]]``."""
        for r in range(starts.size - 1):
            row = nodes[starts[r]:starts[r + 1]]
            for q in range(u.size):
                n = node[q] << 1
                left = row[n]
                if u[q] >= left:
                    u[q] -= left
                    n += 1
                node[q] = n

    @numba.njit(cache=True, nogil=True)
    def climb_sum(nodes, starts, parents):
        """From the changed nodes ``parents`` of the last row up to the top (row 0): each
        ancestor the sum of its two children. ``parents`` is overwritten."""
        for r in range(starts.size - 2, 0, -1):
            below, above = starts[r], starts[r - 1]
            for i in range(parents.size):
                p = parents[i] >> 1
                parents[i] = p
                nodes[above + p] = nodes[below + 2 * p] + nodes[below + 2 * p + 1]

    @numba.njit(cache=True, nogil=True)
    def climb_min(nodes, starts, parents):
        """``climb_sum`` with the minimum of the two children."""
        for r in range(starts.size - 2, 0, -1):
            below, above = starts[r], starts[r - 1]
            for i in range(parents.size):
                p = parents[i] >> 1
                parents[i] = p
                nodes[above + p] = min(nodes[below + 2 * p], nodes[below + 2 * p + 1])

    return {"descend_rows": descend_rows, "climb_sum": climb_sum, "climb_min": climb_min}
