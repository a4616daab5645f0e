"""How many torch intra-op threads a run trains with: ``train.threads``, or for "auto" the
count this machine can give a lone run.

"auto" is for a run that has the machine to itself (the dashboard, ``ddpg-tui run``,
``make run``): every core it may use, up to AUTO_CAP, where the networks are wide enough for
their products to split across threads, one thread where they are not. A sweep's trials get
one thread each whatever their configs say (they already keep every core busy), and
OMP_NUM_THREADS, where set, caps what "auto" takes, as it caps torch's own default.
"""

from __future__ import annotations

import os

AUTO_CAP = 4
# The narrowest widest-hidden-layer for which "auto" takes more than one thread: below it a
# product is too small to split (the update's cost is in per-call overhead).
AUTO_MIN_WIDTH = 128


def usable_cores() -> int:
    """The cores this process may run on, or OMP_NUM_THREADS where it is a positive int."""
    omp = os.environ.get("OMP_NUM_THREADS", "").strip()
    if omp.isdigit() and int(omp) > 0:
        return int(omp)
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def resolve_threads(threads: int | str, hidden: list[int]) -> int:
    """The thread count of ``train.threads`` for networks with these hidden widths."""
    if threads != "auto":
        return int(threads)
    if max(hidden) < AUTO_MIN_WIDTH:
        return 1
    return max(1, min(AUTO_CAP, usable_cores()))
