"""A run's policies in files of their own, beside its checkpoint: ``best_policy.pt`` (the actor
of the best periodic evaluation so far) and ``final_policy.pt`` (the actor at the run's end).

Each holds the actor's weights and what acting needs beside them: its shape, the action
bounds it is scaled into, the env, and the step and evaluation score it was saved at. Saved
with ``torch.save`` and read with ``torch.load(weights_only=True)``; written atomically, so a
kill at any moment leaves the previous file whole.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch

from ddpg.algorithm.networks import Actor
from ddpg.checkpoints.atomic import atomic_write
from ddpg.checkpoints.names import BEST, FINAL, POLICIES, CheckpointError  # noqa: F401  (with the functions)

FORMAT = "ddpg-tui-policy/1"


@dataclass(frozen=True)
class PolicyInfo:
    """What a policy file says of its actor, beside the weights."""

    env_id: str
    obs_dim: int
    act_dim: int
    hidden: list[int]
    batch_norm: bool
    action_low: list[float]  # the env's action bounds: the actor's [-1, 1] maps onto them
    action_high: list[float]
    step: int  # the env step it was saved at
    episode: int
    score: float | None  # the periodic evaluation's mean return that chose it (best), or None
    run_id: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def save_policy(path: Path, actor_state: dict[str, torch.Tensor], info: PolicyInfo) -> None:
    """Write the actor's weights and ``info`` atomically to ``path``."""
    payload = {"format": FORMAT, "info_json": json.dumps(asdict(info)),
               "actor": {k: v.detach().cpu() for k, v in actor_state.items()}}
    with atomic_write(Path(path)) as f:
        torch.save(payload, f)


def read_policy(path: Path) -> tuple[dict[str, torch.Tensor], PolicyInfo]:
    """The weights and info of a policy file; CheckpointError for one that is missing,
    damaged or not a policy file."""
    path = Path(path)
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
        if payload.get("format") != FORMAT:
            raise CheckpointError(f"{path}: not a ddpg-tui policy file")
        return payload["actor"], PolicyInfo(**json.loads(payload["info_json"]))
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no such policy file") from None
    except CheckpointError:
        raise
    except Exception as exc:  # torch raises a variety of errors for a damaged file
        raise CheckpointError(f"{path}: cannot read the policy: {str(exc).splitlines()[0]}") from None


def policy_actor(path: Path) -> tuple[Actor, PolicyInfo]:
    """The actor of a policy file, in eval mode, with its info."""
    state, info = read_policy(path)
    try:
        return actor_from(state, info), info
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: the weights do not fit the recorded shape: {exc}".splitlines()[0]) from None


def actor_from(state: dict[str, torch.Tensor], info: PolicyInfo) -> Actor:
    """An actor of ``info``'s shape holding ``state``, in eval mode."""
    actor = Actor(info.obs_dim, info.act_dim, info.hidden, info.batch_norm)
    actor.load_state_dict(state)
    return actor.eval()
