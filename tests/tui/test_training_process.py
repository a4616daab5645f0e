"""The training child: events over the queue, and every way it can die without a Finished."""

from __future__ import annotations

import os
import sys
import time

import pytest
from tui_helpers import tiny_config

from app.store import RunStore
from app.training_child import redirect_output
from app.training_process import RecordedRun, TrainingProcess
from ddpg.run.events import Finished

pytestmark = pytest.mark.slow  # training children


def raising_child(config_json, events, running, stop, log_path, *rest):
    redirect_output(log_path)
    raise MemoryError("cannot allocate the replay buffer")  # before any event, as at start-up


def exiting_child(config_json, events, running, stop, log_path, *rest):
    redirect_output(log_path)
    print("native code aborted", file=sys.stderr, flush=True)
    os._exit(3)


def drain(process: TrainingProcess, timeout: float = 30.0) -> list:
    events, deadline = [], time.monotonic() + timeout
    while process.active and time.monotonic() < deadline:
        events += process.poll()
        time.sleep(0.05)
    return events


def test_a_child_that_exits_silently_is_reported_failed_with_its_last_words(runs_dir):
    with RunStore(runs_dir) as store:
        run = RecordedRun(store, tiny_config(), target=exiting_child).start()
        events = []
        deadline = time.monotonic() + 30
        while run.active and time.monotonic() < deadline:
            events += run.pump()
            time.sleep(0.05)
        (finished,) = events
        assert finished.status == "failed"
        assert "exited with code 3" in finished.message and "native code aborted" in finished.message
        assert store.get_run(run.run_id).status == "failed"
        run.process.close()


def test_an_exception_in_the_child_is_not_a_crash_of_the_parent(tmp_path):
    process = TrainingProcess(tiny_config(), log_path=tmp_path / "log.txt", target=raising_child)
    process.start()
    events = drain(process)
    assert isinstance(events[-1], Finished) and events[-1].status == "failed"
    assert "exited with code 1" in events[-1].message and "MemoryError" in events[-1].message
    process.close()


def test_the_real_child_streams_a_whole_run(tmp_path):
    process = TrainingProcess(tiny_config(steps=400), log_path=tmp_path / "log.txt", checkpoint_dir=tmp_path)
    process.start()
    events = drain(process, timeout=60)
    names = [e.name for e in events]
    assert names[0] == "run_started" and names[-1] == "finished" and events[-1].status == "finished"
    assert names.count("episode") == 2 and "update" in names and "eval" in names
    process.close()
    assert process._process.exitcode == 0
