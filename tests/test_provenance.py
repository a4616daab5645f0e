"""Each run records what its machine resolved it to (product precision, the project's commit,
library versions, OS and CPU), has a ``config.toml`` that trains it again, and compare never
pools precisions."""

import json
import platform
import shutil
import sqlite3
import subprocess
import tomllib
from importlib import metadata

import gymnasium
import pytest
import torch
from conftest import ROOT, TINY, run_cli

from app.compare import CompareError, compare_groups
from app.store import RunStore
from app.verdicts import Options
from ddpg.algorithm.device import bf16_products_available
from ddpg.configuration.builder import build_config
from ddpg.configuration.models import RunConfig
from ddpg.run.checkout import checkout_state
from ddpg.run.events import Episode, Finished
from ddpg.run.machine import machine
from ddpg.run.provenance import config_file_text, provenance, reproducing_config, resolved_precision

# What a run records beside its precision, by key, with the distribution it names.
VERSIONS = {"torch": "torch", "gymnasium": "gymnasium", "numpy": "numpy", "box2d": "box2d", "mujoco": "mujoco",
            "scipy": "scipy", "stable-baselines3": "stable-baselines3", "ray": "ray", "optuna": "optuna"}
# A record from before commits, the later versions and the machine were recorded.
OLD_RECORD = {"precision": "float32", "cpu_bf16": False, "device": "cpu", "torch": "2.4.0", "gymnasium": "1.0.0",
              "numpy": "1.26.4", "python": "3.11.7"}


def _installed(distribution: str) -> str:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return "not installed"


def _head(repo) -> str:
    return subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()


def _checkout_commit() -> str:
    """What a run of this checkout records as its commit."""
    return _head(ROOT) if (ROOT / ".git").exists() and shutil.which("git") else "unknown"


@pytest.mark.slow
def test_a_run_records_its_precision_and_versions_and_its_config_file_reruns_it(runs_dir):
    args = ["--preset", "pendulum-uniform", "--steps", "600", *TINY, "--no-ui", "--no-tensorboard"]
    first = run_cli("run", *args, runs_dir=runs_dir)
    assert first.returncode == 0, first.stderr
    with RunStore(runs_dir) as store:
        (run,) = store.runs()
        expected = "bfloat16" if bf16_products_available() else "float32"  # the preset's matmul is auto
        assert run.precision == expected
        recorded = json.loads(run.provenance_json)
        assert recorded["torch"] == torch.__version__ and recorded["gymnasium"] == gymnasium.__version__
        assert recorded["cpu_bf16"] is bf16_products_available() and recorded["device"] == "cpu"
        assert {key: recorded[key] for key in VERSIONS} == {key: _installed(d) for key, d in VERSIONS.items()}
        assert recorded["python"] == platform.python_version() and recorded["os"] == platform.platform()
        assert recorded["commit"] == _checkout_commit()
        assert recorded["dirty"] is (None if recorded["commit"] == "unknown" else checkout_state()["dirty"])
        assert recorded["cpu"] == machine()["cpu"] and recorded["cpu_flags"] == machine()["cpu_flags"]
        assert run.to_dict()["provenance"] == recorded and run.to_dict()["precision"] == expected
        first_returns = [r["return"] for r in store.episodes(run.run_id)]
        old = store.create_run(RunConfig())  # a run recorded before commits, the later versions and the CPU
        store.set_provenance(old, OLD_RECORD)
    listed = run_cli("runs", "--json", runs_dir=runs_dir)
    assert listed.returncode == 0, listed.stderr
    rows = {row["run_id"]: row for row in map(json.loads, listed.stdout.splitlines())}
    assert rows[run.run_id]["provenance"] == recorded and rows[old]["provenance"] == OLD_RECORD
    config_file = runs_dir / run.run_id / "config.toml"
    text = config_file.read_text()
    assert f"# precision: {expected} hidden-layer products (agent.matmul was 'auto'" in text
    tree = {True: "dirty", False: "clean", None: "unknown"}[recorded["dirty"]]
    assert f"# commit {recorded['commit']} (working tree {tree})" in text
    for key in VERSIONS:
        assert f"{key} {recorded[key]}" in text
    flags = " ".join(recorded["cpu_flags"]) or "none"
    assert f"# os {recorded['os']}; cpu {recorded['cpu']} (precision flags: {flags})" in text
    written = tomllib.loads(text)
    assert written["agent"]["matmul"] == expected and written["agent"]["implementation"] == "fused"
    assert written["train"]["steps"] == 600 and written["agent"]["hidden"] == [32, 32]

    again = run_cli("run", "--preset", str(config_file), "--no-ui", "--no-tensorboard", runs_dir=runs_dir)
    assert again.returncode == 0, again.stderr
    with RunStore(runs_dir) as store:
        rerun = next(r for r in store.runs() if r.run_id not in (run.run_id, old))
        assert [r["return"] for r in store.episodes(rerun.run_id)] == first_returns
        assert rerun.precision == expected


