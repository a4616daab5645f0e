"""The machine a run trains on, as its provenance records it: the OS, the CPU model and the
instruction sets that decide the products' precision (``ddpg.algorithm.device.resolve_bf16``).

Read from ``/proc/cpuinfo`` on Linux, from ``platform`` elsewhere; never raises.
"""

from __future__ import annotations

import platform
from pathlib import Path

# The CPU flags that decide how fast, and in what precision, the products run: float32 through
# AVX/FMA, bfloat16 natively through AVX512-BF16 or AMX (oneDNN's choice).
PRECISION_FLAGS = frozenset({"avx", "avx2", "fma", "avx512f", "avx512_bf16", "avx512_vnni",
                             "amx_bf16", "amx_tile", "amx_int8"})
CPUINFO = Path("/proc/cpuinfo")


def machine(cpuinfo: Path = CPUINFO) -> dict[str, object]:
    """``os``, ``cpu`` (its model) and ``cpu_flags`` (the sorted ``PRECISION_FLAGS`` it has;
    empty where the OS does not say)."""
    fields = _first_cpu(cpuinfo)
    flags = set(fields.get("flags", "").split())
    return {
        "os": platform.platform(),
        "cpu": fields.get("model name") or platform.processor() or platform.machine() or "unknown",
        "cpu_flags": sorted(flags & PRECISION_FLAGS),
    }


def _first_cpu(cpuinfo: Path) -> dict[str, str]:
    """The first processor's ``key: value`` lines of ``cpuinfo`` (every core of a machine is
    the same model); none where there is no such file."""
    try:
        text = cpuinfo.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return {}
    fields: dict[str, str] = {}
    for line in text.splitlines():
        if not line.strip():
            if fields:
                break
            continue
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
    return fields
