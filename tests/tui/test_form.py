"""The configure form's model: fields to overrides, errors to fields, presets out."""

from __future__ import annotations

import pytest

from app.tui.form import save_preset, split_assignments, validate, values_from_config
from ddpg.configuration.builder import build_config
from ddpg.configuration.presets import config_to_toml, load_preset


def test_values_round_trip_through_the_form():
    for name in ("pendulum-uniform", "pendulum-softmax", "bipedal-stratified", "fig1-sb-strat-xm0.5-sr0.7"):
        config = build_config(name)
        result = validate(load_preset(name), values_from_config(config))
        assert result.valid and result.config == config


@pytest.mark.parametrize("change, field, words", [
    (dict(strategy="softmax", beta="0"), "beta", "greater than 0"),
    (dict(strategy="softmax", beta="nan"), "beta", "finite number"),
    (dict(strategy="stratified", ratio="1.5"), "ratio", "less than or equal to 1"),
    (dict(strategy="stratified", x="abc"), "x", "valid number"),
    (dict(env="CartPole-v1"), "env", "continuous"),
    (dict(budget=""), "budget", "exactly one of train.steps and train.episodes"),
    (dict(budget_kind="episodes", budget="0"), "budget", "train.episodes"),
    (dict(buffer_size="-5"), "buffer_size", "buffer.size"),
    (dict(extra="agent.tau=2"), "extra", "agent.tau"),
    (dict(extra="oops"), "extra", "expected dotted.field=value"),
    (dict(algorithm="td3", policy_delay="0"), "policy_delay", "agent.policy_delay: Input should be greater than"),
    (dict(algorithm="td3", noise_clip="-1"), "noise_clip", "agent.noise_clip"),
    (dict(algorithm="td3", policy_noise="lots"), "policy_noise", "agent.policy_noise"),
    (dict(algorithm="ddpg", extra="agent.policy_delay=0"), "extra", "agent.policy_delay"),  # no TD3 field shown
])
def test_each_error_goes_to_its_field_in_the_models_words(change, field, words):
    base = values_from_config(build_config("pendulum-uniform"))
    result = validate({}, base.with_(**change))
    assert not result.valid and result.config is None
    assert words in " ".join(result.errors[field])
    assert set(result.errors) == {field}


def test_a_td3_config_round_trips_and_only_td3_reads_its_fields():
    td3 = {"agent": {"algorithm": "td3", "policy_noise": 0.3, "policy_delay": 4}}
    config = build_config("pendulum-stratified", td3)
    values = values_from_config(config)
    assert (values.algorithm, values.algorithm_params) == ("td3", {"policy_noise": "0.3", "noise_clip": "0.5",
                                                                    "policy_delay": "4"})
    result = validate(load_preset("pendulum-stratified"), values)
    assert result.valid and result.config == config
    ddpg = validate(load_preset("pendulum-stratified"), values.with_(algorithm="ddpg", policy_delay="9")).config
    assert (ddpg.agent.algorithm, ddpg.agent.policy_delay) == ("ddpg", 2)


def test_a_strategy_switch_starts_from_that_strategys_defaults():
    values = values_from_config(build_config("pendulum-stratified")).with_(strategy="softmax")
    result = validate(load_preset("pendulum-stratified"), values)
    assert result.config.buffer.strategy.model_dump() == {"kind": "softmax", "beta": 1.0}


def test_extra_assignments_split_where_a_new_name_starts():
    assert split_assignments("agent.hidden=[64, 64]  agent.tau=0.01 description=a b") == [
        "agent.hidden=[64, 64]", "agent.tau=0.01", "description=a b"]


def test_saved_presets_are_read_back_by_the_cli_loader(tmp_path):
    config = build_config("pendulum-softmax", {"train": {"episodes": 7, "steps": None}, "agent": {"tau": 0.02}})
    path = save_preset(config, tmp_path / "sub" / "p.toml")
    assert build_config(str(path)) == config
    assert "null" not in config_to_toml(config) and not list(path.parent.glob(".*.tmp"))