def test_the_reproducing_config_writes_out_what_auto_resolved_to():
    config = build_config("pendulum-uniform")
    assert config.agent.matmul == "auto"
    assert reproducing_config(config, {"precision": "bfloat16"}).agent.matmul == "bfloat16"
    assert reproducing_config(config, {"precision": "float32"}).agent.matmul == "float32"
    autograd = build_config("pendulum-uniform", {"agent": {"batch_norm": True, "implementation": None}})
    assert resolved_precision(autograd.agent) == "float32"
    out = reproducing_config(autograd, {"precision": "float32"})
    assert out.agent.implementation == "autograd" and out.agent.matmul == "auto"  # autograd has no matmul setting


def _git(repo, *args):
    subprocess.run(["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@example.invalid",
                    "-c", "commit.gpgsign=false", *args],
                   check=True, capture_output=True)


@pytest.fixture
def repo(tmp_path):
    """A git checkout with one commit of a tracked file, and ``runs/`` inside it, not ignored."""
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    root = tmp_path / "checkout"
    root.mkdir()
    _git(root, "init", "-q")
    (root / "tracked.py").write_text("x = 1\n")
    (root / ".gitignore").write_text("ignored/\n")
    _git(root, "add", "tracked.py", ".gitignore")
    _git(root, "commit", "-q", "-m", "first")
    return root


def test_the_checkout_state_is_the_commit_and_whether_the_tree_has_changes(repo):
    assert checkout_state(repo) == {"commit": _head(repo), "dirty": False}
    (repo / "ignored").mkdir()
    (repo / "ignored" / "out.txt").write_text("ignored")
    assert checkout_state(repo)["dirty"] is False
    (repo / "runs" / "20260101-000000-abcdef").mkdir(parents=True)  # the run store, inside the tree
    (repo / "runs" / "runs.sqlite").write_text("")
    assert checkout_state(repo)["dirty"] is True  # an untracked folder
    assert checkout_state(repo, exclude=repo / "runs") == {"commit": _head(repo), "dirty": False}
    (repo / "new.py").write_text("")
    assert checkout_state(repo, exclude=repo / "runs")["dirty"] is True  # an untracked file
    (repo / "new.py").unlink()
    (repo / "tracked.py").write_text("x = 2\n")
    assert checkout_state(repo, exclude=repo / "runs")["dirty"] is True  # a modified tracked file
    _git(repo, "commit", "-q", "-am", "second")
    assert checkout_state(repo, exclude=repo / "runs") == {"commit": _head(repo), "dirty": False}
    # A store holding the whole checkout hides nothing.
    assert checkout_state(repo, exclude=repo)["dirty"] is True


def test_no_checkout_or_no_git_gives_an_unknown_commit_without_raising(repo, tmp_path, monkeypatch):
    unknown = {"commit": "unknown", "dirty": None}
    plain = tmp_path / "site-packages"
    plain.mkdir()
    assert checkout_state(plain) == unknown  # an installed wheel's folder
    (repo / "venv" / "site-packages").mkdir(parents=True)
    assert checkout_state(repo / "venv" / "site-packages") == unknown  # a wheel in a venv inside a checkout
    empty = tmp_path / "empty"
    empty.mkdir()
    _git(empty, "init", "-q")
    assert checkout_state(empty) == unknown  # no commit yet
    monkeypatch.setenv("PATH", str(tmp_path / "no-git-here"))
    assert checkout_state(repo) == unknown


def test_this_checkout_s_commit_is_head():
    state = checkout_state()
    assert state["commit"] == _checkout_commit()
    assert state["dirty"] in ((None,) if state["commit"] == "unknown" else (True, False))


def test_the_machine_is_the_cpu_model_and_the_flags_that_decide_precision(tmp_path):
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nmodel name\t: Intel(R) Xeon(R) Platinum 8480+\n"
                       "flags\t\t: fpu sse2 avx2 avx amx_tile fma avx512f avx512_bf16 amx_bf16 sha_ni\n\n"
                       "processor\t: 1\nmodel name\t: something else\nflags\t\t: avx512_vnni\n")
    assert machine(cpuinfo) == {"os": platform.platform(), "cpu": "Intel(R) Xeon(R) Platinum 8480+",
                                "cpu_flags": ["amx_bf16", "amx_tile", "avx", "avx2", "avx512_bf16", "avx512f", "fma"]}
    elsewhere = machine(tmp_path / "none")  # no /proc/cpuinfo: what platform says
    assert elsewhere["cpu_flags"] == []
    assert elsewhere["cpu"] == (platform.processor() or platform.machine() or "unknown")


def test_the_config_file_of_a_run_from_before_shows_only_what_it_recorded():
    text = config_file_text("old", build_config("pendulum-uniform"), OLD_RECORD)
    assert "torch 2.4.0, gymnasium 1.0.0, numpy 1.26.4, python 3.11.7" in text
    assert "commit" not in text and "None" not in text and "# os" not in text
    assert tomllib.loads(text)["agent"]["matmul"] == "float32"


