"""Incremental buffer checkpoints: chunk files round-trip exactly, only changed chunks are
rewritten, a crash mid-write keeps the previous checkpoint, and resumed runs are identical."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import torch
from conftest import ROOT
from test_resume import config, in_three_pieces, outcome, stop_after

from ddpg.buffers.storage import COLUMNS, RingStorage
from ddpg.checkpoints import buffer_chunks
from ddpg.checkpoints.buffer_chunks import ChunkWriter, read
from ddpg.checkpoints.files import INLINE_FORMAT, LATEST, CheckpointError, load_checkpoint
from ddpg.run.trainer import resume, train

CAPACITY, OBS, ACT, K = 50, 3, 2, 8


def add(storage: RingStorage, rng: np.random.Generator, n: int) -> list[int]:
    """``n`` random transitions; the slots they went to."""
    slots = []
    for _ in range(n):
        slot, _ = storage.write(rng.normal(size=OBS), rng.uniform(-1, 1, ACT), float(rng.normal()),
                                rng.normal(size=OBS), bool(rng.random() < 0.1))
        slots.append(slot)
    return slots


def assert_same_storage(state: dict, storage: RingStorage) -> None:
    mine = storage.state_dict()
    assert (state["size"], state["cursor"]) == (mine["size"], mine["cursor"])
    for name in COLUMNS:
        assert torch.equal(state[name], mine[name]), name


def files(folder) -> set[str]:
    return {p.name for p in folder.iterdir()}


def test_incremental_writes_round_trip_exactly_and_rewrite_only_the_chunks_written_to(tmp_path):
    folder, rng = tmp_path / "buffer", np.random.default_rng(0)
    storage, writer = RingStorage(CAPACITY, OBS, ACT), ChunkWriter(tmp_path / "buffer", chunk_slots=K)
    before: dict = {}
    # Filling, a write that changes nothing, wrapping the ring, more than a whole ring.
    for n in (5, 20, 1, 0, 30, 60, 7):
        touched = {slot // K for slot in add(storage, rng, n)}
        manifest = writer.write(storage)
        writer.committed()
        chunks = manifest["chunks"]
        assert files(folder) == set(chunks)  # no file left that the header does not name
        rewritten = {j for j, name in enumerate(chunks) if before.get(j) != name}
        assert rewritten == touched, n
        before = dict(enumerate(chunks))
        assert_same_storage(read(folder, manifest, CAPACITY, OBS, ACT), storage)


def test_a_storage_loaded_from_its_chunks_goes_on_incrementally(tmp_path):
    folder, rng = tmp_path / "buffer", np.random.default_rng(1)
    storage, writer = RingStorage(CAPACITY, OBS, ACT), ChunkWriter(folder, chunk_slots=K)
    add(storage, rng, 70)
    manifest = writer.write(storage)
    writer.committed()
    loaded = RingStorage(CAPACITY, OBS, ACT)
    loaded.load_state_dict(read(folder, manifest, CAPACITY, OBS, ACT))
    resumed = ChunkWriter(folder, chunk_slots=K)
    resumed.adopt(manifest, loaded)
    touched = {slot // K for slot in add(loaded, rng, 3)}
    again = resumed.write(loaded)
    resumed.committed()
    assert {j for j, (a, b) in enumerate(zip(manifest["chunks"], again["chunks"])) if a != b} == touched
    assert_same_storage(read(folder, again, CAPACITY, OBS, ACT), loaded)


@pytest.fixture
def small_chunks(monkeypatch):
    monkeypatch.setattr(buffer_chunks, "CHUNK_SLOTS", 64)  # a 500-slot ring in 8 chunks


def test_resumed_twice_from_chunked_checkpoints_equals_uninterrupted(tmp_path, small_chunks):
    reference, pieces = in_three_pieces(config("softmax", steps=None, episodes=7), tmp_path)
    assert pieces == reference
    _, _, state = load_checkpoint(tmp_path / LATEST)
    assert files(tmp_path / "buffer") == set(state["buffer_files"]["manifest"]["chunks"])  # 8 files, no more


def test_a_failed_chunk_write_keeps_the_previous_checkpoint_and_its_files(tmp_path, small_chunks, monkeypatch):
    cfg = config("uniform")
    list(train(cfg, should_stop=stop_after(2), checkpoint_dir=tmp_path))
    kept = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    real_save, calls = np.save, []

    def full_disk_on_the_second_chunk(f, array, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        real_save(f, array, **kw)

    monkeypatch.setattr(np, "save", full_disk_on_the_second_chunk)
    finished = outcome(resume(tmp_path / LATEST, checkpoint_dir=tmp_path))[-1]
    assert finished[:2] == ("finished", "failed")
    monkeypatch.setattr(np, "save", real_save)
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == kept  # nothing added, nothing lost
    load_checkpoint(tmp_path / LATEST)


# A training child that hangs halfway through a file of its second checkpoint (the first is
# committed by then), until the test kills it.
CHILD = """
import io, sys, time
from pathlib import Path
import numpy as np, torch
from ddpg.checkpoints import buffer_chunks
from ddpg.run.trainer import train
from test_resume import config

