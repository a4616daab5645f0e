"""The configure form's values, made into a RunConfig by the CLI's own ``build_config``.

The form edits a *base* (a preset's TOML data, or the config of the run it was opened
from); every field the user sets is an override on top of it, as a flag is on the CLI.
A strategy's parameter fields are the parameters it declares with a form label
(``StrategyModel.parameters``).
Errors come back per form field, worded by ``describe_errors``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ddpg import strategies
from ddpg.checkpoints.atomic import atomic_write
from ddpg.configuration.builder import build_config
from ddpg.configuration.models import RunConfig
from ddpg.configuration.presets import (PresetError, config_to_toml, describe_errors, field_overrides, parse_set,
                                        parse_value)

BUDGET_KINDS = ("steps", "episodes")

# Which form field shows an error at a config path (longest prefix wins; a strategy parameter's
# field shows buffer.strategy.<name>); the rest go to "extra".
_ERROR_FIELDS = {
    "env": "env", "env.id": "env",
    "buffer.strategy": "strategy", "buffer.strategy.kind": "strategy",
    "buffer.size": "buffer_size",
    "train": "budget", "train.steps": "budget", "train.episodes": "budget",
    "train.seed": "seed",
}
# An assignment in the "extra" field starts where a dotted.name= begins.
_ASSIGNMENT_START = re.compile(r"\s+(?=[A-Za-z_][\w.]*\s*=)")


@dataclass(frozen=True)
class ParamField:
    """A strategy parameter as the form shows it: from the strategy's model."""

    name: str
    label: str
    hint: str
    default: str


def strategy_fields(kind: str) -> list[ParamField]:
    """The form fields of strategy ``kind`` (none for an unknown kind)."""
    if kind not in strategies.kinds():
        return []
    return [ParamField(p.name, p.form_label, p.help, _text(p.default))
            for p in strategies.get(kind).parameters() if p.form_label is not None]


def param_names() -> list[str]:
    """Every registered strategy's form fields, each name once, in registry order."""
    return list(dict.fromkeys(f.name for kind in strategies.kinds() for f in strategy_fields(kind)))


def _text(value: Any) -> str:
    if value is None:
        return ""
    return f"{value:g}" if isinstance(value, float) else str(value)


@dataclass(frozen=True)
class FormValues:
    """What the form's inputs hold, as the user typed it (strings; empty means unset).
    ``params``: the selected strategy's parameter fields, by name."""

    env: str = ""
    strategy: str = strategies.DEFAULT_KIND
    params: dict[str, str] = field(default_factory=dict)
    buffer_size: str = ""
    budget_kind: str = "steps"
    budget: str = ""
    seed: str = ""
    extra: str = ""

    def with_(self, **changes: str) -> "FormValues":
        """Change fields by name; a name that is no plain field is a strategy parameter."""
        plain = {f.name for f in fields(self)} - {"params"}
        params = {**self.params, **{k: v for k, v in changes.items() if k not in plain}}
        return replace(self, params=params, **{k: v for k, v in changes.items() if k in plain})


@dataclass
class FormResult:
    config: RunConfig | None
    errors: dict[str, list[str]] = field(default_factory=dict)

    @property
    def valid(self) -> bool:
        return self.config is not None and not self.errors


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
        params={f.name: _text(getattr(s, f.name)) for f in strategy_fields(s.kind)},
        buffer_size=str(config.buffer.size),
        budget_kind="steps" if t.steps is not None else "episodes",
        budget=str(t.steps if t.steps is not None else t.episodes),
        seed=str(t.seed),
    )


def _field_for(path: str) -> str:
    names = {**_ERROR_FIELDS, **{f"buffer.strategy.{name}": name for name in param_names()}}
    parts = path.split(".")
    for end in range(len(parts), 0, -1):
        name = names.get(".".join(parts[:end]))
        if name:
            return name
    return "extra"


def overrides(values: FormValues) -> tuple[list[dict[str, Any]], dict[str, list[str]]]:
    """The overrides the fields stand for (values read as ``--set`` reads them), and the
    errors of fields that do not even parse."""
    def typed(text: str) -> Any:
        return parse_value(text) if text.strip() else None

    params = {p.name: parse_value(values.params[p.name])
              for p in strategy_fields(values.strategy) if values.params.get(p.name, "").strip()}
    out = [field_overrides(env=values.env.strip() or None,  # an id is text, never a literal
                           strategy_params=params, buffer_size=typed(values.buffer_size),
                           budget=(values.budget_kind, typed(values.budget)), seed=typed(values.seed))]
    errors: dict[str, list[str]] = {}
    for assignment in split_assignments(values.extra):
        try:
            out.append(parse_set(assignment))
        except PresetError as exc:
            errors.setdefault("extra", []).append(str(exc).removeprefix("--set "))
    return out, errors


def validate(base: dict[str, Any], values: FormValues) -> FormResult:
    """The config the form describes, or the model's messages keyed by form field."""
    items, errors = overrides(values)
    known = values.strategy in strategies.kinds()
    if not known:
        errors.setdefault("strategy", []).append(f"unknown strategy {values.strategy!r}")
    try:
        config = build_config(base, *items, strategy_kind=values.strategy if known else None)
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
