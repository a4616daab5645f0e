"""`ddpg-tui export RUN --out FILE`: a run's policy as a self-contained TorchScript file (or
ONNX), through the real entry point. The file runs in a fresh ``python -I`` that imports only
torch and gives, on 100 observations the project's own evaluation met, the actions that
evaluation took, to 1e-6; it says which run, commit, env and spaces it came from; and
``ddpg.load_policy`` reads it, the ONNX file and the run's own policy file alike."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch

from conftest import TINY, run_cli

pytestmark = pytest.mark.slow  # the real entry point, in subprocesses

OBSERVATIONS = 100


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A finished Pendulum run with batch norm (its running statistics must travel with the
    weights) and action bounds of ±2 (the scaling must be inside the file)."""
    runs = tmp_path_factory.mktemp("export") / "runs"
    out = run_cli("run", "--no-ui", "--json", "--preset", "pendulum-uniform", *TINY, "--steps", "1000",
                  "--set", "agent.batch_norm=true", runs_dir=runs)
    assert out.returncode == 0, out.stderr
    run_id = json.loads(out.stdout.splitlines()[0])["run_id"]
    row = json.loads(run_cli("runs", "--json", runs_dir=runs).stdout.splitlines()[0])
    return runs, run_id, row


class _Recorder(gym.Wrapper):
    """The observations an evaluation's actor is shown and the actions the env is given."""

    def __init__(self, env):
        super().__init__(env)
        self.observations, self.actions = [], []

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.observations.append(obs)
        return obs, info

    def step(self, action):
        self.actions.append(np.asarray(action, dtype=np.float64))
        obs, *rest = self.env.step(action)
        self.observations.append(obs)
        return (obs, *rest)


def _evaluation_actions(policy_path):
    """100 (observation, action) pairs of the project's own noise-free evaluation of the file."""
    from ddpg.checkpoints.policy_files import policy_actor
    from ddpg.envs.make import make_env
    from ddpg.run.policy_evaluation import episode

    actor, _ = policy_actor(policy_path)
    env = _Recorder(make_env("Pendulum-v1", 5))
    for _ in episode(actor, env, 5):
        if len(env.actions) == OBSERVATIONS:
            break
    env.close()
    return np.stack(env.observations[:OBSERVATIONS]).astype(np.float32), np.stack(env.actions)


PLAIN_TORCH = """
import sys, torch
imported = set(sys.modules)
policy = torch.jit.load(sys.argv[1])
obs = torch.load(sys.argv[2], weights_only=True)
one_by_one = torch.stack([policy(o) for o in obs])
torch.save({"batch": policy(obs), "single": one_by_one}, sys.argv[3])
beyond_torch = {m.split(".")[0] for m in set(sys.modules) - imported} - {"torch"}
assert not beyond_torch and "ddpg" not in sys.modules, sorted(beyond_torch)
print(policy.metadata)
"""


def test_the_exported_file_runs_with_torch_alone_and_acts_as_the_evaluation_did(trained, tmp_path):
    runs, run_id, row = trained
    out = run_cli("export", run_id, "--policy", "best", "--out", str(tmp_path / "policy.pt"), runs_dir=runs)
    assert out.returncode == 0, out.stderr
    observations, actions = _evaluation_actions(runs / run_id / "best_policy.pt")
    torch.save(torch.from_numpy(observations), tmp_path / "obs.pt")
    plain = subprocess.run([sys.executable, "-I", "-c", PLAIN_TORCH, "policy.pt", "obs.pt", "actions.pt"],
                           cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert plain.returncode == 0, plain.stderr
    acted = torch.load(tmp_path / "actions.pt", weights_only=True)
    for key in ("batch", "single"):
        np.testing.assert_allclose(acted[key].numpy(), actions, rtol=0, atol=1e-6)
    assert np.abs(actions).max() <= 2.0 and np.ptp(actions) > 0  # in Pendulum's bounds, not a constant

    metadata = json.loads(plain.stdout)
    assert (metadata["run_id"], metadata["policy"], metadata["env_id"]) == (run_id, "best", "Pendulum-v1")
    assert metadata["step"] == row["best_step"]
    assert metadata["commit"] == row["provenance"]["commit"]
    assert metadata["observation_space"]["shape"] == [3]
    assert (metadata["action_space"]["low"], metadata["action_space"]["high"]) == ([-2.0], [2.0])


def test_one_loader_reads_the_policy_file_and_both_exports(trained, tmp_path):
    import ddpg

    runs, run_id, _ = trained
    for name in ("final.pt", "final.onnx"):  # the suffix picks ONNX
        out = run_cli("export", run_id, "--policy", "final", "--out", str(tmp_path / name), runs_dir=runs)
        assert out.returncode == 0, out.stderr
    observations, actions = _evaluation_actions(runs / run_id / "final_policy.pt")
    own = ddpg.load_policy(runs / run_id / "final_policy.pt")
    exported = ddpg.load_policy(tmp_path / "final.pt")
    np.testing.assert_allclose(own(observations), actions, rtol=0, atol=1e-6)
    np.testing.assert_allclose(exported(observations), actions, rtol=0, atol=1e-6)
    np.testing.assert_allclose(exported(observations[0]), actions[0], rtol=0, atol=1e-6)
    assert exported.metadata["policy"] == "final" and own.metadata["run_id"] == run_id
    pytest.importorskip("onnxruntime")
    onnx = ddpg.load_policy(tmp_path / "final.onnx")
    np.testing.assert_allclose(onnx(observations), actions, rtol=0, atol=1e-5)  # float32 products of its own
    assert onnx.metadata == exported.metadata


@pytest.mark.parametrize("args, message", [
    ([], "give --csv FILE (the runs' rows) or --out FILE (a run's policy)"),
    (["--csv", "rows.csv"], "not both"),
    (["--evals"], "--evals: only with --csv FILE"),
    (["RUN"], "--out takes one run's policy; 2 run ids were given"),
    (["--policy", "worst"], "Invalid value for '--policy'"),
])
def test_bad_input_exits_2_and_writes_nothing(trained, tmp_path, args, message):
    runs, run_id, _ = trained
    args = [run_id if a == "RUN" else a for a in args]
    target = [] if args == [] else ["--out", str(tmp_path / "policy.pt")]
    out = run_cli("export", run_id, *args, *target, cwd=tmp_path, runs_dir=runs)
    assert out.returncode == 2 and message in out.stderr, out.stderr
    assert list(tmp_path.iterdir()) == []


def test_policy_options_with_csv_and_unknown_runs_exit_2(trained, tmp_path):
    runs, run_id, _ = trained
    out = run_cli("export", run_id, "--csv", "rows.csv", "--format", "onnx", cwd=tmp_path, runs_dir=runs)
    assert out.returncode == 2 and "--format: only with --out FILE" in out.stderr, out.stderr
    out = run_cli("export", "no-such-run", "--out", "p.pt", cwd=tmp_path, runs_dir=runs)
    assert out.returncode == 2 and "no run 'no-such-run'" in out.stderr and f"latest: {run_id}" in out.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_pickle_is_not_a_policy(tmp_path):
    from ddpg import load_policy
    from ddpg.checkpoints.names import CheckpointError

    marker = tmp_path / "unpickled"

    class Payload:
        def __reduce__(self):
            return (os.mkdir, (str(marker),))

    evil = tmp_path / "evil.pt"
    torch.save({"format": "ddpg-tui-policy/1", "info_json": "{}", "actor": Payload()}, evil)
    with pytest.raises(CheckpointError, match="cannot read the policy"):
        load_policy(evil)
    assert not marker.exists()  # read as weights only: nothing of the pickle ran
