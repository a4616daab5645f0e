"""How many trials a sweep runs at once when ``--workers`` is not given."""

from __future__ import annotations

import os


def default_workers() -> int:
    """One worker per core this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
