"""How many torch intra-op threads a run trains with: ``train.threads``, or for "auto" the
count this machine can give a lone run.

"auto" is for a run that has the machine to itself (the dashboard, ``ddpg-tui run``,
``make run``): every core it may use that is not busy when it starts, up to AUTO_CAP, where
the networks are wide enough for their products to split across threads, one thread where
they are not. A busy core costs more than a thread gains: each product waits at its end for
its slowest thread, and a thread that shares its core with another process waits for a time
slice (measured with one other busy process on 2 cores: an update on 2 threads took 12.4 ms,
on 1 thread 4.9; docs/speed.md, "Threads"). A sweep's trials get
one thread each whatever their configs say (they already keep every core busy), and
OMP_NUM_THREADS, where set, caps what "auto" takes, as it caps torch's own default.
"""

from __future__ import annotations

import os
import statistics
import time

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


def busy_cores(samples: int = 5, interval_s: float = 0.01) -> int:
    """Runnable threads of other processes now: the median over ``samples`` readings of the
    kernel's count of runnable threads (/proc/loadavg), less the reader; 0 where it cannot be read."""
    counts = []
    for i in range(samples):
        try:
            with open("/proc/loadavg") as f:
                counts.append(int(f.read().split()[3].split("/")[0]) - 1)
        except (OSError, IndexError, ValueError):
            return 0
        if i + 1 < samples:
            time.sleep(interval_s)
    return max(0, round(statistics.median(counts)))


def resolve_threads(threads: int | str, hidden: list[int], busy: int | None = None) -> int:
    """The thread count of ``train.threads`` for networks with these hidden widths; for "auto",
    ``busy`` cores (``busy_cores()`` when None) are left to the processes that use them."""
    if threads != "auto":
        return int(threads)
    if max(hidden) < AUTO_MIN_WIDTH:
        return 1
    busy = busy_cores() if busy is None else busy
    return max(1, min(AUTO_CAP, usable_cores() - busy))
