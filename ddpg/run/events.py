"""Typed events yielded by ``ddpg.run.trainer.train``: the one stream every view and sink reads.

Each event turns into a flat JSON-able dict with ``to_dict()``; ``event`` names its kind.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar


def _json_float(value: float | None) -> float | None:
    """JSON has no inf/nan: they become null."""
    if value is None or not math.isfinite(value):
        return None
    return float(value)


@dataclass(frozen=True, slots=True)
class Event:
    name: ClassVar[str] = "event"

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"event": self.name}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float):
                value = _json_float(value)
            elif isinstance(value, tuple):
                value = [_json_float(v) for v in value]
            out[f.metadata.get("json", f.name)] = value
        return out


@dataclass(frozen=True, slots=True)
class RunStarted(Event):
    name: ClassVar[str] = "run_started"
    env_id: str
    strategy: str
    obs_dim: int
    act_dim: int
    total_steps: int | None
    total_episodes: int | None
    seed: int
    start_step: int = 0  # > 0 when resumed from a checkpoint
    start_episode: int = 0
    # What this machine resolved the run to: product precision, versions (ddpg.run.provenance).
    provenance: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Episode(Event):
    """A training episode ended. ``distance``: how far it carried the body along x, in the
    env's length unit, for envs that report a position (``ddpg.envs.make.EpisodeProgress``)."""

    name: ClassVar[str] = "episode"
    episode: int
    step: int
    return_: float = field(metadata={"json": "return"})
    length: int
    fill: dict[str, int]
    threshold: float | None
    steps_per_second: float
    distance: float | None = None


@dataclass(frozen=True, slots=True)
class Update(Event):
    """Means over the updates since the previous Update event."""

    name: ClassVar[str] = "update"
    step: int
    updates: int
    critic_loss: float
    actor_loss: float
    mean_q: float


@dataclass(frozen=True, slots=True)
class Eval(Event):
    """Noise-free evaluation, with the critic's value estimate beside the observed value.

    ``q_estimate`` is the mean of Q(s, mu(s)) over the ``value_states`` evaluation states
    whose observed value misses at most 1% of its weight (every state of an episode that
    terminated; after a time limit the policy steps on past it, outside the evaluation
    return, until that holds for every state, up to a cap); ``discounted_return`` the mean
    discounted return actually collected from those same states (the paper's
    value-estimate check). With no such state, ``discounted_return`` is NaN and
    ``q_estimate`` the mean over every state visited. ``value_states`` is None for an
    evaluation recorded before it existed.
    """

    name: ClassVar[str] = "eval"
    step: int
    episode: int
    mean_return: float
    std_return: float
    q_estimate: float
    discounted_return: float
    returns: tuple[float, ...]
    value_states: int | None = None


@dataclass(frozen=True, slots=True)
class PolicySaved(Event):
    """A policy file was written at ``path``: ``kind`` "best", after the periodic evaluation
    that beat every earlier one (``score``: its mean return), or "final", at the run's end."""

    name: ClassVar[str] = "policy_saved"
    kind: str
    step: int
    episode: int
    score: float | None
    path: str


@dataclass(frozen=True, slots=True)
class FinalEval(Event):
    """A finished run's ``policy`` ("final" or "best", the one saved at ``step``) scored on
    ``episodes`` noise-free episodes, episode i on env seed ``first_seed + i``, seeds neither
    training nor the periodic evaluations use: the mean, the sample standard deviation, the
    mean's 95% t interval (``low``, ``high``) and each episode's return."""

    name: ClassVar[str] = "final_eval"
    policy: str
    step: int
    episodes: int
    mean_return: float
    std_return: float
    low: float
    high: float
    returns: tuple[float, ...]
    first_seed: int


@dataclass(frozen=True, slots=True)
class Checkpoint(Event):
    """A checkpoint was written atomically at ``path`` (an episode boundary)."""

    name: ClassVar[str] = "checkpoint"
    step: int
    episode: int
    path: str


STOPPED_EARLY = "stopped early"  # how the message of a run that train.stop_at_return ended begins


@dataclass(frozen=True, slots=True)
class Finished(Event):
    """The last event of every run. ``status``: finished, interrupted or failed."""

    name: ClassVar[str] = "finished"
    status: str
    step: int
    episode: int
    message: str | None = None

    def __post_init__(self) -> None:
        if self.status not in ("finished", "interrupted", "failed"):
            raise ValueError(f"unknown run status {self.status!r}")
