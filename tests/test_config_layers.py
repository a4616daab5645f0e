"""The one config builder: each layer over the ones below it (defaults < preset < a grid's or a
space's [set] < flags < --set), a budget at a later layer replacing the other budget, and the
precedence table of docs/configuration.md printed from the same declaration."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from app.cli.configs import flag_overrides, resolve_config
from app.cli.options import StrategyKind
from ddpg.configuration.builder import LAYERS, build_config
from ddpg.configuration.grids import configurations, parse_grid
from ddpg.configuration.models import RunConfig
from ddpg.configuration.presets import parse_set
from ddpg.configuration.reference_page import configuration_markdown
from ddpg.configuration.spaces import check_space, parse_space, space_base, trial_configs

PRESET = "pendulum-uniform"  # train.steps, train.seed and agent.tau as shipped


def _flags(**given):
    params = {k: given.pop(k) for k in ("beta", "x", "ratio") if k in given}
    return flag_overrides(strategy_params=params, **given)


def _grid(set_: dict, axes: list | None = None):
    return parse_grid({"base": PRESET, "seeds": 1, "set": set_,
                       "axes": axes or [{"field": "agent.gamma", "values": [0.9]}]})


def test_a_preset_sets_what_the_defaults_leave(tmp_path: Path):
    preset = tmp_path / "mine.toml"
    preset.write_text("[agent]\ntau = 0.01\n")
    config, defaults = build_config(str(preset)), RunConfig()
    assert config.agent.tau == 0.01 != defaults.agent.tau
    assert config.agent.gamma == defaults.agent.gamma  # what the preset leaves out


def test_a_flag_wins_over_the_preset_and_set_wins_over_the_flag():
    seed_of_preset = build_config(PRESET).train.seed
    flagged = resolve_config(PRESET, None, _flags(seed=seed_of_preset + 3), [])
    assert flagged.train.seed == seed_of_preset + 3
    both = resolve_config(PRESET, None, _flags(seed=seed_of_preset + 3), ["train.seed=41"])
    assert both.train.seed == 41


def test_set_wins_over_the_preset_and_the_later_set_over_the_earlier():
    config = resolve_config(PRESET, None, {}, ["agent.tau=0.02", "agent.tau=0.03"])
    assert config.agent.tau == 0.03


def test_the_strategy_flag_starts_its_own_defaults_and_its_parameter_flags_apply_over_them():
    softmax = StrategyKind("softmax")
    config = resolve_config("pendulum-stratified", softmax, _flags(beta=2.5), [])
    assert config.buffer.strategy.kind == "softmax" and config.buffer.strategy.beta == 2.5
    assert not hasattr(config.buffer.strategy, "x")  # the preset's stratified x did not leak in


def test_a_grid_set_wins_over_its_base_preset_and_flags_and_set_win_over_the_grid():
    (plain,) = configurations(_grid({"agent.tau": 0.02}))
    assert plain.config.agent.tau == 0.02
    (flagged,) = configurations(_grid({"agent.tau": 0.02, "train.seed": 5}),
                                [_flags(seed=9), parse_set("agent.tau=0.04")])
    assert flagged.config.train.seed == 9 and flagged.config.agent.tau == 0.04


def test_an_axis_value_is_assigned_over_the_base():
    (config,) = configurations(_grid({}, [{"field": "agent.tau", "values": [0.07]}]))
    assert config.config.agent.tau == 0.07


def test_a_space_set_wins_over_its_base_and_a_trial_value_and_set_over_that(tmp_path: Path):
    space = parse_space({"base": PRESET, "seeds": 1, "trials": 2, "set": {"agent.tau": 0.02},
                         "params": [{"field": "agent.gamma", "low": 0.9, "high": 0.99}]})
    base = space_base(space)
    (run,) = trial_configs(space, base, [parse_set("agent.critic_lr=0.002")], {"agent.gamma": 0.95}, "t")
    assert (run.config.agent.tau, run.config.agent.gamma, run.config.agent.critic_lr) == (0.02, 0.95, 0.002)
    check_space(space, base, [parse_set("agent.critic_lr=0.002")])


# -- a later budget replaces the other budget ------------------------------------------------------
def test_set_steps_replaces_a_preset_episodes_budget_and_set_episodes_a_steps_budget():
    episodes = build_config(PRESET, {"train": {"episodes": 7, "steps": None}})
    assert (episodes.train.episodes, episodes.train.steps) == (7, None)
    steps = resolve_config({"train": {"episodes": 7}}, None, {}, ["train.steps=3000"])
    assert (steps.train.steps, steps.train.episodes) == (3000, None)
    back = resolve_config(PRESET, None, {}, ["train.episodes=12"])
    assert (back.train.episodes, back.train.steps) == (12, None)


def test_a_flag_budget_replaces_a_grid_set_budget_of_the_other_kind():
    (config,) = configurations(_grid({"train.episodes": 30}), [_flags(steps=4000)])
    assert (config.config.train.steps, config.config.train.episodes) == (4000, None)
    (config,) = configurations(_grid({"train.episodes": 30}))
    assert (config.config.train.episodes, config.config.train.steps) == (30, None)


def test_both_budgets_in_one_layer_are_still_refused():
    with pytest.raises(ValidationError, match="exactly one of train.steps and train.episodes"):
        build_config(PRESET, {"train": {"steps": 100, "episodes": 3}})


# -- the table --------------------------------------------------------------------------------------
def test_the_precedence_table_lists_the_layers_lowest_first():
    page = configuration_markdown()
    rows = [line for line in page.splitlines() if line.startswith("| ") and any(
        line.startswith(f"| {i} | ") for i in range(1, len(LAYERS) + 1))]
    assert [row.split(" | ")[1] for row in rows] == [name for name, _ in LAYERS]
    assert [name for name, _ in LAYERS] == ["defaults", "preset", "grid/space `[set]`", "flags", "`--set`"]
