"""The MuJoCo presets hold CleanRL's DDPG settings, differ only where their env or strategy
does, scale softmax's beta to each env's rewards by one rule, and their grids are those
presets side by side. Configs only: this runs where MuJoCo is missing too."""

import re

import pytest
from test_lillicrap2015 import field

from ddpg.configuration.builder import build_config
from ddpg.configuration.grids import configurations, load_grid
from ddpg.configuration.presets import load_preset, presets_dir

ENVS = {"halfcheetah": "HalfCheetah-v5", "hopper": "Hopper-v5", "walker2d": "Walker2d-v5"}
STRATEGIES = ("uniform", "softmax", "stratified")
PRESETS = [f"{env}-{strategy}" for env in ENVS for strategy in STRATEGIES]

# The defaults of CleanRL's ddpg_continuous_action.py (its Args), and the evaluation protocol
# of TD3 (every 5,000 steps, 10 episodes).
CLEANRL = {
    "agent.hidden": [256, 256], "agent.actor_lr": 3e-4, "agent.critic_lr": 3e-4, "agent.batch_size": 256,
    "agent.tau": 0.005, "agent.gamma": 0.99, "agent.noise.kind": "gaussian", "agent.noise.sigma": 0.1,
    "agent.critic_action_layer": 1, "agent.critic_weight_decay": 0.0, "agent.target_networks": True,
    "agent.matmul": "float32", "buffer.size": 1_000_000, "train.warmup_steps": 25_000,
    "train.steps": 1_000_000, "train.eval_every": 5_000, "train.eval_episodes": 10,
}

# Pendulum-v1's tuned beta over the standard deviation of its per-step reward, measured as the
# presets' comments say theirs was (`python -m bench.reward_scale`).
TUNED_BETA, PENDULUM_SIGMA = 6.431, 3.756


def _without(config, *paths: str) -> dict:
    dump = config.model_dump()
    for path in paths:
        *parents, leaf = path.split(".")
        node = dump
        for key in parents:
            node = node[key]
        del node[leaf]
    return dump


@pytest.mark.parametrize("name", PRESETS)
def test_each_preset_holds_cleanrls_settings(name):
    config = build_config(name)
    env, strategy = name.split("-")
    assert config.env.id == ENVS[env] and config.buffer.strategy.kind == strategy
    assert {path: field(config, path) for path in CLEANRL} == CLEANRL
    assert "CleanRL" in config.description and ENVS[env] in config.description


def test_the_presets_differ_only_in_env_and_strategy():
    dumps = {name: _without(build_config(name), "description", "env.id", "buffer.strategy") for name in PRESETS}
    assert all(dump == dumps[PRESETS[0]] for dump in dumps.values())
    stratified = [build_config(f"{env}-stratified").buffer.strategy.model_dump() for env in ENVS]
    # x counts return stds: one setting fits every env
    assert stratified == [{"kind": "stratified", "x": -0.5, "ratio": 0.5, "window": 50}] * len(ENVS)


@pytest.mark.parametrize("env", ENVS)
def test_softmax_beta_is_pendulums_tuned_beta_scaled_by_the_reward_spread(env):
    """beta = sigma_R x 6.431 / 3.756 to the 3 significant digits the preset keeps, from the
    sigma_R its comment states (measured by bench/reward_scale.py)."""
    text = (presets_dir() / f"{env}-softmax.toml").read_text()
    sigma = float(re.search(rf"sigma_R of {ENVS[env]}: ([0-9.]+)", text).group(1))
    beta = load_preset(f"{env}-softmax")["buffer"]["strategy"]["beta"]
    assert beta == pytest.approx(sigma * TUNED_BETA / PENDULUM_SIGMA, rel=5e-3)


@pytest.mark.parametrize("env", ENVS)
def test_each_envs_grid_is_its_three_presets(env):
    grid = load_grid(f"{env}-strategies")
    found = {c.name: c.config for c in configurations(grid)}
    assert list(found) == list(STRATEGIES)
    for strategy, config in found.items():
        assert _without(config, "description") == _without(build_config(f"{env}-{strategy}"), "description")
