"""The paper's own DDPG: the lillicrap2015 presets hold section 7's settings (Lillicrap et
al. 2015, "Experiment details"), train through both update paths, and the ablation grid is
Figure 2's."""

import json
import math
import tomllib

import pytest
import torch
from conftest import run_cli

from ddpg.algorithm.agent import DDPGAgent
from ddpg.configuration.builder import build_config
from ddpg.configuration.grids import load_grid, trials

PRESETS = {"lillicrap2015-pendulum": "Pendulum-v1", "lillicrap2015-halfcheetah": "HalfCheetah-v5",
           "lillicrap2015-hopper": "Hopper-v5"}

# Section 7, as the paper words it; buffer.strategy and target_networks are Algorithm 1's.
SECTION_7 = {
    "agent.hidden": [400, 300], "agent.actor_lr": 1e-4, "agent.critic_lr": 1e-3,
    "agent.critic_weight_decay": 1e-2, "agent.critic_action_layer": 2, "agent.gamma": 0.99,
    "agent.tau": 1e-3, "agent.batch_size": 64, "agent.target_networks": True,
    "agent.noise.kind": "ou", "agent.noise.theta": 0.15, "agent.noise.sigma": 0.2,
    "buffer.size": 1_000_000, "buffer.strategy.kind": "uniform",
}


def field(config, dotted: str):
    for key in dotted.split("."):
        config = getattr(config, key)
    return config


@pytest.mark.parametrize("name", PRESETS)
def test_each_preset_holds_section_7s_settings(name):
    """Validated as configs on any machine: the MuJoCo ones too, where MuJoCo is missing
    (whether an env can be made here is checked when a run starts)."""
    config = build_config(name)
    assert config.env.id == PRESETS[name]
    assert {path: field(config, path) for path in SECTION_7} == SECTION_7
    assert "section 7" in config.description and "Lillicrap et al. 2015" in config.description


def test_the_presets_networks_start_as_the_papers():
    """Final layers uniform in +-3e-3, every other layer in +-1/sqrt(fan-in), weights and
    biases (section 7): the bounds hold, and the largest of a layer's 300 or more weights
    comes near its bound (each would miss 0.9 of it with probability 0.9^300)."""
    config = build_config("lillicrap2015-pendulum")
    torch.manual_seed(0)
    agent = DDPGAgent(3, 1, config.agent)
    for net in (agent.actor, agent.critic):
        layers = [m for m in net.modules() if isinstance(m, torch.nn.Linear)]
        for i, layer in enumerate(layers):
            bound = 3e-3 if i == len(layers) - 1 else 1 / math.sqrt(layer.in_features)
            assert layer.weight.abs().max() <= bound and layer.bias.abs().max() <= bound, (net, i)
            assert layer.weight.abs().max() > 0.9 * bound, (net, i)


def test_the_ablation_grid_is_figure_2s_four_cells():
    grid = load_grid("lillicrap2015-ablations")
    assert grid.base == "lillicrap2015-pendulum"
    base = build_config(grid.base).model_dump(exclude={"description"})
    cells = {}
    for trial in trials(grid, seeds=1):
        agent = trial.config.agent
        cells[trial.configuration] = (agent.target_networks, agent.batch_norm, agent.resolved_implementation)
        changed = trial.config.model_dump(exclude={"description"})
        for key in ("target_networks", "batch_norm"):
            changed["agent"][key] = base["agent"][key]
        assert changed == base, trial.configuration  # nothing else differs from the preset
    assert cells == {"target-bn": (True, True, "autograd"), "target-no-bn": (True, False, "fused"),
                     "no-target-bn": (False, True, "autograd"), "no-target-no-bn": (False, False, "fused")}


@pytest.mark.slow
@pytest.mark.parametrize("implementation", ["fused", "autograd"])
def test_the_pendulum_preset_trains_through_both_paths(runs_dir, implementation):
    """A few hundred steps of the preset itself (400-300 networks), with its options written
    into the run's config.toml."""
    out = run_cli("run", "--preset", "lillicrap2015-pendulum", "--no-ui", "--json", "--steps", "300",
                  "--set", "train.eval_every=300", "--set", "train.eval_episodes=1", "--set", "train.log_every=50",
                  "--set", f'agent.implementation="{implementation}"', runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    events = [json.loads(line) for line in out.stdout.splitlines()]
    updates = [e for e in events if e["event"] == "update"]
    assert sum(e["updates"] for e in updates) == 300 - 64 + 1  # from the step the buffer holds a batch
    for e in updates:
        assert all(e[k] is not None and math.isfinite(e[k]) for k in ("critic_loss", "actor_loss", "mean_q")), e
    assert events[-1]["event"] == "finished" and events[-1]["status"] == "finished"
    written = tomllib.loads((runs_dir / events[0]["run_id"] / "config.toml").read_text())["agent"]
    assert (written["implementation"], written["critic_weight_decay"], written["critic_action_layer"]) == (
        implementation, 0.01, 2)
