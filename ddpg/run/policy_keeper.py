"""A run's best policy, kept as the periodic evaluations find it, and its final one.

The best is the actor of the first periodic evaluation whose mean return beats every one
before it (SB3's ``EvalCallback`` keeps its best model so). It goes to ``best_policy.pt`` as
soon as it is found, and into the run's checkpoint too: a resumed run writes the file again
from its checkpoint, so file and run agree after any kill, and goes on improving it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from ddpg.checkpoints.policy_files import BEST, FINAL, PolicyInfo, save_policy
from ddpg.run.events import Eval, PolicySaved

Describe = Callable[[int, int, "float | None"], PolicyInfo]  # (step, episode, score) -> the file's info


class PolicyKeeper:
    """The best policy so far (in memory, and as a file in ``run_dir`` when there is one)."""

    def __init__(self, run_dir: Path | None, describe: Describe):
        self.run_dir, self.describe = run_dir, describe
        self.best_score: float | None = None
        self.best_step: int | None = None
        self.best_episode: int | None = None
        self.best_actor: dict[str, torch.Tensor] | None = None

    def start_fresh(self) -> None:
        """A run from its first step: policy files an earlier attempt left are not its own."""
        for name in (BEST, FINAL):
            if self.run_dir is not None:
                (self.run_dir / name).unlink(missing_ok=True)

    def offer(self, evaluation: Eval, actor_state: Callable[[], dict[str, torch.Tensor]]) -> PolicySaved | None:
        """Keep the evaluated actor (a copy of its weights, asked for only when it beats the
        best so far); the event when a file was written."""
        score = evaluation.mean_return
        if not math.isfinite(score) or (self.best_score is not None and score <= self.best_score):
            return None
        self.best_score, self.best_step, self.best_episode = score, evaluation.step, evaluation.episode
        self.best_actor = actor_state()
        return self._write(BEST, "best", self.best_actor, evaluation.step, evaluation.episode, score)

    def save_final(self, actor_state: dict[str, torch.Tensor], step: int, episode: int) -> PolicySaved | None:
        return self._write(FINAL, "final", actor_state, step, episode, None)

    def _write(self, name: str, kind: str, actor_state, step: int, episode: int,
               score: float | None) -> PolicySaved | None:
        if self.run_dir is None:
            return None
        path = self.run_dir / name
        save_policy(path, actor_state, self.describe(step, episode, score))
        return PolicySaved(kind, step, episode, score, str(path))

    # -- in the run's checkpoint --------------------------------------------------------
    def state(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """(JSON-able meta, tensors) of the best so far, for the checkpoint."""
        meta = {"best_score": self.best_score, "best_step": self.best_step, "best_episode": self.best_episode}
        return meta, ({} if self.best_actor is None else {"best_actor": self.best_actor})

    def load_state(self, meta: dict[str, Any] | None, tensors: dict[str, Any]) -> None:
        """The best a checkpoint recorded (none for a checkpoint without one); its file is
        written again, and a final policy file, which a run writes only at its end, goes."""
        meta = meta or {}
        self.best_score, self.best_step, self.best_episode = (meta.get("best_score"), meta.get("best_step"),
                                                              meta.get("best_episode"))
        self.best_actor = tensors.get("best_actor") if self.best_score is not None else None
        if self.run_dir is None:
            return
        (self.run_dir / FINAL).unlink(missing_ok=True)
        if self.best_actor is None:
            (self.run_dir / BEST).unlink(missing_ok=True)
        else:
            save_policy(self.run_dir / BEST, self.best_actor,
                        self.describe(self.best_step, self.best_episode, self.best_score))
