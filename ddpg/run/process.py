"""Process-wide settings for a process that trains.

They change the whole process (numpy included), so the library never makes them on its own:
the CLI, the dashboard's training child, the sweep workers and the benchmark workers call
``prepare_training_process()``.
"""

from __future__ import annotations

import ctypes
import ctypes.util

import torch

# glibc's mallopt parameters (malloc.h).
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD = 32 * 2**20  # glibc's largest on 64-bit
# Free heap kept per population member: an update's temporaries fit with room to spare,
# while a large buffer's one-off temporaries (8 MiB for 10^6 float64 entries) still go back,
# so a large softmax buffer's resident memory does not grow.
_TRIM_PER_MEMBER = 16 * 2**20


def flush_denormals() -> None:
    """Adam's second moments of tiny gradients sink into denormal floats, which the CPU
    computes several times slower; flushing them to zero changes nothing a float32 run can see."""
    torch.set_flush_denormal(True)


def keep_freed_memory(members: int = 1) -> bool:
    """Keep freed blocks in the heap instead of handing them back to the kernel.

    An update allocates and frees tens of (batch x hidden) temporaries. By default glibc
    returns the heap's free top to the kernel (and serves some sizes by mmap), so the next
    update faults the same pages in again, zeroed, and a step spends part of its time in the
    kernel. ``members``: the agents this process trains at once (their temporaries grow
    with it). False where the C library is not glibc (nothing changes there)."""
    try:
        mallopt = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    trim = min(_TRIM_PER_MEMBER * max(members, 1), 2**31 - 1)
    return bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, trim))


def prepare_training_process(members: int = 1) -> None:
    flush_denormals()
    keep_freed_memory(members)
