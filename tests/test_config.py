import math

import pytest
from pydantic import ValidationError

from ddpg.configuration.builder import build_config
from ddpg.configuration.models import RunConfig
from ddpg.configuration.presets import PresetError, describe_errors, load_preset, parse_set, preset_names
from ddpg.strategies.softmax import SoftmaxStrategy
from ddpg.strategies.stratified import StratifiedStrategy
from ddpg.strategies.uniform import UniformStrategy

REQUIRED = {"pendulum-uniform", "pendulum-softmax", "pendulum-stratified",
            "bipedal-uniform", "bipedal-softmax", "bipedal-stratified"}


def errors_of(*overrides) -> list[str]:
    with pytest.raises(ValidationError) as info:
        build_config(None, *overrides)
    return describe_errors(info.value)


def test_defaults_are_valid_and_learnable_settings():
    c = RunConfig()
    assert c.env.id == "Pendulum-v1"
    assert isinstance(c.buffer.strategy, UniformStrategy)
    assert c.train.steps == 20_000 and c.train.episodes is None
    assert c.agent.target_networks and not c.agent.batch_norm


def test_every_shipped_preset_validates():
    names = preset_names()
    assert REQUIRED <= set(names)
    for name in names:
        build_config(name)


def test_figure1_presets_are_the_reports_twelve_configurations():
    configs = [build_config(n) for n in preset_names() if n.startswith("fig1-")]
    seen = set()
    for c in configs:
        s = c.buffer.strategy
        assert c.env.id == "Pendulum-v1"
        key = (c.buffer.size, s.kind, getattr(s, "beta", None), getattr(s, "x", None), getattr(s, "ratio", None))
        seen.add(key)
    expected = set()
    for size in (10_000, 1_000_000):
        expected |= {(size, "uniform", None, None, None), (size, "softmax", 1.0, None, None)}
        expected |= {(size, "stratified", None, x, r) for x in (-0.5, 0.5) for r in (0.5, 0.7)}
    assert seen == expected and len(configs) == 12


@pytest.mark.parametrize(
    "override, path, rule",
    [
        ({"buffer": {"strategy": {"kind": "softmax", "beta": 0}}}, "buffer.strategy.beta", "greater than 0"),
        ({"buffer": {"strategy": {"kind": "softmax", "beta": -1}}}, "buffer.strategy.beta", "greater than 0"),
        ({"buffer": {"strategy": {"kind": "stratified", "ratio": 1.5}}}, "buffer.strategy.ratio", "less than or equal to 1"),
        ({"buffer": {"strategy": {"kind": "stratified", "window": 1}}}, "buffer.strategy.window", "greater than or equal to 2"),
        ({"buffer": {"strategy": {"kind": "stratified", "x": math.nan}}}, "buffer.strategy.x", "finite"),
        ({"buffer": {"strategy": {"kind": "nope"}}}, "buffer.strategy", "does not match"),
        ({"buffer": {"size": -5}}, "buffer.size", "greater than or equal to 1"),
        ({"buffer": {"size": "big"}}, "buffer.size", "valid integer"),
        ({"agent": {"gamma": 1.5}}, "agent.gamma", "less than or equal to 1"),
        ({"agent": {"tau": math.inf}}, "agent.tau", "finite"),
        ({"agent": {"hidden": []}}, "agent.hidden", "at least 1"),
        ({"agent": {"noise": {"kind": "pink"}}}, "agent.noise.kind", "'gaussian' or 'ou'"),
        ({"agent": {"critic_weight_decay": -0.01}}, "agent.critic_weight_decay", "greater than or equal to 0"),
        ({"agent": {"critic_weight_decay": math.nan}}, "agent.critic_weight_decay", "finite"),
        ({"agent": {"critic_action_layer": 3}}, "agent.critic_action_layer", "1 or 2"),
        ({"agent": {"critic_action_layer": 2, "hidden": [64]}}, "agent",
         "agent.critic_action_layer 2 needs at least 2 hidden layers in agent.hidden (got 1)"),
        ({"train": {"steps": 0}}, "train.steps", "greater than or equal to 1"),
        ({"train": {"episodes": 3, "steps": 5}}, "train", "exactly one"),
        ({"env": {"id": "CartPole-v1"}}, "env.id", "continuous"),
        ({"env": {"id": "NoSuchEnv-v0"}}, "env.id", "not a registered"),
        ({"env": {"id": ""}}, "env.id", "at least 1"),
    ],
)
def test_invalid_values_name_the_field_and_the_rule(override, path, rule):
    lines = errors_of(override)
    assert any(line.startswith(f"{path}:") and rule in line for line in lines), lines


def test_unknown_keys_suggest_the_closest_name():
    (line,) = errors_of({"agent": {"taux": 0.1}})
    assert line.startswith("agent.taux: unknown field") and "did you mean 'tau'" in line
    (line,) = errors_of({"buffer": {"strategy": {"kind": "softmax", "betta": 2}}})
    assert "buffer.strategy.betta" in line and "'beta'" in line


def test_episodes_budget_replaces_the_default_steps():
    c = build_config(None, {"train": {"episodes": 7}})
    assert c.train.episodes == 7 and c.train.steps is None


def test_strategy_kind_switch_drops_parameters_of_the_old_kind():
    c = build_config("pendulum-stratified", strategy_kind="softmax")
    assert isinstance(c.buffer.strategy, SoftmaxStrategy) and c.buffer.strategy.beta == 1.0
    c = build_config("pendulum-stratified", {"buffer": {"strategy": {"ratio": 0.9}}}, strategy_kind="stratified")
    assert isinstance(c.buffer.strategy, StratifiedStrategy)
    assert (c.buffer.strategy.x, c.buffer.strategy.ratio) == (-0.5, 0.9)


def test_set_values_are_toml_literals():
    assert parse_set("agent.hidden=[64, 64]") == {"agent": {"hidden": [64, 64]}}
    assert parse_set("agent.batch_norm=true") == {"agent": {"batch_norm": True}}
    assert parse_set("env.id=Pendulum-v1") == {"env": {"id": "Pendulum-v1"}}
    with pytest.raises(PresetError):
        parse_set("agent.tau")
    with pytest.raises(PresetError):
        parse_set("agent..tau=1")


def test_preset_may_be_a_path(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('[buffer.strategy]\nkind = "softmax"\nbeta = 0.25\n')
    assert build_config(str(path)).buffer.strategy.beta == 0.25


@pytest.mark.parametrize("content, message", [
    ("[buffer\nsize = 3", "malformed TOML"),
    ("x" * 300_000, "larger than a preset may be"),
])
def test_bad_preset_files_are_refused(tmp_path, content, message):
    path = tmp_path / "bad.toml"
    path.write_text(content)
    with pytest.raises(PresetError, match=message):
        load_preset(str(path))


def test_missing_preset_suggests_names():
    with pytest.raises(PresetError, match="did you mean 'pendulum-uniform'"):
        load_preset("pendulum-unform")
