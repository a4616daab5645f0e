"""`ddpg-tui eval RUN`: a stored run's best or final policy scored on noise-free episodes, through
the real entry point. On the run's own final-evaluation seeds it gives the returns its
final_eval recorded, to the float; it reads the store and writes nothing; bad input exits 2
saying what exists."""

from __future__ import annotations

import hashlib
import json

import pytest

from conftest import TINY, run_cli

pytestmark = pytest.mark.slow  # the real entry point, in subprocesses


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    runs = tmp_path_factory.mktemp("eval") / "runs"
    out = run_cli("run", "--no-ui", "--json", "--preset", "pendulum-uniform", *TINY, "--steps", "1000",
                  "--set", "train.final_eval_episodes=3", runs_dir=runs)
    assert out.returncode == 0, out.stderr
    events = [json.loads(line) for line in out.stdout.splitlines()]
    return runs, events[0]["run_id"], {e["policy"]: e for e in events if e["event"] == "final_eval"}


def _digest(runs):
    """The database file, and what its write-ahead log holds (a reader may create an empty one)."""
    wal = runs / "runs.sqlite-wal"
    return hashlib.sha256((runs / "runs.sqlite").read_bytes()).hexdigest(), wal.exists() and wal.stat().st_size


@pytest.mark.parametrize("policy", ["best", "final"])
def test_eval_gives_again_the_returns_the_final_evaluation_recorded(finished, policy):
    runs, run_id, recorded = finished
    before = _digest(runs)
    out = run_cli("eval", run_id, "--policy", policy, "--episodes", "3", "--json", runs_dir=runs)
    assert out.returncode == 0, out.stderr
    scored = json.loads(out.stdout)
    assert scored["returns"] == recorded[policy]["returns"]  # to the float
    assert (scored["mean_return"], scored["step"]) == (recorded[policy]["mean_return"], recorded[policy]["step"])
    assert (scored["low"], scored["high"]) == (recorded[policy]["low"], recorded[policy]["high"])
    assert _digest(runs) == before  # the store is only read


def test_other_seeds_fail_below_and_a_gif(finished, tmp_path):
    runs, run_id, recorded = finished
    gif = tmp_path / "best.gif"
    out = run_cli("eval", run_id, "--episodes", "2", "--env-seed", "77", "--gif", str(gif), "--fail-below", "1e9",
                  runs_dir=runs)
    assert out.returncode == 3, out.stderr
    assert "below --fail-below" in out.stderr and "from env seed 77" in out.stdout
    assert gif.read_bytes()[:6] in (b"GIF87a", b"GIF89a")


@pytest.mark.parametrize("args, message", [
    (["no-such-run"], "no run 'no-such-run'"),
    (["--set", "agent.tau=0.1"], "--set agent.tau: evaluation may set only env.id"),
    (["--set", "env.id=BipedalWalker-v3"], "observations of 24 and actions of 4; the policy takes 3 and gives 1"),
])
def test_bad_input_exits_2_and_says_what_exists(finished, args, message):
    runs, run_id, _ = finished
    target = args[:1] if args[0] == "no-such-run" else [run_id, *args]
    out = run_cli("eval", *target, runs_dir=runs)
    assert out.returncode == 2 and message in out.stderr, out.stderr
    if args[0] == "no-such-run":
        assert f"latest: {run_id}" in out.stderr


def test_a_run_without_its_policy_file_says_which_it_has(finished):
    runs, run_id, _ = finished
    best = runs / run_id / "best_policy.pt"
    kept = best.read_bytes()
    best.unlink()
    try:
        out = run_cli("eval", run_id, runs_dir=runs)
    finally:
        best.write_bytes(kept)
    assert out.returncode == 2
    assert f"run {run_id} has no best_policy.pt; it has final_policy.pt (--policy final)" in out.stderr


def test_runs_shows_and_runs_json_carries_the_best_and_the_last_evaluation(finished):
    runs, run_id, recorded = finished
    (row,) = [json.loads(line) for line in run_cli("runs", "--json", runs_dir=runs).stdout.splitlines()]
    assert row["best_step"] == recorded["best"]["step"] and row["best_eval"] >= row["last_eval"]
    assert row["last_eval"] == row["final_eval"]  # final_eval: the last periodic evaluation, by its older name
    for policy, event in recorded.items():
        summary = row["final_evals"][policy]
        assert {k: summary[k] for k in ("step", "episodes", "mean_return", "low", "high", "first_seed")} == {
            k: event[k] for k in ("step", "episodes", "mean_return", "low", "high", "first_seed")}
    table = run_cli("runs", runs_dir=runs).stdout  # piped: plain text, every column
    header, line = [text.split() for text in table.splitlines()[1:3]]
    assert line[0] == run_id and line[-2:] == [f"{row['best_eval']:,.1f}", f"{row['best_step']:,}"]
    assert line[-3] == f"{row['last_eval']:,.1f}" and " ".join(header).endswith("last eval best eval best step")
