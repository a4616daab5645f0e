"""Checkpoints: a torch file of tensors and plain values, never a pickle of objects, and the
replay buffer's rows in chunk files beside it (``ddpg.checkpoints.buffer_chunks``).

Saved with ``torch.save`` and loaded with ``torch.load(weights_only=True)``, which refuses
anything but tensors, numbers, strings and containers of them, so a tampered file cannot
run code. Writes are atomic: temp file, fsync, ``os.replace``, fsync of the folder; the chunk
files a header names are written before it and removed only after a newer header no longer
names them, so the previous checkpoint survives a crash at any moment.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import torch

from ddpg.algorithm.networks import Actor
from ddpg.buffers.storage import RingStorage
from ddpg.checkpoints import buffer_chunks
from ddpg.checkpoints.atomic import atomic_write
from ddpg.checkpoints.names import LATEST, CheckpointError, CheckpointWriteError  # noqa: F401  (LATEST: with the functions)
from ddpg.configuration.models import RunConfig, stored_config

FORMAT = "ddpg-tui-checkpoint/2"  # the buffer's storage in chunk files
INLINE_FORMAT = "ddpg-tui-checkpoint/1"  # the buffer's storage inside the file; still read
# The key ``load_checkpoint`` adds to the state it returns: the chunk files it read the
# buffer from (their folder and manifest), for a trainer that goes on checkpointing there.
BUFFER_FILES = "buffer_files"


def _write_failed(path: Path, exc: BaseException) -> CheckpointWriteError:
    free = shutil.disk_usage(path.parent).free
    return CheckpointWriteError(
        f"cannot write checkpoint {path} ({free:,} bytes free on its disk; the previous "
        f"checkpoint is kept): {str(exc).splitlines()[0]}"
    )


def save_checkpoint(path: Path, config: RunConfig, meta: dict[str, Any], state: dict[str, Any],
                    chunks: buffer_chunks.ChunkWriter | None = None, storage: RingStorage | None = None) -> None:
    """``meta``: JSON-able counters; ``state``: name -> state dict (tensors and plain values).
    With ``chunks`` (a writer for ``path``'s folder's ``buffer/``), the rows of ``storage``
    (the buffer's, whose ``state_dict()`` is ``state["buffer"]``) go to chunk files, only those
    written since the writer's last checkpoint, and the header saves their manifest instead.
    Raises CheckpointWriteError, leaving the previous checkpoint as it was, if a write fails."""
    path = Path(path)
    try:
        if chunks is not None:
            state = {**state, "buffer": {**state["buffer"], "storage": chunks.write(storage)}}
        payload = {"format": FORMAT, "config_json": config.model_dump_json(), "meta_json": json.dumps(meta), **state}
        with atomic_write(path) as f:
            torch.save(payload, f)
    except (OSError, RuntimeError) as exc:  # torch reports short writes as RuntimeError
        if chunks is not None:
            chunks.discard_pending()
        raise _write_failed(path, exc) from None
    if chunks is not None and chunks.committed(keep=_named_by_other_headers(path)):
        for crashed in path.parent.glob(f".{path.name}.*.tmp"):  # a header a crash left half-written
            crashed.unlink(missing_ok=True)


def _named_by_other_headers(path: Path) -> set[str]:
    """Chunk files the checkpoints set aside beside ``path`` (``latest.pt.*``) name: kept."""
    named = set()
    for other in path.parent.glob(path.name + "?*"):
        try:
            named |= set(torch.load(other, map_location="cpu", weights_only=True, mmap=True)
                         ["buffer"]["storage"]["chunks"])
        except Exception:  # not a chunked checkpoint, or damaged: it names nothing
            continue
    return named


def load_checkpoint(path: Path, buffer: bool = True) -> tuple[RunConfig, dict[str, Any], dict[str, Any]]:
    """Returns (config, meta, state); ``state["buffer"]`` is the buffer's ``state_dict()``, read
    from its chunk files (``buffer=False``: left out), and ``state[BUFFER_FILES]`` says which.
    Raises CheckpointError for anything unexpected."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated zip, pickle payload refused by weights_only, ...
        raise CheckpointError(f"{path} is damaged or not a ddpg-tui checkpoint: {exc}".splitlines()[0]) from None
    if not isinstance(payload, dict) or payload.get("format") not in (FORMAT, INLINE_FORMAT):
        raise CheckpointError(f"{path} is not a {FORMAT} file")
    try:
        config = stored_config(payload.pop("config_json"))
        meta = json.loads(payload.pop("meta_json"))
    except Exception as exc:
        raise CheckpointError(f"{path}: unreadable metadata: {exc}".splitlines()[0]) from None
    if payload.pop("format") == FORMAT:
        if buffer:
            _read_chunks(path, payload)
        else:
            payload.pop("buffer", None)
    return config, meta, payload


def _read_chunks(path: Path, payload: dict[str, Any]) -> None:
    """Put the storage the manifest in ``payload["buffer"]`` names back in its place."""
    folder = path.parent / buffer_chunks.FOLDER
    try:
        buffer = payload["buffer"]
        sizes = [buffer[k] for k in ("capacity", "obs_dim", "act_dim")]
        if not all(type(v) is int and 1 <= v <= 2**40 for v in sizes):
            raise ValueError(f"buffer sizes must be positive ints, got {sizes}")
        manifest = buffer["storage"]
        buffer["storage"] = buffer_chunks.read(folder, manifest, *sizes)
    except (KeyError, TypeError, ValueError, MemoryError) as exc:
        raise CheckpointError(f"{path}: damaged buffer: {exc}".splitlines()[0]) from None
    payload[BUFFER_FILES] = {"folder": str(folder), "manifest": manifest}


def checkpoint_position(path: Path) -> tuple[int, int]:
    """(step, episode) a checkpoint resumes from, without reading its tensors (memory-mapped).
    Raises CheckpointError for a damaged file."""
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
        meta = json.loads(payload["meta_json"])
        return int(meta["step"]), int(meta["episode"])
    except Exception as exc:
        raise CheckpointError(f"{path} is damaged or not a ddpg-tui checkpoint: {exc}".splitlines()[0]) from None


def checkpoint_actor(path: Path) -> tuple[Actor, RunConfig]:
    """A checkpoint's actor (eval mode) and its run's config, to render it; to act with a
    trained policy anywhere, ``ddpg.load_policy`` reads its policy or exported file."""
    config, meta, state = load_checkpoint(path, buffer=False)
    actor = Actor(meta["obs_dim"], meta["act_dim"], config.agent.hidden, config.agent.batch_norm)
    try:
        actor.load_state_dict(state["actor"])
    except (KeyError, RuntimeError) as exc:
        raise CheckpointError(f"{path}: actor weights do not fit the config: {exc}".splitlines()[0]) from None
    return actor.eval(), config