def test_a_resume_under_another_precision_marks_the_run_mixed(tmp_path):
    with RunStore(tmp_path) as store:
        run_id = store.create_run(RunConfig())
        store.set_provenance(run_id, {"precision": "float32"})
        store.set_provenance(run_id, {"precision": "float32"})
        assert store.get_run(run_id).precision == "float32"
        store.set_provenance(run_id, {"precision": "bfloat16"})
        assert store.get_run(run_id).precision == "mixed"


def test_a_store_from_before_the_record_gains_its_columns(tmp_path):
    db = sqlite3.connect(tmp_path / "runs.sqlite")
    db.execute("CREATE TABLE runs (run_id TEXT PRIMARY KEY, created_at REAL NOT NULL, updated_at REAL NOT NULL,"
               " status TEXT NOT NULL, env_id TEXT NOT NULL, strategy TEXT NOT NULL, config_json TEXT NOT NULL,"
               " episodes INTEGER NOT NULL DEFAULT 0, steps INTEGER NOT NULL DEFAULT 0, last_return REAL,"
               " best_eval REAL, final_eval REAL, checkpoint_step INTEGER, message TEXT)")
    db.execute("INSERT INTO runs (run_id, created_at, updated_at, status, env_id, strategy, config_json)"
               " VALUES ('old', 0, 0, 'finished', 'Pendulum-v1', 'uniform', ?)", (RunConfig().model_dump_json(),))
    db.commit()
    db.close()
    with RunStore(tmp_path) as store:
        assert store.get_run("old").precision is None and store.get_run("old").to_dict()["provenance"] is None


def _run(store, seed, precision, matmul="auto"):
    config = RunConfig.model_validate({"agent": {"matmul": matmul}, "train": {"seed": seed}})
    run_id = store.create_run(config)
    if precision:
        store.set_provenance(run_id, {"precision": precision})
    for episode in range(1, 13):
        store.record(run_id, Episode(episode, episode * 200, float(-100 + seed + episode), 200, {"all": 1}, None, 1.0))
    store.record(run_id, Finished("finished", 2400, 12))
    return run_id


def test_compare_never_pools_runs_of_different_precision(tmp_path):
    with RunStore(tmp_path) as store:
        mixed = [_run(store, 0, "float32"), _run(store, 1, "bfloat16"), _run(store, 2, "float32"),
                 _run(store, 3, "bfloat16")]
        # Not recorded: a float32 config is float32 anywhere; an 'auto' one cannot be told.
        old = [_run(store, 0, None, "float32"), _run(store, 1, None, "float32"), _run(store, 0, None)]
        result = compare_groups(store, {"base": old[:2], "mixed": mixed, "old auto": old[2:]}, "base", options=Options(resamples=200))
    rows = {row.name: row for row in result.rows}
    assert set(rows) == {"base", "mixed · float32", "mixed · bfloat16", "old auto"}
    assert rows["mixed · float32"].run_ids == (mixed[0], mixed[2]) and rows["mixed · float32"].precision == "float32"
    assert rows["mixed · bfloat16"].run_ids == (mixed[1], mixed[3])
    assert rows["base"].precision == "float32" and rows["old auto"].precision == "unrecorded"
    assert any("mixed: runs with float32 and bfloat16 products" in note for note in result.notes)
    with RunStore(tmp_path) as store, pytest.raises(CompareError, match="'mixed · float32', 'mixed · bfloat16'"):
        compare_groups(store, {"mixed": mixed, "base": old[:2]}, "mixed", options=Options(resamples=200))


@pytest.mark.slow
def test_compare_names_the_precision_in_its_table_and_records(tmp_path):
    with RunStore(tmp_path) as store:
        a = [_run(store, s, "float32") for s in range(3)]
        b = [_run(store, s, "float32", matmul="float32") for s in range(3)]
    out = run_cli("compare", *a, *b, "--json", runs_dir=tmp_path)
    assert out.returncode == 0, out.stderr
    records = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    assert records and {r["precision"] for r in records} == {"float32"}
    table = run_cli("compare", *a, *b, runs_dir=tmp_path)
    assert "float32 products" in table.stdout


@pytest.mark.parametrize("agent, strategy, loss, critic", [
    ({}, {"kind": "uniform"}, "mse", "the only one"),
    ({"algorithm": "td3"}, {"kind": "lap"}, "huber", "first of two"),
    ({"algorithm": "td3"}, {"kind": "per"}, "mse", "first of two"),
])
def test_a_run_records_the_loss_its_strategy_implies_and_the_critic_its_value_check_reads(agent, strategy, loss,
                                                                                           critic):
    config = RunConfig.model_validate({"agent": agent, "buffer": {"strategy": strategy}})
    recorded = provenance(config)
    assert (recorded["critic_loss"], recorded["value_critic"]) == (loss, critic)
