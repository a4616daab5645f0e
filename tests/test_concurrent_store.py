"""Several training processes writing to one runs dir lose no rows and never see
'database is locked'."""

import multiprocessing as mp

import pytest

from app.store import RunStore
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Episode, Eval, Finished, Update

pytestmark = pytest.mark.slow  # training processes writing at once

WRITERS, EPISODES = 4, 150


def write_run(runs_dir: str, errors) -> None:
    try:
        with RunStore(runs_dir) as store:
            run_id = store.create_run(RunConfig())
            for ep in range(1, EPISODES + 1):
                store.record(run_id, Episode(ep, ep * 200, -float(ep), 200, {"all": ep * 200}, None, 100.0))
                store.record(run_id, Update(ep * 200, 200, 0.1, 0.2, 0.3))
                if ep % 10 == 0:
                    store.record(run_id, Eval(ep * 200, ep, -1.0, 0.0, -1.0, -1.0, (-1.0,)))
            store.record(run_id, Finished("finished", EPISODES * 200, EPISODES))
    except Exception as exc:  # reported to the parent, which asserts there were none
        errors.put(repr(exc))


def test_parallel_writers_lose_nothing(tmp_path):
    ctx = mp.get_context("spawn")
    errors = ctx.Queue()
    procs = [ctx.Process(target=write_run, args=(str(tmp_path), errors)) for _ in range(WRITERS)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=120)
        assert p.exitcode == 0
    assert errors.empty(), errors.get()
    with RunStore(tmp_path) as store:
        runs = store.runs()
        assert len(runs) == WRITERS
        for run in runs:
            assert run.status == "finished" and run.episodes == EPISODES
            assert [r["episode"] for r in store.episodes(run.run_id)] == list(range(1, EPISODES + 1))
            assert len(store.updates(run.run_id)) == EPISODES
            assert len(store.evals(run.run_id)) == EPISODES // 10
        assert store.integrity_ok()
