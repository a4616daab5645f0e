"""The documented defaults and preset settings, written out here as the docs state them, so
a changed default or preset fails a test and not only the docs' freshness check
(test_docs.py::test_configuration_page_is_up_to_date regenerates docs/configuration.md
from the same code, so it passes again once the page is regenerated).

Sources: docs/configuration.md (every field's default), README.md (stratified's threshold
over "the previous 50 returns"), docs/cli.md's presets section (the Figure 1 presets:
buffer 10^4 or 10^6 x uniform, softmax beta = 1, stratified x in {-0.5, 0.5} x ratio in
{0.5, 0.7}, 100 episodes each, matmul "float32"; the everyday presets pin matmul "auto")
and the presets' own descriptions (Pendulum: 20,000 steps; BipedalWalker: 1,000,000 steps;
PER: alpha 0.6, beta 0.4 -> 1). The lillicrap2015-* presets are pinned by
test_lillicrap2015.py (section 7) and the MuJoCo ones by test_mujoco_presets.py (CleanRL)."""

from __future__ import annotations

import pytest

from ddpg.configuration.builder import build_config
from ddpg.configuration.models import RunConfig
from ddpg.configuration.presets import preset_names
from ddpg.strategies.per import DEFAULT_BETA_STEPS

# docs/configuration.md, table by table. Literal values: not read back from the code.
DEFAULTS = {
    "description": "",
    "env": {"id": "Pendulum-v1"},
    "agent": {
        "algorithm": "ddpg", "hidden": [256, 256], "actor_lr": 0.001, "critic_lr": 0.001, "critic_weight_decay": 0.0,
        "critic_action_layer": 1, "gamma": 0.98, "tau": 0.005, "batch_size": 256, "target_networks": True,
        "batch_norm": False, "policy_noise": 0.2, "noise_clip": 0.5, "policy_delay": 2, "noise": {"kind": "gaussian", "sigma": 0.1, "theta": 0.15, "dt": 0.01},
        "implementation": None, "device": "cpu", "matmul": "auto",
    },
    "buffer": {"size": 1_000_000, "strategy": {"kind": "uniform"}},
    "train": {
        "steps": 20_000, "episodes": None, "warmup_steps": 1000, "eval_every": 2000, "eval_episodes": 5,
        "log_every": 250, "checkpoint_every": 10, "final_eval_episodes": 10, "stop_at_return": None, "seed": 0,
        "threads": "auto",
    },
}

# Each strategy's table in docs/configuration.md: what `kind = "..."` alone gives.
STRATEGY_DEFAULTS = {
    "uniform": {"kind": "uniform"},
    "softmax": {"kind": "softmax", "beta": 1.0},
    "stratified": {"kind": "stratified", "x": 0.5, "ratio": 0.7, "window": 50},
    "per": {"kind": "per", "alpha": 0.6, "beta0": 0.4, "beta_steps": None, "eps": 1e-6},
    "lap": {"kind": "lap", "alpha": 0.4},
}


def test_every_fields_default_is_the_documented_one():
    assert RunConfig().model_dump() == DEFAULTS


@pytest.mark.parametrize("kind", STRATEGY_DEFAULTS)
def test_each_strategys_defaults_are_the_documented_ones(kind):
    config = RunConfig.model_validate({"buffer": {"strategy": {"kind": kind}}})
    assert config.buffer.strategy.model_dump() == STRATEGY_DEFAULTS[kind]


def test_pers_beta_anneals_over_the_documented_fallback_horizon():
    assert DEFAULT_BETA_STEPS == 100_000


# -- the shipped presets ---------------------------------------------------------------------
# Everything but description and the two logging fields (log_every, checkpoint_every: no
# preset pins them, tests/test_presets_pinned.py's NOT_TRAINING).

EVERYDAY_AGENT = {
    "algorithm": "ddpg", "hidden": [256, 256], "actor_lr": 1e-3, "critic_lr": 1e-3, "critic_weight_decay": 0.0,
    "critic_action_layer": 1, "gamma": 0.98, "tau": 0.005, "batch_size": 256, "target_networks": True,
    "batch_norm": False, "policy_noise": 0.2, "noise_clip": 0.5, "policy_delay": 2,  # TD3's, unread by DDPG
    "noise": {"kind": "gaussian", "sigma": 0.1, "theta": 0.15, "dt": 1e-2},
    "implementation": None, "device": "cpu", "matmul": "auto",
}
# CleanRL's td3_continuous_action.py settings (the td3-* presets).
TD3_AGENT = {
    "algorithm": "td3", "hidden": [256, 256], "actor_lr": 3e-4, "critic_lr": 3e-4, "critic_weight_decay": 0.0,
    "critic_action_layer": 1, "gamma": 0.99, "tau": 0.005, "batch_size": 256, "target_networks": True,
    "batch_norm": False, "policy_noise": 0.2, "noise_clip": 0.5, "policy_delay": 2,
    "noise": {"kind": "gaussian", "sigma": 0.1, "theta": 0.15, "dt": 1e-2},
    "implementation": None, "device": "cpu", "matmul": "float32",
}
FINAL_EVAL = {"final_eval_episodes": 10, "stop_at_return": None}
PENDULUM_TRAIN = {"steps": 20_000, "episodes": None, "warmup_steps": 1000, "eval_every": 2000, "eval_episodes": 5,
                  "seed": 0, "threads": "auto", **FINAL_EVAL}
