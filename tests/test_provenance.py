"""Each run records what its machine resolved it to (product precision, library versions),
has a ``config.toml`` that trains it again, and compare never pools precisions."""

import json
import sqlite3
import tomllib

import gymnasium
import pytest
import torch

from app.compare import CompareError, compare_groups
from app.store import RunStore
from conftest import TINY, run_cli
from ddpg.config import RunConfig
from ddpg.device import bf16_products_available
from ddpg.events import Episode, Finished
from ddpg.presets import build_config
from ddpg.provenance import reproducing_config, resolved_precision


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
        assert run.to_dict()["provenance"] == recorded and run.to_dict()["precision"] == expected
        first_returns = [r["return"] for r in store.episodes(run.run_id)]
    config_file = runs_dir / run.run_id / "config.toml"
    text = config_file.read_text()
    assert f"# precision: {expected} hidden-layer products (agent.matmul was 'auto'" in text
    assert f"torch {torch.__version__}" in text
    written = tomllib.loads(text)
    assert written["agent"]["matmul"] == expected and written["agent"]["implementation"] == "fused"
    assert written["train"]["steps"] == 600 and written["agent"]["hidden"] == [32, 32]

    again = run_cli("run", "--preset", str(config_file), "--no-ui", "--no-tensorboard", runs_dir=runs_dir)
    assert again.returncode == 0, again.stderr
    with RunStore(runs_dir) as store:
        rerun = next(r for r in store.runs() if r.run_id != run.run_id)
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
        result = compare_groups(store, {"base": old[:2], "mixed": mixed, "old auto": old[2:]}, "base", resamples=200)
    rows = {row.name: row for row in result.rows}
    assert set(rows) == {"base", "mixed · float32", "mixed · bfloat16", "old auto"}
    assert rows["mixed · float32"].run_ids == (mixed[0], mixed[2]) and rows["mixed · float32"].precision == "float32"
    assert rows["mixed · bfloat16"].run_ids == (mixed[1], mixed[3])
    assert rows["base"].precision == "float32" and rows["old auto"].precision == "unrecorded"
    assert any("mixed: runs with float32 and bfloat16 products" in note for note in result.notes)
    with RunStore(tmp_path) as store, pytest.raises(CompareError, match="'mixed · float32', 'mixed · bfloat16'"):
        compare_groups(store, {"mixed": mixed, "base": old[:2]}, "mixed", resamples=200)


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
