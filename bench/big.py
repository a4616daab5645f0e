"""Replay buffers of 10^7 transitions: memory, the sampling cost of a batch, and checkpoints.

One ``python -m bench.worker`` process per strategy builds a real ``Trainer`` (BipedalWalker,
the strategy, a buffer of ``capacity``), fills its buffer with ``add()`` (bench.memory.fill),
then measures in order: the buffer's memory against raw; ``sample(256)`` as the trainer calls
it (one add, then one sample, so lazy tree updates count), the median of blocks of calls; the
checkpoint the trainer writes (``Trainer._checkpoint``) on that full buffer, and the next one
after CHECKPOINT_GAP more transitions, with the bytes each wrote; then STEP_WINDOW trained steps
on it (the speed rows' settings: warm-up, 200 untimed updated steps, the timed window). A second process then reads
the checkpoint back as ``resume`` does (``load_checkpoint`` and ``Trainer.restored``), so
never more than two buffers are held at once.
"""

from __future__ import annotations

import gc
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from bench.impls import Case, ddpg_tui_config, timed_run
from bench.memory import cost, fill, load_compiled_loops, rss
from bench.settings import EPISODE, synthetic

ENV = "BipedalWalker-v3"
BATCH = 256
# Transitions between the two timed checkpoints: ten of bench.settings' 200-step episodes, as
# the trainer checkpoints every 10 episodes by default.
CHECKPOINT_GAP = 10 * EPISODE
STEP_WINDOW = 1_000  # trained steps timed on the full buffer (a multiple of bench.impls.LOG_EVERY)


def _steps_case(capacity: int, strategy: str) -> Case:
    """The trained steps timed on the full buffer: the speed rows' settings, float32, one thread."""
    return Case(ENV, strategy, capacity, "ddpg-tui", prefill=0, skip=200, window=STEP_WINDOW)


def _config(capacity: int, strategy: str):
    config = ddpg_tui_config(_steps_case(capacity, strategy), threads=1, matmul="float32")
    # no checkpoint inside the timed steps (the two timed ones are taken by hand)
    return config.model_copy(update={"train": config.train.model_copy(update={"checkpoint_every": 10**6})})


def _disk_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def _files(folder: Path) -> dict[tuple[str, int], int]:
    """(path, inode) -> size of every file in ``folder``: a file replaced or added has a new key."""
    return {(str(p), p.stat().st_ino): p.stat().st_size for p in folder.rglob("*") if p.is_file()}


class _Adder:
    """Adds synthetic transitions one at a time, an episode every EPISODE steps."""

    def __init__(self, buf, seed: int) -> None:
        self.buf = buf
        obs_dim, act_dim = buf.storage.obs.shape[1], buf.storage.action.shape[1]
        self._rows = next(synthetic(ENV, obs_dim, act_dim, 4_096, seed + 1))
        self._step = 0

    def __call__(self) -> None:
        obs, action, reward, next_obs, done = self._rows
        k = self._step % len(reward)
        self.buf.add(obs[k], action[k], float(reward[k]), next_obs[k], bool(done[k]))
        self._step += 1
        if self._step % EPISODE == 0:
            self.buf.end_episode()