BIPEDAL_TRAIN = {"steps": 1_000_000, "episodes": None, "warmup_steps": 10_000, "eval_every": 20_000,
                 "eval_episodes": 5, "seed": 0, "threads": "auto", **FINAL_EVAL}
TD3_TRAIN = {"steps": 1_000_000, "episodes": None, "warmup_steps": 25_000, "seed": 0, "threads": "auto", **FINAL_EVAL}
FIG1_TRAIN = {"steps": None, "episodes": 100, "warmup_steps": 1000, "eval_every": 2000, "eval_episodes": 5,
              "seed": 0, "threads": "auto", **FINAL_EVAL}

# The everyday presets' strategies (x = -0.5, ratio 0.5, window 50: the report's stratified).
EVERYDAY_STRATEGIES = {
    "uniform": {"kind": "uniform"},
    "softmax": {"kind": "softmax", "beta": 1.0},
    "stratified": {"kind": "stratified", "x": -0.5, "ratio": 0.5, "window": 50},
    "per": {"kind": "per", "alpha": 0.6, "beta0": 0.4, "beta_steps": None, "eps": 1e-6},
}


def _preset(env: str, agent: dict, size: int, strategy: dict, train: dict) -> dict:
    return {"env": {"id": env}, "agent": agent, "buffer": {"size": size, "strategy": strategy}, "train": train}


PRESETS = {
    **{f"pendulum-{kind}": _preset("Pendulum-v1", EVERYDAY_AGENT, 1_000_000, strategy, PENDULUM_TRAIN)
       for kind, strategy in EVERYDAY_STRATEGIES.items()},
    **{f"bipedal-{kind}": _preset("BipedalWalker-v3", {**EVERYDAY_AGENT, "gamma": 0.99}, 1_000_000, strategy,
                                  BIPEDAL_TRAIN)
       for kind, strategy in EVERYDAY_STRATEGIES.items()},
}
PRESETS.update({
    "td3-pendulum": _preset("Pendulum-v1", {**TD3_AGENT, "matmul": "auto"}, 1_000_000, {"kind": "uniform"},
                            PENDULUM_TRAIN),
    "td3-bipedal": _preset("BipedalWalker-v3", TD3_AGENT, 1_000_000, {"kind": "uniform"},
                           {**TD3_TRAIN, "eval_every": 20_000, "eval_episodes": 5}),
    "td3-halfcheetah": _preset("HalfCheetah-v5", TD3_AGENT, 1_000_000, {"kind": "uniform"},
                               {**TD3_TRAIN, "eval_every": 5_000, "eval_episodes": 10}),
})
for _tag, _size in (("sb", 10_000), ("lb", 1_000_000)):
    _fig1 = {
        "uniform": {"kind": "uniform"},
        "softmax-b1": {"kind": "softmax", "beta": 1.0},
        "strat-xm0.5-sr0.5": {"kind": "stratified", "x": -0.5, "ratio": 0.5, "window": 50},
        "strat-xm0.5-sr0.7": {"kind": "stratified", "x": -0.5, "ratio": 0.7, "window": 50},
        "strat-xp0.5-sr0.5": {"kind": "stratified", "x": 0.5, "ratio": 0.5, "window": 50},
        "strat-xp0.5-sr0.7": {"kind": "stratified", "x": 0.5, "ratio": 0.7, "window": 50},
    }
    PRESETS.update({f"fig1-{_tag}-{name}": _preset("Pendulum-v1", {**EVERYDAY_AGENT, "matmul": "float32"}, _size,
                                                   strategy, FIG1_TRAIN)
                    for name, strategy in _fig1.items()})

PINNED_ELSEWHERE = {
    "lillicrap2015-pendulum", "lillicrap2015-halfcheetah", "lillicrap2015-hopper",  # test_lillicrap2015.py
    *(f"{env}-{kind}" for env in ("halfcheetah", "hopper", "walker2d")  # test_mujoco_presets.py
      for kind in ("uniform", "softmax", "stratified")),
}


@pytest.mark.parametrize("name", PRESETS)
def test_each_preset_holds_its_documented_settings(name):
    dump = build_config(name).model_dump(exclude={"description"})
    for field in ("log_every", "checkpoint_every"):
        del dump["train"][field]
    assert dump == PRESETS[name]


def test_every_shipped_preset_is_pinned_by_value():
    """A new preset gets its values written out here or beside its own promise."""
    assert len(PRESETS) == 8 + 3 + 12
    assert set(preset_names()) == set(PRESETS) | PINNED_ELSEWHERE
