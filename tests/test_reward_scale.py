"""bench/reward_scale.py measures the reward spreads the MuJoCo softmax presets' beta is scaled
by: run again, it gives the sigma_R each preset's comment states and Pendulum's that the rule
divides by, and its command prints the beta the rule gives."""

import re

import pytest
from conftest import needs_mujoco
from test_mujoco_presets import ENVS, PENDULUM_SIGMA, TUNED_BETA

from bench import reward_scale
from ddpg.configuration.presets import presets_dir


def test_pendulums_spread_is_the_one_the_rule_divides_by():
    assert reward_scale.TUNED_BETA == TUNED_BETA
    assert round(reward_scale.rewards("Pendulum-v1").std(), 3) == PENDULUM_SIGMA


@needs_mujoco
@pytest.mark.parametrize("env", ENVS)
def test_each_softmax_presets_stated_spread_is_measured_again(env):
    text = (presets_dir() / f"{env}-softmax.toml").read_text()
    stated = float(re.search(rf"sigma_R of {ENVS[env]}: ([0-9.]+)", text).group(1))
    assert round(reward_scale.rewards(ENVS[env]).std(), 4) == stated


def test_the_command_prints_each_envs_spread_and_beta(capsys):
    reward_scale.main(["Pendulum-v1", "MountainCarContinuous-v0", "--steps", "2000"])
    rows = {line.split()[0]: [float(v) for v in line.split()[1:]] for line in capsys.readouterr().out.splitlines()[1:]}
    assert list(rows) == ["Pendulum-v1", "MountainCarContinuous-v0"]
    pendulum = reward_scale.rewards("Pendulum-v1", 2000)
    car = reward_scale.rewards("MountainCarContinuous-v0", 2000)
    assert rows["Pendulum-v1"] == pytest.approx([pendulum.mean(), pendulum.std(), TUNED_BETA], abs=1e-4)
    assert rows["MountainCarContinuous-v0"] == pytest.approx(
        [car.mean(), car.std(), car.std() * TUNED_BETA / pendulum.std()], abs=1e-4)
