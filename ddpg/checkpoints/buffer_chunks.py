"""The replay storage of a run's checkpoints as chunk files, rewritten only where it changed.

A full buffer of 10^7 BipedalWalker transitions is 2.2 GB; writing all of it every 10
episodes would take a large share of training (docs/reliability.md). So the storage's rows
live beside the checkpoint in ``buffer/``: chunk ``j`` holds slots ``[j K, (j + 1) K)`` (K =
CHUNK_SLOTS, fewer in the last chunk while the ring fills) as one float32 ``.npy`` array,
columns ``obs | action | reward | next_obs | terminated``. A checkpoint writes new files only
for the chunks with slots written since the previous checkpoint (the ring writes slots in
order, so those are one range), and the checkpoint header lists the file of every chunk.

Crash safety: chunk files are never changed. Each is written under a new random name
(temp file, fsync, rename, fsync of the folder) before the header that names it replaces the
previous header atomically, and a file goes only once no header names it. So a crash at any
moment leaves the previous header and every file it names. Files a crash left unnamed go at
the next checkpoint.

Loading is ``np.load(allow_pickle=False)``: a chunk holds numbers only; names are checked
against NAME so a tampered header cannot point outside the folder.
"""

from __future__ import annotations

import math
import re
import secrets
from pathlib import Path

import numpy as np
import torch

from ddpg.buffers.state_checks import check, check_keys, integer
from ddpg.buffers.storage import COLUMNS, RingStorage
from ddpg.checkpoints.atomic import atomic_write

FOLDER = "buffer"
CHUNK_SLOTS = 65_536  # 14 MB of BipedalWalker rows: the most a checkpoint rewrites beyond new rows, per end of the range
NAME = re.compile(r"[0-9]{5}-[0-9a-f]{12}\.npy")
_KEYS = ("size", "cursor", "chunk_slots", "chunks")
_WHERE = "buffer state['storage']"


def _widths(obs_dim: int, act_dim: int) -> dict[str, int | None]:
    """Each column's width in a chunk's rows; None: a one-dimensional column."""
    return dict(zip(COLUMNS, (obs_dim, act_dim, None, obs_dim, None)))


