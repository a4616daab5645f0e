"""``tune --confirm``: the best trial against its base and another preset, on fresh seeds,
paired by seed, as a sweep that a second ask reports without training again."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli
from test_tune import SHORT, STEPS, _db, _lines, _returns, _trials

pytestmark = pytest.mark.slow  # the CLI, its training processes

SPACE = f"""
description = "two betas, neither the base's"
base = "pendulum-softmax"
seeds = 1
trials = 2
base_first = false
[set]
"train.steps" = {STEPS}
[[params]]
field = "buffer.strategy.beta"
choices = [0.1, 100.0]
"""
FRESH = 3


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> tuple[Path, str]:
    runs_dir = tmp_path_factory.mktemp("runs")
    space = runs_dir.parent / "two-betas.toml"
    space.write_text(SPACE)
    done = run_cli("tune", str(space), *SHORT, "--json", runs_dir=runs_dir)
    assert done.returncode == 0, done.stderr
    return runs_dir, _lines(done)[-1]["study_id"]


@pytest.fixture(scope="module")
def confirmed(study):
    runs_dir, study_id = study
    done = run_cli("tune", "--confirm", study_id, "--seeds", str(FRESH), "--against", "pendulum-uniform", "--json",
                   "--population", str(3 * FRESH), runs_dir=runs_dir)  # one process trains all nine
    assert done.returncode == 0, done.stderr
    return done, _lines(done)


def _sweep_runs(runs_dir: Path) -> list[sqlite3.Row]:
    with _db(runs_dir) as db:
        return db.execute("SELECT t.configuration, t.seed, r.run_id, r.status, r.config_json FROM trials t "
                          "JOIN runs r USING (run_id) ORDER BY t.trial").fetchall()


def _final(runs_dir: Path, run_id: str) -> float:
    return float(np.mean(_returns(runs_dir, run_id)[-10:]))


def test_the_best_trains_again_on_fresh_seeds_beside_the_base_and_the_preset_on_the_study_budget(study, confirmed):
    runs_dir, study_id = study
    trials = _trials(runs_dir)
    best = max(trials, key=lambda t: t["value"])
    with _db(runs_dir) as db:
        (grid,) = db.execute("SELECT grid FROM sweeps").fetchone()
        best_run_config = json.loads(db.execute("SELECT r.config_json FROM study_runs s JOIN runs r USING (run_id) "
                                                "WHERE s.trial = ?", (best["trial"],)).fetchone()[0])
    assert grid == f"confirm {study_id}"
    runs = _sweep_runs(runs_dir)
    assert [(r["configuration"], r["seed"]) for r in runs] == [
        (name, seed) for name in ("best", "pendulum-softmax", "pendulum-uniform") for seed in (1, 2, 3)]
    assert all(r["status"] == "finished" for r in runs)
    configs = {(r["configuration"], r["seed"]): json.loads(r["config_json"]) for r in runs}
    for seed in (1, 2, 3):
        best_config = configs["best", seed]
        assert best_config["train"]["seed"] == seed
        assert {**best_config, "description": "", "train": {**best_config["train"], "seed": 0}} == {
            **best_run_config, "description": "", "train": {**best_run_config["train"], "seed": 0}}
        assert configs["pendulum-softmax", seed]["buffer"]["strategy"] == {"kind": "softmax", "beta": 1.0}
        assert configs["pendulum-uniform", seed]["buffer"]["strategy"]["kind"] == "uniform"
        assert {c["train"]["steps"] for (_, s), c in configs.items() if s == seed} == {STEPS}  # the study's budget


def test_each_verdict_is_the_paired_difference_of_final_returns_holm_adjusted(study, confirmed):
    runs_dir, _ = study
    _, lines = confirmed
    final = {}
    for r in _sweep_runs(runs_dir):
        final.setdefault(r["configuration"], {})[r["seed"]] = _final(runs_dir, r["run_id"])
    (verdict_line,) = [line for line in lines if line.get("event") == "confirmation"]
    verdicts = {v["contender"]: v for v in verdict_line["verdicts"]}
    assert set(verdicts) == {"pendulum-softmax", "pendulum-uniform"}
    for name, v in verdicts.items():
        differences = [final["best"][seed] - final[name][seed] for seed in (1, 2, 3)]
        assert (v["design"], v["n_pairs"]) == ("paired", FRESH)
        assert v["diff"] == pytest.approx(np.mean(differences))
        assert v["ci_low"] <= v["diff"] <= v["ci_high"]
        assert v["p"] <= v["p_holm"] <= 1.0
        wins = np.mean([1.0 if d > 0 else 0.5 if d == 0 else 0.0 for d in differences])
        assert v["p_best_better"] == pytest.approx(wins)
    assert {line["configuration"] for line in lines if "configuration" in line} == {
        "best", "pendulum-softmax", "pendulum-uniform"}  # compare --json's lines come first


def test_asking_again_reports_the_same_confirmation_without_training(study, confirmed):
    runs_dir, study_id = study
    _, lines = confirmed
    before = [(r["run_id"], len(_returns(runs_dir, r["run_id"]))) for r in _sweep_runs(runs_dir)]
    again = run_cli("tune", "--confirm", study_id, "--seeds", str(FRESH), "--against", "pendulum-uniform", "--json",
                    runs_dir=runs_dir)
    assert again.returncode == 0, again.stderr
    assert _lines(again)[-1] == lines[-1]
    assert [(r["run_id"], len(_returns(runs_dir, r["run_id"]))) for r in _sweep_runs(runs_dir)] == before
    table = run_cli("tune", "--confirm", study_id, "--seeds", str(FRESH), "--against", "pendulum-uniform",
                    runs_dir=runs_dir)
    assert table.returncode == 0, table.stderr
    assert "best - pendulum-uniform: " in table.stdout and "paired over 3 seeds" in table.stdout


@pytest.mark.parametrize("args, message", [
    (["--confirm", "study-nope"], "no study 'study-nope'"),
    (["--confirm", "STUDY", "--steps", "100"], "--steps: a confirmation trains on the study's budget"),
    (["--confirm", "STUDY", "--against", "bipedal-uniform"], "--against bipedal-uniform: trains BipedalWalker-v3"),
    (["--confirm", "STUDY", "--against", "no-such-preset"], "--against"),
    (["--confirm", "STUDY", "--against", "pendulum-softmax"], "each preset counts once"),
    (["SPACE", "--against", "pendulum-uniform"], "--against: only with --confirm"),
])
def test_bad_confirmations_exit_2_naming_the_option_and_write_nothing(study, confirmed, args, message):
    runs_dir, study_id = study
    sweeps_before = _sweep_runs(runs_dir)
    space = "pendulum-softmax-beta"
    done = run_cli("tune", *(study_id if a == "STUDY" else space if a == "SPACE" else a for a in args),
                   runs_dir=runs_dir)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr
    assert _sweep_runs(runs_dir) == sweeps_before
