"""The configure form's values, made into a RunConfig by the CLI's own ``build_config``.

The form edits a *base* (a preset's TOML data, or the config of the run it was opened
from); every field the user sets is an override on top of it, as a flag is on the CLI.
A strategy's parameter fields are the parameters it declares with a form label
(``StrategyModel.parameters``); an algorithm's are the ``agent`` fields only it reads
(``ddpg.configuration.models.READ_ONLY_BY``).
Errors come back per form field, worded by ``describe_errors``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, get_args

from pydantic import ValidationError

from ddpg import strategies
from ddpg.checkpoints.atomic import atomic_write
from ddpg.configuration.builder import build_config
from ddpg.configuration.models import READ_ONLY_BY, AgentConfig, RunConfig
from ddpg.configuration.presets import (PresetError, config_to_toml, describe_errors, field_overrides, parse_set,
                                        parse_value)

BUDGET_KINDS = ("steps", "episodes")
ALGORITHMS = get_args(AgentConfig.model_fields["algorithm"].annotation)
DEFAULT_ALGORITHM = AgentConfig.model_fields["algorithm"].default
# The form's labels of the agent fields that only one algorithm reads (READ_ONLY_BY says
# which); hints and defaults are the model's.
ALGORITHM_FIELD_LABELS = {"policy_noise": "Policy noise", "noise_clip": "Noise clip", "policy_delay": "Policy delay"}

# Which form field shows an error at a config path (longest prefix wins; a strategy parameter's
# field shows buffer.strategy.<name>, the selected algorithm's fields agent.<name>); the rest go
# to "extra".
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
    """A strategy's or an algorithm's parameter as the form shows it: from its model."""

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


def algorithm_fields(algorithm: str) -> list[ParamField]:
    """The form fields of ``algorithm`` (none for ddpg, or an unknown one)."""
    declared = AgentConfig.model_fields
    return [ParamField(name, label, (declared[name].description or "").removeprefix(f"{algorithm}: "),
                       _text(declared[name].default))
            for name, label in ALGORITHM_FIELD_LABELS.items() if READ_ONLY_BY.get(name) == algorithm]


def algorithm_param_names() -> list[str]:
    """Every algorithm's form fields, each name once."""
    return list(dict.fromkeys(f.name for algorithm in ALGORITHMS for f in algorithm_fields(algorithm)))


def _text(value: Any) -> str:
    if value is None:
        return ""
    return f"{value:g}" if isinstance(value, float) else str(value)


@dataclass(frozen=True)
class FormValues:
    """What the form's inputs hold, as the user typed it (strings; empty means unset).
    ``params``: the selected strategy's parameter fields, by name; ``algorithm_params``: the
    selected algorithm's."""

    env: str = ""
    algorithm: str = DEFAULT_ALGORITHM
    algorithm_params: dict[str, str] = field(default_factory=dict)
    strategy: str = strategies.DEFAULT_KIND
    params: dict[str, str] = field(default_factory=dict)
    buffer_size: str = ""
    budget_kind: str = "steps"
    budget: str = ""
    seed: str = ""
    extra: str = ""

    def with_(self, **changes: str) -> "FormValues":
        """Change fields by name; a name that is no plain field is an algorithm's parameter, or
        else a strategy's."""
        plain = {f.name for f in fields(self)} - {"params", "algorithm_params"}
        of_algorithm = set(algorithm_param_names())
        algorithm_params = {**self.algorithm_params, **{k: v for k, v in changes.items() if k in of_algorithm}}
        params = {**self.params, **{k: v for k, v in changes.items() if k not in plain | of_algorithm}}
        return replace(self, params=params, algorithm_params=algorithm_params,
                       **{k: v for k, v in changes.items() if k in plain})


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
    """The form filled from ``config``; every algorithm's fields hold the config's values, so a
    switch to td3 shows what the run would train with."""
    s = config.buffer.strategy
    t = config.train
    return FormValues(
        env=config.env.id,
        algorithm=config.agent.algorithm,
        algorithm_params={name: _text(getattr(config.agent, name)) for name in algorithm_param_names()},
        strategy=s.kind,
        params={f.name: _text(getattr(s, f.name)) for f in strategy_fields(s.kind)},
        buffer_size=str(config.buffer.size),
        budget_kind="steps" if t.steps is not None else "episodes",
        budget=str(t.steps if t.steps is not None else t.episodes),
        seed=str(t.seed),
    )


def _field_for(path: str, algorithm: str) -> str:
    """The form field that shows an error at ``path``; a hidden field (another algorithm's)
    shows none, so its errors go to "extra"."""
    names = {**_ERROR_FIELDS, **{f"buffer.strategy.{name}": name for name in param_names()},
             **{f"agent.{f.name}": f.name for f in algorithm_fields(algorithm)}}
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
    algorithm_params = {p.name: parse_value(values.algorithm_params[p.name])
                        for p in algorithm_fields(values.algorithm) if values.algorithm_params.get(p.name, "").strip()}
    out = [field_overrides(env=values.env.strip() or None,  # an id is text, never a literal
                           algorithm=values.algorithm, algorithm_params=algorithm_params,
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
            errors.setdefault(_field_for(path, values.algorithm), []).append(line)
        return FormResult(None, errors)
    return FormResult(None if errors else config, errors)


def save_preset(config: RunConfig, path: Path) -> Path:
    """Write atomically, so a preset file is never left half written."""
    path = path.expanduser()
    with atomic_write(path, "w", encoding="utf-8") as out:
        out.write(config_to_toml(config))
    return path