def _touched_chunks(start: int, count: int, capacity: int, k: int) -> set[int]:
    """Chunks holding the ``count`` ring slots written from ``start`` on (wrapping)."""
    if count >= capacity:
        return set(range(math.ceil(capacity / k)))
    end = start + count
    if end <= capacity:
        return set(range(start // k, (end - 1) // k + 1)) if count else set()
    return set(range(start // k, (capacity - 1) // k + 1)) | set(range(0, (end - capacity - 1) // k + 1))


class ChunkWriter:
    """Writes one run's storage into ``folder`` (its checkpoint folder's ``buffer/``),
    remembering what the last committed header names, so the next checkpoint rewrites only
    the chunks written since."""

    def __init__(self, folder: Path, chunk_slots: int | None = None) -> None:
        self.folder = Path(folder)
        self.chunk_slots = CHUNK_SLOTS if chunk_slots is None else chunk_slots
        self._committed: list[str] | None = None  # the files the last header names, by chunk
        self._storage: RingStorage | None = None  # the storage they hold, as of ``_writes``
        self._writes = 0
        self._pending: tuple[list[str], RingStorage, int] | None = None
        self._swept = False

    def adopt(self, manifest: dict, storage: RingStorage) -> None:
        """``storage`` was just loaded from ``manifest``'s files in this folder."""
        if manifest["chunk_slots"] == self.chunk_slots:
            self._committed, self._storage, self._writes = list(manifest["chunks"]), storage, storage.writes

    def write(self, storage: RingStorage) -> dict:
        """Write the chunks changed since the last commit; return the manifest the header
        saves in place of the storage's columns. Call ``committed()`` once it is saved."""
        k, n, capacity = self.chunk_slots, storage.size, storage.capacity
        chunks = math.ceil(n / k)
        known = self._committed is not None and self._storage is storage and len(self._committed) <= chunks
        if known:
            count = storage.writes - self._writes
            dirty = _touched_chunks((storage.cursor - count) % capacity, count, capacity, k)
            names = self._committed + [""] * (chunks - len(self._committed))
        else:
            dirty, names = set(range(chunks)), [""] * chunks
        self.discard_pending()
        self._pending = (names, storage, storage.writes)  # names fill in as written: a failure discards them
        self.folder.mkdir(parents=True, exist_ok=True)
        for j in sorted(dirty):
            rows = slice(j * k, min((j + 1) * k, n))
            packed = np.concatenate([getattr(storage, c)[rows].reshape(rows.stop - rows.start, -1)
                                     for c in COLUMNS], axis=1)
            names[j] = f"{j:05d}-{secrets.token_hex(6)}.npy"
            with atomic_write(self.folder / names[j]) as f:
                np.save(f, packed, allow_pickle=False)
        return {"size": n, "cursor": storage.cursor, "chunk_slots": k, "chunks": list(names)}

    def discard_pending(self) -> None:
        """Remove the files of a write() whose header was never saved (a failed checkpoint)."""
        if self._pending is not None:
            for name in set(self._pending[0]) - set(self._committed or ()) - {""}:
                (self.folder / name).unlink(missing_ok=True)
            self._pending = None

    def committed(self, keep: set[str] = frozenset()) -> bool:
        """The header naming the last ``write()`` is saved: remove the files no header names
        any more (on the first commit, every unnamed file in the folder but ``keep``'s, what
        a crash may have left). Returns whether this was that first commit."""
        names, storage, writes = self._pending
        previous = set(self._committed or ())
        self._committed, self._storage, self._writes, self._pending = names, storage, writes, None
        named = set(names) | set(keep)
        stale, first = previous - named, not self._swept
        if first:
            stale |= {p.name for p in self.folder.iterdir() if p.is_file()} - named
            self._swept = True
        for name in stale:
            (self.folder / name).unlink(missing_ok=True)
        return first


def read(folder: Path, manifest, capacity: int, obs_dim: int, act_dim: int) -> dict:
    """The storage ``state_dict()`` a manifest's chunk files in ``folder`` hold (columns as
    views of one array) for a buffer of these sizes. Raises ValueError for a manifest or a
    file that does not fit."""
    check_keys(manifest, _KEYS, _WHERE)
    n = integer(manifest, "size", _WHERE, 0, capacity)
    cursor = integer(manifest, "cursor", _WHERE, 0, capacity - 1)
    k = integer(manifest, "chunk_slots", _WHERE, 1, 2**40)
    names = manifest["chunks"]
    check(isinstance(names, list) and len(names) == math.ceil(n / k)
          and all(isinstance(s, str) and NAME.fullmatch(s) for s in names),
          _WHERE, f"chunks must be {math.ceil(n / k)} file names like 00000-0123456789ab.npy")
    widths = _widths(obs_dim, act_dim)
    packed = np.empty((n, sum(w or 1 for w in widths.values())), dtype=np.float32)
    for j, name in enumerate(names):
        rows = min(k, n - j * k)
        try:
            chunk = np.load(Path(folder) / name, allow_pickle=False, mmap_mode="r")
        except (OSError, ValueError, EOFError) as exc:
            raise ValueError(f"{_WHERE}: chunk file {name}: {exc}".splitlines()[0]) from None
        check(chunk.dtype == np.float32 and chunk.shape == (rows, packed.shape[1]), _WHERE,
              f"chunk file {name} holds a {chunk.dtype} array of shape {chunk.shape}, "
              f"not float32 ({rows}, {packed.shape[1]})")
        packed[j * k: j * k + rows] = chunk
    columns, at = {}, 0
    for name, width in widths.items():
        view = packed[:, at: at + (width or 1)]
        columns[name] = torch.from_numpy(view if width else view[:, 0])
        at += width or 1
    return {**columns, "size": n, "cursor": cursor}