buffer_chunks.CHUNK_SLOTS = 64
where, folder = sys.argv[1], Path(sys.argv[2])
real_np_save, real_torch_save, committed = np.save, torch.save, []

def hang_halfway(write, f):
    data = io.BytesIO()
    write(data)
    f.write(data.getvalue()[: len(data.getvalue()) // 2])
    f.flush()
    (folder / "hanging").write_text("")
    time.sleep(600)

def chunk_save(f, array, **kw):
    if where == "chunk" and committed:
        hang_halfway(lambda data: real_np_save(data, array, **kw), f)
    real_np_save(f, array, **kw)

def header_save(obj, f, *args, **kw):
    if "meta_json" not in obj:  # a policy file beside the checkpoint, not its header
        return real_torch_save(obj, f, *args, **kw)
    if where == "header" and committed:
        hang_halfway(lambda data: real_torch_save(obj, data, *args, **kw), f)
    real_torch_save(obj, f, *args, **kw)
    committed.append(1)

np.save, torch.save = chunk_save, header_save
for _ in train(config("stratified"), checkpoint_dir=folder):
    pass
"""


@pytest.mark.parametrize("where", ["chunk", "header"])
def test_a_kill_mid_write_leaves_the_previous_checkpoint_loadable_and_the_run_resumes_identically(tmp_path, where):
    cfg = config("stratified")
    reference = outcome(train(cfg))
    path = [str(ROOT), str(ROOT / "tests"), os.environ.get("PYTHONPATH", "")]  # the child imports test_resume
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(path)}
    child = subprocess.Popen([sys.executable, "-c", textwrap.dedent(CHILD), where, str(tmp_path)], env=env)
    try:
        deadline = time.monotonic() + 300
        while not (tmp_path / "hanging").exists():
            assert child.poll() is None, "the child ended before its second checkpoint"
            assert time.monotonic() < deadline, "the child never reached its second checkpoint"
            time.sleep(0.05)
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=60)
    leftovers = [p for p in tmp_path.rglob(".*.tmp")]
    assert leftovers  # it died mid-write: the half-written file is there
    _, meta, _ = load_checkpoint(tmp_path / LATEST)
    assert meta["step"] == 400  # the first checkpoint, 2 episodes in
    resumed = outcome(resume(tmp_path / LATEST, checkpoint_dir=tmp_path))
    assert next(r for r in resumed if r[0] == "episode")[1] == 3
    assert reference[-len(resumed):] == resumed
    assert not any(p.exists() for p in leftovers)  # the next checkpoint swept them


def tamper_manifest(path, change):
    state = torch.load(path, weights_only=True)
    change(state["buffer"]["storage"])
    torch.save(state, path)


@pytest.mark.parametrize("kind", ["outside-name", "wrong-shape", "missing", "object-array", "truncated"])
def test_damaged_chunks_are_refused(tmp_path, small_chunks, kind):
    list(train(config("uniform", steps=400), checkpoint_dir=tmp_path))
    path = tmp_path / LATEST
    chunk = sorted((tmp_path / "buffer").iterdir())[0]
    if kind == "outside-name":
        (tmp_path / "00000-0123456789ab.npy").write_bytes(chunk.read_bytes())
        tamper_manifest(path, lambda m: m["chunks"].__setitem__(0, "../00000-0123456789ab.npy"))
    elif kind == "wrong-shape":
        np.save(chunk, np.zeros((64, 3), np.float32))
    elif kind == "missing":
        chunk.unlink()
    elif kind == "object-array":
        np.save(chunk, np.array([{"a": 1}] * 64, dtype=object), allow_pickle=True)
    else:
        chunk.write_bytes(chunk.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match="damaged buffer"):
        load_checkpoint(path)


def test_a_checkpoint_with_the_storage_inline_still_loads(tmp_path):
    cfg = config("uniform")
    reference = outcome(train(cfg))
    list(train(cfg, should_stop=stop_after(3), checkpoint_dir=tmp_path / "chunked"))
    config_back, meta, state = load_checkpoint(tmp_path / "chunked" / LATEST)
    del state["buffer_files"]
    torch.save({"format": INLINE_FORMAT, "config_json": config_back.model_dump_json(),
                "meta_json": json.dumps(meta), **state}, tmp_path / LATEST)
    resumed = outcome(resume(tmp_path / LATEST))
    assert next(r for r in resumed if r[0] == "episode")[1] == 4
    assert reference[-len(resumed):] == resumed and resumed[-1][:2] == ("finished", "finished")
