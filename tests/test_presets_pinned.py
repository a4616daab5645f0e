"""Every shipped preset pins every field that shapes training, so a change of a code default
cannot silently change what a preset (and a result made from it, Figure 1's say) means."""

from __future__ import annotations

from typing import Any

import pytest
from pydantic import BaseModel

from ddpg.configuration.builder import build_config
from ddpg.configuration.grids import grid_names, load_grid, trials
from ddpg.configuration.models import READ_ONLY_BY, RunConfig
from ddpg.configuration.presets import load_preset, preset_names

# Fields that cannot change a run's numbers: how often it logs and checkpoints.
NOT_TRAINING = {"description", "train.log_every", "train.checkpoint_every"}


# Fields whose None is a rule over fields that are pinned, not a value: the update path
# follows agent.batch_norm, PER's beta anneals over the run's budget. Pinning their resolved
# value would break the rule when a flag changes those fields (--set agent.batch_norm=true).
NONE_BY_RULE = {"agent.implementation", "buffer.strategy.beta_steps"}
# Fields only one algorithm reads (agent.algorithm): they shape no run of the other, so a
# preset of the other need not pin them.
READ_BY = {f"agent.{name}": algorithm for name, algorithm in READ_ONLY_BY.items()}
# Fields whose None turns a behaviour off, which TOML (it has no null) cannot write: a preset
# that sets them is pinned, one that leaves them is off.
NONE_MEANS_OFF = {"train.stop_at_return"}


def unpinned(data: dict[str, Any]) -> list[str]:
    """The dotted fields of the config ``data`` resolves to that take their value from a code
    default: every leaf the data does not name. The one budget left None by the other
    (``train.steps`` when ``train.episodes`` is given) counts as set by that rule, as do the
    NONE_BY_RULE fields while they are None."""
    config = build_config(data)
    by_rule = {"train.steps"} if config.train.steps is None else {"train.episodes"}
    by_rule |= {path for path in NONE_BY_RULE | NONE_MEANS_OFF if _value(config, path.split(".")) is None}
    by_rule |= {path for path, algorithm in READ_BY.items() if config.agent.algorithm != algorithm}
    return [path for path in _leaves(config) if path not in NOT_TRAINING | by_rule
            and not _names(data, path.split("."))]


def _value(model: BaseModel, keys: list[str]) -> Any:
    for key in keys:
        model = getattr(model, key, None)
    return model


def _leaves(model: BaseModel, prefix: str = "") -> list[str]:
    out = []
    for name in type(model).model_fields:
        value = getattr(model, name)
        path = f"{prefix}{name}"
        out += _leaves(value, path + ".") if isinstance(value, BaseModel) else [path]
    return out


def _names(data: Any, keys: list[str]) -> bool:
    for key in keys:
        if not isinstance(data, dict) or key not in data:
            return False
        data = data[key]
    return True


@pytest.mark.parametrize("name", preset_names())
def test_shipped_preset_pins_every_training_field(name):
    assert unpinned(load_preset(name)) == []


def test_the_check_finds_a_field_left_to_its_default():
    data = load_preset("fig1-lb-uniform")
    del data["agent"]["tau"], data["agent"]["noise"]["sigma"], data["buffer"]["strategy"]
    assert unpinned(data) == ["agent.tau", "agent.noise.sigma", "buffer.strategy.kind"]
    stratified = load_preset("fig1-lb-strat-xm0.5-sr0.5")
    del stratified["buffer"]["strategy"]["window"]
    assert unpinned(stratified) == ["buffer.strategy.window"]


def test_a_changed_default_leaves_every_preset_as_it_was(monkeypatch):
    """The promise itself: with every default of the agent and train models changed, each
    shipped preset resolves to the same config."""
    before = {name: build_config(name).model_dump() for name in preset_names()}
    for model in {type(RunConfig().agent), type(RunConfig().train), type(RunConfig().agent.noise)}:
        for field_name, field in model.model_fields.items():
            if isinstance(field.default, bool):
                monkeypatch.setattr(field, "default", not field.default)
            elif isinstance(field.default, (int, float)) and field.default:
                monkeypatch.setattr(field, "default", field.default * 2)
        model.model_rebuild(force=True)
    RunConfig.model_rebuild(force=True)
    try:
        assert RunConfig().agent.tau == 0.01  # the changed defaults are in force
        after = {name: build_config(name).model_dump() for name in preset_names()}
    finally:
        monkeypatch.undo()
        for model in (type(RunConfig().agent), type(RunConfig().train), type(RunConfig().agent.noise)):
            model.model_rebuild(force=True)
        RunConfig.model_rebuild(force=True)
    for name in before:
        assert _without_logging(before[name]) == _without_logging(after[name]), name


def _without_logging(dump: dict[str, Any]) -> dict[str, Any]:
    """The dump without what cannot change the run's numbers: logging, and the fields its
    algorithm does not read."""
    train = {k: v for k, v in dump["train"].items() if k not in {"log_every", "checkpoint_every"}}
    unread = {path.split(".")[1] for path, algorithm in READ_BY.items() if dump["agent"]["algorithm"] != algorithm}
    agent = {k: v for k, v in dump["agent"].items() if k not in unread}
    return {**dump, "agent": agent, "train": train}


@pytest.mark.parametrize("grid", grid_names())
def test_every_shipped_grid_starts_from_a_pinned_preset(grid):
    base = load_grid(grid).base
    assert base is not None and unpinned(load_preset(base)) == []
    assert trials(load_grid(grid), seeds=1)
