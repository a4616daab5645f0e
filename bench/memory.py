"""What a full ddpg-tui replay buffer costs, against the raw float32 bytes of its transitions.

Raw bytes: capacity x 4 x (obs + action + reward + next_obs + done). Measured two ways, in a
process of its own: the bytes of every numpy array and tensor the buffer holds (storage and
sampler), and the growth of the process's resident memory from before the buffer is made to
after it is filled (``add()`` for every slot, an episode every 200 steps) and sampled once
(softmax builds its tree then). The ratio reported is the larger of the two over raw. The
trees' compiled loops (``ddpg/buffers/compiled.py``) are loaded before the baseline: their
libraries cost a process the same whatever the buffer's size, so their resident memory is
reported apart (``loops_mb``), not in the buffer's.
"""

from __future__ import annotations

import gc
from collections import deque

import numpy as np
import torch

from bench.settings import EPISODE, STRATEGIES, synthetic


def raw_bytes(capacity: int, obs_dim: int, act_dim: int) -> int:
    return capacity * 4 * (obs_dim + act_dim + 1 + obs_dim + 1)


def array_bytes(obj, seen: set[int] | None = None) -> int:
    """Bytes of the numpy arrays and tensors reachable from ``obj`` through ddpg objects'
    attributes and plain containers; views count once, with their base."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return 0
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        base = obj
        while isinstance(base.base, np.ndarray):
            base = base.base
        if base is not obj:
            if id(base) in seen:
                return 0
            seen.add(id(base))
        return base.nbytes
    if isinstance(obj, torch.Tensor):
        return obj.untyped_storage().nbytes()
    if isinstance(obj, (list, tuple, deque, set)):
        return sum(array_bytes(v, seen) for v in obj)
    if isinstance(obj, dict):
        return sum(array_bytes(v, seen) for v in obj.values())
    if type(obj).__module__.startswith("ddpg"):
        names = list(getattr(obj, "__dict__", {})) + list(getattr(type(obj), "__slots__", ()))
        return sum(array_bytes(getattr(obj, n), seen) for n in names if hasattr(obj, n))
    return 0


def rss() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise OSError("no VmRSS in /proc/self/status")


def load_compiled_loops() -> float:
    """Loads the trees' compiled loops (numba and the kernels, run once on a small tree) and
    returns the resident memory that took, in MB (0 without numba)."""
    from ddpg.buffers.compiled import kernels
    from ddpg.strategies.make_buffer import make_buffer

    before = rss()
    if kernels() is not None:
        buf = make_buffer({"kind": "per"}, 4_096, 1, 1, 0)
        zeros = np.zeros(1, np.float32)
        for _ in range(300):
            buf.add(zeros, zeros, 0.0, zeros, False)
        buf.update_priorities(buf.sample(256).indices, np.ones(256))
    return (rss() - before) / 2**20


def measure(env_id: str, capacity: int, strategy: str, seed: int = 0) -> dict:
    """One strategy's buffer; run each in a fresh process, so freed memory cannot be reused."""
    from ddpg.run.resources import env_dims
    from ddpg.strategies.make_buffer import make_buffer

    obs_dim, act_dim = env_dims(env_id)
    loops = load_compiled_loops()
    gc.collect()
    before = rss()
    buf = make_buffer(STRATEGIES[strategy], capacity, obs_dim, act_dim, seed)
    fill(buf, env_id, capacity, seed)
    return {**cost(buf, before), "loops_mb": loops}


def fill(buf, env_id: str, n: int, seed: int = 0) -> None:
    """``add()`` ``n`` synthetic transitions, an episode every EPISODE steps, then sample once
    (softmax builds its tree then)."""
    obs_dim, act_dim = buf.storage.obs.shape[1], buf.storage.action.shape[1]
    written = 0
    for obs, action, reward, next_obs, done in synthetic(env_id, obs_dim, act_dim, n, seed, 4_096):
        for i in range(len(reward)):
            buf.add(obs[i], action[i], float(reward[i]), next_obs[i], bool(done[i]))
            written += 1
            if written % EPISODE == 0:
                buf.end_episode()
    buf.end_episode()
    buf.sample(256)


def cost(buf, rss_before: int) -> dict:
    """A filled buffer's arrays and the RSS growth since ``rss_before``, against raw."""
    storage = buf.storage
    raw = raw_bytes(buf.capacity, storage.obs.shape[1], storage.action.shape[1])
    grown, held = rss() - rss_before, array_bytes(buf)
    return {"raw_mb": raw / 2**20, "arrays_mb": held / 2**20, "rss_growth_mb": grown / 2**20,
            "ratio": max(held, grown) / raw}