def sample_us(buf, add, reps: int) -> float:
    """Median over blocks of one sample(BATCH), each after one add, in microseconds."""
    block = max(1, reps // 20)
    medians = []
    for _ in range(max(1, reps // block)):
        spent = 0.0
        for _ in range(block):
            add()
            t0 = time.perf_counter()
            buf.sample(BATCH)
            spent += time.perf_counter() - t0
        medians.append(spent / block * 1e6)
    return statistics.median(medians)


def _timed_checkpoint(trainer, folder: Path) -> tuple[float, int]:
    """Seconds of one checkpoint and the bytes of the files it wrote."""
    before, t0 = _files(folder), time.perf_counter()
    (event,) = list(trainer._checkpoint())
    spent = time.perf_counter() - t0
    assert Path(event.path).is_file()
    return spent, sum(size for key, size in _files(folder).items() if key not in before)


def measure(capacity: int, strategy: str, folder: str, reps: int = 2_000, seed: int = 0) -> dict:
    """Memory, sampling cost and checkpoint writes of one strategy's full buffer; the
    checkpoint stays in ``folder`` for ``measure_load``."""
    from ddpg.run.trainer import Trainer

    folder = Path(folder)
    trainer = Trainer(_config(capacity, strategy), folder)
    loops = load_compiled_loops()  # a cost of the process, not of the buffer (bench.memory)
    gc.collect()
    before = rss()
    fill(trainer.buffer, ENV, capacity, seed)
    out = {"memory": {**cost(trainer.buffer, before), "loops_mb": loops}}
    add = _Adder(trainer.buffer, seed)
    out["sample_us"] = sample_us(trainer.buffer, add, reps)
    write_s, written = _timed_checkpoint(trainer, folder)
    for _ in range(CHECKPOINT_GAP):
        add()
    next_s, next_written = _timed_checkpoint(trainer, folder)
    out.update(write_s=write_s, write_mb=written / 2**20, next_write_s=next_s, next_write_mb=next_written / 2**20,
               disk_mb=_disk_bytes(folder) / 2**20, gap=CHECKPOINT_GAP)
    steps = timed_run(trainer, _steps_case(capacity, strategy))
    out.update(step_ms=1e3 / steps["sps"], step_cpu_ms=1e3 / steps["cpu_sps"])
    return out


def measure_load(folder: str) -> dict:
    """Seconds to read the checkpoint in ``folder`` back into a trainer, as ``resume`` does."""
    from ddpg.checkpoints.files import LATEST, load_checkpoint
    from ddpg.run.trainer import Trainer

    t0 = time.perf_counter()
    trainer = Trainer.restored(*load_checkpoint(Path(folder) / LATEST), None)
    spent = time.perf_counter() - t0
    assert len(trainer.buffer) > 0
    return {"read_s": spent}


def measure_all(capacity: int, strategies: list[str], threads: int, run_job, log) -> list[dict]:
    """Each strategy's row (two worker processes), its checkpoint folder removed after."""
    rows = []
    for strategy in strategies:
        row = {"env": ENV, "strategy": strategy, "buffer": capacity}
        folder = tempfile.mkdtemp(prefix="ddpg-tui-bench-big-")
        try:
            row.update(run_job({"kind": "big", "threads": threads, "buffer": capacity, "strategy": strategy,
                                "folder": folder}))
            row["peak_mb_write"] = row.pop("peak_mb")
            load = run_job({"kind": "big-load", "threads": threads, "folder": folder})
            row.update(read_s=load["read_s"], peak_mb_read=load["peak_mb"])
        except Exception as exc:  # a failed row is reported, the others still run
            row["error"] = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        finally:
            shutil.rmtree(folder, ignore_errors=True)
        rows.append(row)
        log(f"big {strategy} {capacity:,}: " + (row.get("error") or describe(row)))
    return rows


def describe(row: dict) -> str:
    m = row["memory"]
    return (f"memory {m['ratio']:.3f}x raw ({m['arrays_mb']:.0f} MB arrays, {m['rss_growth_mb']:.0f} MB RSS "
            f"growth, raw {m['raw_mb']:.0f} MB); sample({BATCH}) {row['sample_us']:.1f} us; checkpoint "
            f"{row['write_s']:.2f} s ({row['write_mb']:.0f} MB), next after {row['gap']:,} adds "
            f"{row['next_write_s']:.2f} s ({row['next_write_mb']:.1f} MB), {row['disk_mb']:.0f} MB on disk; "
            f"read {row['read_s']:.2f} s; a trained step {row['step_ms']:.2f} ms")


def ratios_to_uniform(rows: list[dict], key: str = "sample_us") -> dict[str, float]:
    """Each strategy's ``key`` (the sampling cost, or ``step_ms``) over uniform's (same
    capacity), where both were measured."""
    base = {r["buffer"]: r[key] for r in rows if r["strategy"] == "uniform" and key in r}
    return {(r["strategy"], r["buffer"]): r[key] / base[r["buffer"]] for r in rows if key in r and r["buffer"] in base}

