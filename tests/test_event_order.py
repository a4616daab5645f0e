"""Event order of `--json` (docs/cli.md, "Headless output"): a fresh run, a stopped and
resumed run and a population, each through the real entry point, checked over the whole stream.

The rule: events come in step order. Every event carries a step (run_started its
`start_step`) except final_eval, whose `step` names the policy it scores. The episode that ends
at a step comes before the evaluation taken there (so an evaluation counts the episodes emitted
before it, and every episode after it ends at a later step), the checkpoint after both, each
checkpoint once; a run's finished is its last event."""

import json
import signal
import subprocess
from collections import defaultdict
from pathlib import Path

import pytest
from conftest import CLI, TINY, run_cli

pytestmark = pytest.mark.slow  # the CLI through its entry point

# Pendulum's episodes are 200 steps: episodes end at 200, 400, ..., evaluations every 300
# steps come mid-episode (300, 900) and at an episode's end (600), and the last episode (4
# of 800 steps) falls on a periodic checkpoint, where the run's final checkpoint is due too.
RUN = ["--no-ui", "--json", "--seed", "5", *TINY, "--set", "train.eval_every=300",
       "--set", "train.checkpoint_every=2"]


def step_of(event: dict) -> int | None:
    """The step an event was emitted at; None for final_eval (its step is its policy's)."""
    if event["event"] == "final_eval":
        return None
    return event["start_step"] if event["event"] == "run_started" else event["step"]


def check_event_order(events: list[dict], *, start_episode: int = 0) -> None:
    """The event-order rule over a whole stream (one run's, or a population's interleaved);
    ``start_episode``: where a resumed stream's runs restart (their run_started says so too)."""
    assert events, "no events"
    steps = [(i, e["event"], step_of(e)) for i, e in enumerate(events) if step_of(e) is not None]
    for (_, name_a, a), (i, name_b, b) in zip(steps, steps[1:]):
        assert b >= a, f"event {i} ({name_b} at step {b}) after {name_a} at step {a}: {events[i]}"
    assert events[-1]["event"] == "finished"
    by_run: dict[str, list[dict]] = defaultdict(list)
    for e in events:
        by_run[e["run_id"]].append(e)
    for run_id, run in by_run.items():
        assert run[0]["event"] == "run_started" and run[0]["start_episode"] == start_episode, run_id
        assert [e["event"] for e in run].count("finished") == 1 and run[-1]["event"] == "finished", run_id
        checkpoints = [e["step"] for e in run if e["event"] == "checkpoint"]
        assert len(checkpoints) == len(set(checkpoints)), f"{run_id}: a checkpoint twice: {checkpoints}"
        episodes, last_eval = start_episode, None
        for e in run:
            if e["event"] == "episode":
                episodes += 1
                assert e["episode"] == episodes
                assert last_eval is None or e["step"] > last_eval["step"], \
                    f"{run_id}: episode {e['episode']} ends at step {e['step']}, after the evaluation at {last_eval}"
            elif e["event"] == "eval":
                assert e["episode"] == episodes, f"{run_id}: eval at step {e['step']} before the episode ending there"
                last_eval = e
            elif e["event"] == "policy_saved" and e["kind"] == "best":
                assert last_eval is not None and e["step"] == last_eval["step"]
            elif e["event"] == "final_eval":
                assert e["step"] <= run[-1]["step"]
        for i, c in enumerate(run):  # a checkpoint holds its step's episode end and evaluation
            if c["event"] == "checkpoint":
                late = [e for e in run[i:] if e["event"] in ("episode", "eval") and e["step"] <= c["step"]]
                assert not late, f"{run_id}: after the checkpoint at step {c['step']}: {late}"


def json_lines(text: str) -> list[dict]:
    return [json.loads(line) for line in text.splitlines()]


def test_event_order_of_a_fresh_run(tmp_path: Path):
    out = run_cli("run", *RUN, "--steps", "800", runs_dir=tmp_path)
    assert out.returncode == 0, out.stderr
    events = json_lines(out.stdout)
    check_event_order(events)
    assert [e["step"] for e in events if e["event"] == "checkpoint"] == [400, 800]
    assert [e["step"] for e in events if e["event"] == "eval"] == [300, 600, 800]


def test_event_order_of_a_stopped_and_resumed_run(tmp_path: Path):
    # Stopped after an episode (a graceful stop checkpoints at that episode's end), resumed
    # to its planned 1,200 steps: each stream by the rule, and the two as one.
    proc = subprocess.Popen([CLI, "run", *RUN, "--steps", "1200", "--set", "train.checkpoint_every=1",
                             "--runs-dir", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            text=True)
    first = []
    for line in proc.stdout:
        first.append(json.loads(line))
        if first[-1]["event"] == "episode" and first[-1]["episode"] == 2:
            proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=120) == 130
    check_event_order(first)
    stop = first[-1]
    assert stop["status"] == "interrupted"
    assert (first[-2]["event"], first[-2]["step"]) == ("checkpoint", stop["step"])

    out = run_cli("resume", stop["run_id"], "--no-ui", "--json", runs_dir=tmp_path)
    assert out.returncode == 0, out.stderr
    resumed = json_lines(out.stdout)
    assert resumed[0]["start_step"] == stop["step"]
    check_event_order(resumed, start_episode=stop["episode"])
    assert resumed[-1]["status"] == "finished" and resumed[-1]["step"] == 1200
    both = first[:-1] + resumed[1:]  # as one run's stream: the stop's finished, the second run_started left out
    check_event_order(both)
    checkpoints = [e["step"] for e in both if e["event"] == "checkpoint"]
    assert checkpoints == list(range(200, 1201, 200))


def test_event_order_of_a_population(tmp_path: Path):
    out = run_cli("run", *RUN, "--steps", "800", "--population", "2", runs_dir=tmp_path)
    assert out.returncode == 0, out.stderr
    events = json_lines(out.stdout)
    assert len({e["run_id"] for e in events}) == 2
    check_event_order(events)  # the members step together: their interleaved stream too
    for run_id in {e["run_id"] for e in events}:
        assert [e["step"] for e in events if e["event"] == "checkpoint" and e["run_id"] == run_id] == [400, 800]
