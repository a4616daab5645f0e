"""The one way to a RunConfig: layers of settings, each over the ones before it, then validation.

Run, sweep, tune, the dashboard's form and ``presets`` all build their configurations here,
so a field set at a later layer always wins, and a budget set at a later layer replaces the
other budget set earlier (``train.steps`` replaces ``train.episodes``, and the other way
round). A resumed run is no new resolution: it continues the config its run stored.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

from ddpg import strategies
from ddpg.configuration.models import RunConfig
from ddpg.configuration.presets import PresetError, deep_merge, load_preset, preset_names

# Lowest first; docs/configuration.md prints this table (ddpg.configuration.reference_page).
LAYERS = (
    ("defaults", "each field's default (the tables below)"),
    ("preset", "`--preset NAME` or a preset file; a grid's or a space's `base`; the form's preset or the run "
               "it opened"),
    ("grid/space `[set]`", "a grid's or a space's `[set]` table, then the grid's axis values or the trial's "
                           "sampled values"),
    ("flags", "`--env`, `--algorithm`, `--strategy` and its parameters' flags, `--buffer-size`, "
              "`--episodes`/`--steps`, `--seed`, `--device`; the form's fields"),
    ("`--set`", "each `--set FIELD=VALUE`, in the order given; the form's extra field"),
)
_BUDGETS = {"steps": "episodes", "episodes": "steps"}


def build_config(
    preset: str | Mapping[str, Any] | None = None,
    *overrides: Mapping[str, Any],
    assignments: Iterable[tuple[str, Any]] = (),
    strategy_kind: str | None = None,
    description: str | None = None,
) -> RunConfig:
    """Defaults <- ``preset`` <- each (dotted field, value) of ``assignments`` (a grid's
    ``[set]`` and axis values, a trial's values) <- ``strategy_kind`` <- each override in turn
    (flags, then ``--set``), then validation: raises ValidationError, or PresetError for a
    preset that cannot be read.

    ``preset``: a preset's name or path, or data read already. A ``strategy_kind`` other than
    the one so far starts that strategy from its own defaults, so parameters of another kind
    (``x`` for a softmax run) do not leak in. ``description`` replaces the preset's.
    """
    data = dict(preset) if isinstance(preset, Mapping) else (load_preset(preset) if preset else {})
    for dotted, value in assignments:
        data = assign(data, dotted, value)
    if strategy_kind is not None:
        data = _with_strategy(data, strategy_kind)
    for override in overrides:
        data = merge_layer(data, override)
    if description is not None:
        data = {**data, "description": description}
    return RunConfig.model_validate(data)


def merge_layer(data: Mapping[str, Any], layer: Mapping[str, Any]) -> dict[str, Any]:
    """``layer`` (nested tables) merged over ``data``; a budget it sets replaces the other."""
    train = layer.get("train")
    if isinstance(train, Mapping):
        for budget, other in _BUDGETS.items():
            if train.get(budget) is not None and other not in train:
                data = _set(data, ("train", other), None)
    return deep_merge(dict(data), dict(layer))


def assign(data: Mapping[str, Any], dotted: str, value: Any) -> dict[str, Any]:
    """A copy of ``data`` with the field at ``dotted`` replaced (not merged) by ``value``; a
    budget it sets replaces the other."""
    keys = tuple(dotted.split("."))
    if len(keys) == 2 and keys[0] == "train" and keys[1] in _BUDGETS and value is not None:
        data = _set(data, ("train", _BUDGETS[keys[1]]), None)
    return _set(data, keys, value)


def _set(data: Mapping[str, Any], keys: tuple[str, ...], value: Any) -> dict[str, Any]:
    out = dict(data)
    head, rest = keys[0], keys[1:]
    if rest:
        inner = out.get(head)
        out[head] = _set(inner if isinstance(inner, Mapping) else {}, rest, value)
    else:
        out[head] = value
    return out


def _with_strategy(data: dict[str, Any], kind: str) -> dict[str, Any]:
    buffer = dict(data.get("buffer") or {})
    current = buffer.get("strategy") if isinstance(buffer.get("strategy"), Mapping) else {}
    same = current.get("kind", strategies.DEFAULT_KIND) == kind
    buffer["strategy"] = {**current, "kind": kind} if same else {"kind": kind}
    return {**data, "buffer": buffer}


@dataclass(frozen=True)
class PresetInfo:
    name: str
    config: RunConfig | None
    error: str | None = None


def list_presets() -> list[PresetInfo]:
    """Every shipped preset, resolved over the defaults, or why it does not resolve."""
    infos = []
    for name in preset_names():
        try:
            infos.append(PresetInfo(name, build_config(name)))
        except (PresetError, ValidationError) as exc:
            infos.append(PresetInfo(name, None, str(exc).splitlines()[0]))
    return infos
