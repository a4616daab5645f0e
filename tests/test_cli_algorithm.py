"""``--algorithm``: the update a run trains with, as a flag of ``run`` and a layer of its config."""

import json

import pytest
from conftest import run_cli

from app.cli.configs import flag_overrides, resolve_config
from app.cli.options import Algorithm, Device

# Small enough for a test: Pendulum, one narrow layer, 100 random steps, then 200 of TD3's updates.
TINY_TD3 = [
    "--steps", "300", "--set", "train.warmup_steps=100", "--set", "agent.hidden=[16]",
    "--set", "agent.batch_size=32", "--set", "train.eval_every=300", "--set", "train.eval_episodes=1",
    "--set", "train.final_eval_episodes=1",
]


@pytest.mark.slow
def test_run_algorithm_td3_trains_to_the_end_with_the_td3_fields_set(runs_dir):
    out = run_cli("run", "--no-ui", "--json", "--algorithm", "td3", *TINY_TD3, "--set", "agent.policy_delay=3",
                  "--set", "agent.policy_noise=0.1", runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    events = [json.loads(line) for line in out.stdout.splitlines()]
    assert events[-1]["event"] == "finished" and events[-1]["status"] == "finished" and events[-1]["step"] == 300
    (run,) = [json.loads(line) for line in run_cli("runs", "--json", runs_dir=runs_dir).stdout.splitlines()]
    agent = run["config"]["agent"]
    assert run["status"] == "finished"
    assert [agent[k] for k in ("algorithm", "policy_delay", "policy_noise", "noise_clip")] == ["td3", 3, 0.1, 0.5]


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["ddpg", "td3"])
def test_lap_trains_with_either_algorithm_and_the_run_records_its_huber_loss(runs_dir, algorithm):
    out = run_cli("run", "--no-ui", "--algorithm", algorithm, "--strategy", "lap", "--alpha", "0.5", *TINY_TD3,
                  runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    (run,) = [json.loads(line) for line in run_cli("runs", "--json", runs_dir=runs_dir).stdout.splitlines()]
    assert run["status"] == "finished" and run["steps"] == 300
    assert run["config"]["agent"]["algorithm"] == algorithm
    assert run["config"]["buffer"]["strategy"] == {"kind": "lap", "alpha": 0.5}
    assert run["provenance"]["critic_loss"] == "huber"


@pytest.mark.slow
@pytest.mark.parametrize("args", [["--algorithm", "td4"], ["--set", "agent.algorithm=td4"]])
def test_an_unknown_algorithm_exits_2_naming_the_field_and_its_choices_and_writes_nothing(runs_dir, args):
    out = run_cli("run", "--no-ui", "--runs-dir", str(runs_dir), *args)
    assert out.returncode == 2, out.stderr
    assert "agent.algorithm" in out.stderr and "'td4'" in out.stderr
    assert "ddpg" in out.stderr and "td3" in out.stderr
    assert "Traceback" not in out.stderr + out.stdout
    assert not runs_dir.exists()


def test_the_algorithm_flag_wins_over_the_preset_and_set_over_the_flag(tmp_path):
    preset = tmp_path / "td3.toml"
    preset.write_text('[agent]\nalgorithm = "td3"\npolicy_delay = 4\n')
    assert resolve_config(str(preset), None, flag_overrides(), []).agent.algorithm == "td3"
    flagged = resolve_config(str(preset), None, flag_overrides(algorithm=Algorithm("ddpg")), [])
    assert (flagged.agent.algorithm, flagged.agent.policy_delay) == ("ddpg", 4)  # the flag sets only the algorithm
    both = resolve_config(str(preset), None, flag_overrides(algorithm=Algorithm("ddpg")), ["agent.algorithm=td3"])
    assert both.agent.algorithm == "td3"


def test_the_algorithm_and_device_flags_set_agent_together():
    config = resolve_config(None, None, flag_overrides(algorithm=Algorithm("td3"), device=Device("cuda")), [])
    assert (config.agent.algorithm, config.agent.device) == ("td3", "cuda")
