"""The configure form's values, validated by the same pydantic model the CLI uses.

The form edits a *base* (a preset's TOML data, or the config of the run it was opened
from); every field the user sets is an override on top of it, as a flag is on the CLI.
Errors come back per form field, worded by ``describe_errors``.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ddpg.config import RunConfig, SoftmaxStrategy, StratifiedStrategy
from ddpg.atomic import atomic_write
from ddpg.presets import PresetError, config_to_toml, deep_merge, describe_errors, parse_set

# Form fields per strategy; the rest (window, per's alpha and beta0) go through "More" (--set).
STRATEGY_PARAMS = {"uniform": (), "softmax": ("beta",), "stratified": ("x", "ratio"), "per": ()}
BUDGET_KINDS = ("steps", "episodes")

# Which form field shows an error at a config path (longest prefix wins); the rest go to "extra".
_ERROR_FIELDS = {
    "env": "env", "env.id": "env",
    "buffer.strategy": "strategy", "buffer.strategy.kind": "strategy",
    "buffer.strategy.beta": "beta", "buffer.strategy.x": "x", "buffer.strategy.ratio": "ratio",
    "buffer.size": "buffer_size",
    "train": "budget", "train.steps": "budget", "train.episodes": "budget",
    "train.seed": "seed",
}
# An assignment in the "extra" field starts where a dotted.name= begins.
_ASSIGNMENT_START = re.compile(r"\s+(?=[A-Za-z_][\w.]*\s*=)")


@dataclass(frozen=True)
class FormValues:
    """What the form's inputs hold, as the user typed it (strings; empty means unset)."""

    env: str = ""
    strategy: str = "uniform"
    beta: str = ""
    x: str = ""
    ratio: str = ""
    buffer_size: str = ""
    budget_kind: str = "steps"
    budget: str = ""
    seed: str = ""
    extra: str = ""

    def with_(self, **changes: str) -> "FormValues":
        return replace(self, **changes)


@dataclass
class FormResult:
    config: RunConfig | None
    errors: dict[str, list[str]] = field(default_factory=dict)

    @property
    def valid(self) -> bool:
        return self.config is not None and not self.errors


def _literal(raw: str) -> Any:
    """``1_000``, ``0.5``, ``1e6``, ``nan`` as TOML reads them; anything else as the text itself,
    so the model's message names what was typed."""
    try:
        return tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        return raw.strip()


def split_assignments(text: str) -> list[str]:
    """``agent.hidden=[64, 64] agent.tau=0.01`` -> the two assignments."""
    text = text.strip()
    return [part for part in _ASSIGNMENT_START.split(text) if part.strip()] if text else []


def values_from_config(config: RunConfig) -> FormValues:
    s = config.buffer.strategy
    t = config.train
    return FormValues(
        env=config.env.id,
        strategy=s.kind,
        beta=f"{s.beta:g}" if isinstance(s, SoftmaxStrategy) else "",
        x=f"{s.x:g}" if isinstance(s, StratifiedStrategy) else "",
        ratio=f"{s.ratio:g}" if isinstance(s, StratifiedStrategy) else "",
        buffer_size=str(config.buffer.size),
        budget_kind="steps" if t.steps is not None else "episodes",
        budget=str(t.steps if t.steps is not None else t.episodes),
        seed=str(t.seed),
    )


def _with_strategy_kind(base: dict[str, Any], kind: str) -> dict[str, Any]:
    """A strategy other than the base's starts from its own defaults (as on the CLI)."""
    buffer = dict(base.get("buffer") or {})
    current = buffer.get("strategy") if isinstance(buffer.get("strategy"), dict) else {}
    buffer["strategy"] = {**current, "kind": kind} if current.get("kind", "uniform") == kind else {"kind": kind}
    return {**base, "buffer": buffer}


def _field_for(path: str) -> str:
    parts = path.split(".")
    for end in range(len(parts), 0, -1):
        name = _ERROR_FIELDS.get(".".join(parts[:end]))
        if name:
            return name
    return "extra"


def overrides(values: FormValues) -> tuple[list[dict[str, Any]], dict[str, list[str]]]:
    """The overrides the fields stand for, and the errors of fields that do not even parse."""
    out: list[dict[str, Any]] = []
    errors: dict[str, list[str]] = {}
    if values.env.strip():
        out.append({"env": {"id": values.env.strip()}})
    strategy = {name: _literal(getattr(values, name))
                for name in STRATEGY_PARAMS.get(values.strategy, ()) if getattr(values, name).strip()}
    if strategy:
        out.append({"buffer": {"strategy": strategy}})
    if values.buffer_size.strip():
        out.append({"buffer": {"size": _literal(values.buffer_size)}})
    other = "episodes" if values.budget_kind == "steps" else "steps"
    budget = _literal(values.budget) if values.budget.strip() else None
    out.append({"train": {values.budget_kind: budget, other: None}})
    if values.seed.strip():
        out.append({"train": {"seed": _literal(values.seed)}})
    for assignment in split_assignments(values.extra):
        try:
            out.append(parse_set(assignment))
        except PresetError as exc:
            errors.setdefault("extra", []).append(str(exc).removeprefix("--set "))
    return out, errors


def validate(base: dict[str, Any], values: FormValues) -> FormResult:
    """The config the form describes, or the model's messages keyed by form field."""
    data = _with_strategy_kind(base, values.strategy) if values.strategy in STRATEGY_PARAMS else dict(base)
    items, errors = overrides(values)
    if values.strategy not in STRATEGY_PARAMS:
        errors.setdefault("strategy", []).append(f"unknown strategy {values.strategy!r}")
    for item in items:
        data = deep_merge(data, item)
    try:
        config = RunConfig.model_validate(data)
    except ValidationError as exc:
        for line in describe_errors(exc):
            path, _, _message = line.partition(": ")
            errors.setdefault(_field_for(path), []).append(line)
        return FormResult(None, errors)
    return FormResult(None if errors else config, errors)


def save_preset(config: RunConfig, path: Path) -> Path:
    """Write atomically, so a preset file is never left half written."""
    path = path.expanduser()
    with atomic_write(path, "w", encoding="utf-8") as out:
        out.write(config_to_toml(config))
    return path
