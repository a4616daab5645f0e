"""Stored runs of an env this machine cannot make still list, export and compare; resume and
view refuse them naming the env and what is missing, and so does run a config of one, which
validates and lists (a MuJoCo preset where MuJoCo is missing). Through the installed entry point."""

import json
import os
import shutil
import sqlite3
from pathlib import Path

import pytest
from conftest import TINY, run_cli

from ddpg.checkpoints.files import LATEST, load_checkpoint, save_checkpoint
from ddpg.configuration.models import RunConfig, stored_config
from ddpg.run.preflight import PreflightError, check_env

pytestmark = pytest.mark.slow  # the CLI through its entry point

SITE = Path(__file__).resolve().parent / "envless_site"

# env id -> what the refusal names: a registered env whose package is missing, and an id
# this machine's gymnasium does not know at all
UNUSABLE = {"Missing-v0": "No module named 'not_installed_pkg'",
            "Unknown-v0": "not a registered gymnasium environment"}


@pytest.fixture(autouse=True)
def _missing_env_registered(monkeypatch):
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(SITE), os.environ.get("PYTHONPATH")])))


@pytest.fixture(scope="module")
def pendulum_store(tmp_path_factory) -> Path:
    """Two tiny Pendulum runs of different strategies, long enough to compare, made once."""
    runs_dir = tmp_path_factory.mktemp("pendulum") / "runs"
    for strategy in ("uniform", "softmax"):
        out = run_cli("run", "--no-ui", "--episodes", "10", "--strategy", strategy, *TINY, runs_dir=runs_dir)
        assert out.returncode == 0, out.stderr
    return runs_dir


def moved_to(env_id: str, store: Path, runs_dir: Path) -> list[str]:
    """A copy of ``store`` whose runs name ``env_id``, in the store and in their checkpoints,
    as if trained on another machine; the runs count as interrupted. Returns their ids."""
    shutil.copytree(store, runs_dir)
    with sqlite3.connect(runs_dir / "runs.sqlite") as db:
        rows = db.execute("SELECT run_id, config_json FROM runs ORDER BY run_id").fetchall()
        for run_id, config_json in rows:
            data = json.loads(config_json)
            data["env"]["id"] = env_id
            db.execute("UPDATE runs SET config_json = ?, env_id = ?, status = 'interrupted' WHERE run_id = ?",
                       (json.dumps(data), env_id, run_id))
            checkpoint = runs_dir / run_id / LATEST
            _, meta, state = load_checkpoint(checkpoint)
            save_checkpoint(checkpoint, stored_config(json.dumps(data)), meta, state)
    db.close()
    return [run_id for run_id, _ in rows]


@pytest.mark.parametrize("env_id", UNUSABLE)
def test_runs_export_and_compare_open_runs_of_an_env_not_installed(pendulum_store, tmp_path, env_id):
    runs_dir = tmp_path / "runs"
    ids = moved_to(env_id, pendulum_store, runs_dir)

    out = run_cli("runs", "--json", runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    assert [json.loads(line)["env_id"] for line in out.stdout.splitlines()] == [env_id, env_id]

    target = tmp_path / "episodes.csv"
    out = run_cli("export", *ids, "--csv", str(target), runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    assert target.read_text().count(env_id) >= 2

    out = run_cli("compare", *ids, "--json", runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    assert len(out.stdout.splitlines()) >= 2


@pytest.mark.parametrize("env_id", UNUSABLE)
def test_resume_and_view_say_which_env_cannot_be_made_and_change_nothing(pendulum_store, tmp_path, env_id):
    runs_dir = tmp_path / "runs"
    run_id = moved_to(env_id, pendulum_store, runs_dir)[0]
    before = (runs_dir / "runs.sqlite").read_bytes()
    gif = tmp_path / "policy.gif"
    for command in (["resume", run_id, "--no-ui"], ["view", run_id, "--gif", str(gif)]):
        out = run_cli(*command, runs_dir=runs_dir)
        assert out.returncode == 2, out.stderr
        assert f"env.id: {env_id!r}" in out.stderr and UNUSABLE[env_id] in out.stderr, out.stderr
        assert "Traceback" not in out.stderr + out.stdout
    assert not gif.exists()
    assert (runs_dir / "runs.sqlite").read_bytes() == before


def test_a_stored_config_skips_only_the_env_check():
    data = RunConfig().model_dump(mode="json")
    data["env"]["id"] = "Unknown-v0"
    assert stored_config(json.dumps(data)).env.id == "Unknown-v0"
    with pytest.raises(PreflightError) as info:
        check_env("Unknown-v0")
    assert info.value.lines[0].startswith("env.id: 'Unknown-v0' is not a registered")
    data["agent"]["gamma"] = 2
    with pytest.raises(ValueError, match="agent.gamma"):
        stored_config(json.dumps(data))


def test_a_registered_env_that_cannot_be_made_here_is_a_valid_config_that_cannot_run(tmp_path):
    """As a MuJoCo preset where MuJoCo is missing: it lists, but a run of it exits 2 naming
    env.id and what is missing, before anything is written."""
    presets = tmp_path / "presets"
    presets.mkdir()
    (presets / "elsewhere.toml").write_text('[env]\nid = "Missing-v0"\n')
    out = run_cli("presets", "--json", env={**os.environ, "DDPG_TUI_PRESETS_DIR": str(presets)})
    assert out.returncode == 0, out.stderr
    assert [(r["name"], r["env"], r.get("error")) for r in map(json.loads, out.stdout.splitlines())] == [
        ("elsewhere", "Missing-v0", None)]

    runs_dir = tmp_path / "runs"
    for args in (["--env", "Missing-v0"], ["--preset", str(presets / "elsewhere.toml")]):
        out = run_cli("run", "--no-ui", *args, *TINY, runs_dir=runs_dir)
        assert out.returncode == 2, out.stderr
        assert "env.id: 'Missing-v0' cannot be created here" in out.stderr, out.stderr
        assert UNUSABLE["Missing-v0"] in out.stderr and "Traceback" not in out.stderr + out.stdout
        assert not runs_dir.exists()
