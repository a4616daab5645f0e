"""Checkpoints: one torch file of tensors and plain values, never a pickle of objects.

Saved with ``torch.save`` and loaded with ``torch.load(weights_only=True)``, which refuses
anything but tensors, numbers, strings and containers of them, so a tampered file cannot
run code. Writes are atomic: temp file, fsync, ``os.replace``, fsync of the folder.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import torch

from ddpg.atomic import atomic_write
from ddpg.config import RunConfig, stored_config
from ddpg.networks import Actor

FORMAT = "ddpg-tui-checkpoint/1"
LATEST = "latest.pt"


class CheckpointError(Exception):
    """A checkpoint that is missing, damaged or not ours; the message is for the user."""


class CheckpointWriteError(OSError):
    """A checkpoint could not be written (full disk, quota, file size limit); the previous
    checkpoint is untouched."""


def atomic_torch_save(payload: dict[str, Any], path: Path) -> None:
    try:
        with atomic_write(path) as f:
            torch.save(payload, f)
    except (OSError, RuntimeError) as exc:  # torch reports short writes as RuntimeError
        free = shutil.disk_usage(path.parent).free
        raise CheckpointWriteError(
            f"cannot write checkpoint {path} ({free:,} bytes free on its disk; the previous "
            f"checkpoint is kept): {str(exc).splitlines()[0]}"
        ) from None


def save_checkpoint(path: Path, config: RunConfig, meta: dict[str, Any], state: dict[str, Any]) -> None:
    """``meta``: JSON-able counters; ``state``: name -> state dict (tensors and plain values)."""
    atomic_torch_save(
        {"format": FORMAT, "config_json": config.model_dump_json(), "meta_json": json.dumps(meta), **state},
        path,
    )


def load_checkpoint(path: Path) -> tuple[RunConfig, dict[str, Any], dict[str, Any]]:
    """Returns (config, meta, state). Raises CheckpointError for anything unexpected."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated zip, pickle payload refused by weights_only, ...
        raise CheckpointError(f"{path} is damaged or not a ddpg-tui checkpoint: {exc}".splitlines()[0]) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a {FORMAT} file")
    try:
        config = stored_config(payload.pop("config_json"))
        meta = json.loads(payload.pop("meta_json"))
    except Exception as exc:
        raise CheckpointError(f"{path}: unreadable metadata: {exc}".splitlines()[0]) from None
    payload.pop("format")
    return config, meta, payload


def checkpoint_position(path: Path) -> tuple[int, int]:
    """(step, episode) a checkpoint resumes from, without reading its tensors (memory-mapped).
    Raises CheckpointError for a damaged file."""
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
        meta = json.loads(payload["meta_json"])
        return int(meta["step"]), int(meta["episode"])
    except Exception as exc:
        raise CheckpointError(f"{path} is damaged or not a ddpg-tui checkpoint: {exc}".splitlines()[0]) from None


def load_policy(path: Path) -> tuple[Actor, RunConfig]:
    """The trained actor (eval mode) and the run's config, e.g. to render the policy."""
    config, meta, state = load_checkpoint(path)
    actor = Actor(meta["obs_dim"], meta["act_dim"], config.agent.hidden, config.agent.batch_norm)
    try:
        actor.load_state_dict(state["actor"])
    except (KeyError, RuntimeError) as exc:
        raise CheckpointError(f"{path}: actor weights do not fit the config: {exc}".splitlines()[0]) from None
    return actor.eval(), config
