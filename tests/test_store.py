import csv
import io
import math
import sqlite3

import pytest

from app.store import DB_NAME, RunStore, StoreError, export_csv
from app.tui.history import RunHistory
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Episode, Eval, Finished, Update


def fill_store(store: RunStore) -> str:
    config = RunConfig.model_validate({"buffer": {"strategy": {"kind": "stratified", "x": -0.5}}})
    run_id = store.create_run(config)
    store.record(run_id, Episode(1, 200, -1500.0, 200, {"good": 200, "bad": 0}, -math.inf, 150.0))
    store.record(run_id, Update(250, 50, 0.5, 3.0, -3.0))
    store.record(run_id, Episode(2, 400, -1200.0, 200, {"good": 200, "bad": 200}, -1400.0, 151.0))
    store.record(run_id, Eval(400, 2, -900.0, 10.0, -30.0, -35.0, (-890.0, -910.0)))
    store.record(run_id, Eval(600, 3, -950.0, 12.0, -31.0, -36.0, (-940.0, -960.0)))
    store.record(run_id, Finished("finished", 600, 3))
    return run_id


def test_rows_and_summary_columns(tmp_path):
    with RunStore(tmp_path) as store:
        run_id = fill_store(store)
        run = store.get_run(run_id)
        assert (run.status, run.episodes, run.steps, run.last_return) == ("finished", 2, 600, -1200.0)
        assert (run.best_eval, run.final_eval) == (-900.0, -950.0)
        assert run.strategy == "stratified x=-0.5 ratio=0.7"
        assert RunConfig.model_validate_json(run.config_json).buffer.strategy.x == -0.5
        episodes = store.episodes(run_id)
        assert [r["threshold"] for r in episodes] == [None, -1400.0]  # -inf is stored as NULL
        assert [u["critic_loss"] for u in store.updates(run_id)] == [0.5]
        assert store.integrity_ok()


def test_replayed_rows_overwrite_instead_of_doubling(tmp_path):
    with RunStore(tmp_path) as store:
        run_id = fill_store(store)
        store.record(run_id, Episode(2, 400, -1100.0, 200, {"good": 400, "bad": 0}, -1400.0, 151.0))
        assert [r["return"] for r in store.episodes(run_id)] == [-1500.0, -1100.0]


def test_export_csv_flattens_fill(tmp_path):
    with RunStore(tmp_path) as store:
        run_id = fill_store(store)
        out = io.StringIO()
        assert export_csv(store, [run_id], out) == 2
        rows = list(csv.DictReader(io.StringIO(out.getvalue())))
        assert [(r["episode"], r["return"], r["fill_good"], r["fill_bad"]) for r in rows] == [
            ("1", "-1500.0", "200", "0"), ("2", "-1200.0", "200", "200")]
        out = io.StringIO()
        assert export_csv(store, [run_id], out, evals=True) == 2
        with pytest.raises(StoreError):
            export_csv(store, [run_id, "missing"], io.StringIO())


@pytest.mark.parametrize("bad", ["../../etc/passwd", "a/b", "", "x" * 65, ".hidden"])
def test_run_ids_cannot_escape_the_runs_dir(tmp_path, bad):
    with RunStore(tmp_path) as store:
        with pytest.raises(StoreError):
            store.get_run(bad)
        with pytest.raises(StoreError):
            store.run_dir(bad)


def test_a_second_reader_sees_the_writer(tmp_path):
    with RunStore(tmp_path) as writer, RunStore(tmp_path) as reader:
        run_id = fill_store(writer)
        assert [r.run_id for r in reader.runs()] == [run_id]


def test_unwritable_runs_dir_is_reported(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(StoreError, match="cannot use runs dir"):
        RunStore(blocker / "runs")


def test_eval_rows_keep_how_many_states_the_value_check_used(tmp_path):
    with RunStore(tmp_path) as store:
        run_id = store.create_run(RunConfig())
        store.record(run_id, Eval(200, 1, -900.0, 10.0, -30.0, -35.0, (-900.0,), 114))
        store.record(run_id, Eval(400, 2, -800.0, 10.0, -30.0, math.nan, (-800.0,), 0))
        rows = store.evals(run_id)
        assert [(r["value_states"], r["discounted_return"]) for r in rows] == [(114, -35.0), (0, None)]
        out = io.StringIO()
        export_csv(store, [run_id], out, evals=True)
        assert [r["value_states"] for r in csv.DictReader(io.StringIO(out.getvalue()))] == ["114", "0"]
        history = RunHistory.from_store(store, run_id)  # the dashboard, opening a stored run
        assert [(e.value_states, e.discounted_return) for e in history.evals] == [(114, -35.0), (0, None)]


def _filled_store_without(tmp_path, table: str, column: str) -> str:
    """A filled store taken back to the table as it was before ``column``; its run id."""
    with RunStore(tmp_path) as store:
        run_id = fill_store(store)
    with sqlite3.connect(tmp_path / DB_NAME) as db:
        db.execute(f"ALTER TABLE {table} DROP COLUMN {column}")
    return run_id


def test_a_store_made_before_value_states_gets_the_column(tmp_path):
    run_id = _filled_store_without(tmp_path, "evals", "value_states")
    with RunStore(tmp_path) as store:
        assert [r["value_states"] for r in store.evals(run_id)] == [None, None]
        store.record(run_id, Eval(800, 4, -700.0, 9.0, -29.0, -33.0, (-700.0,), 57))
        assert [r["value_states"] for r in store.evals(run_id)] == [None, None, 57]
        assert store.integrity_ok()


def test_a_store_made_before_distance_gets_the_column_and_exports_it_empty(tmp_path):
    run_id = _filled_store_without(tmp_path, "episodes", "distance")
    with RunStore(tmp_path) as store:
        old = len(store.episodes(run_id))
        store.record(run_id, Episode(old + 1, 200 * (old + 1), -900.0, 200, {"good": 1, "bad": 1}, -1000.0, 150.0, 2.5))
        assert [r["distance"] for r in store.episodes(run_id)] == [None] * old + [2.5]
        out = io.StringIO()
        export_csv(store, [run_id], out)
        assert [r["distance"] for r in csv.DictReader(io.StringIO(out.getvalue()))] == [""] * old + ["2.5"]
        assert store.integrity_ok()


def test_a_restart_drops_the_rows_its_crashed_process_wrote_after_the_checkpoint(tmp_path):
    """The recorder of a resumed run rewinds the store to its checkpoint first: what the
    crashed process stored after it is gone before the resumed run trains a step, and stays
    gone where the resumed run stops short of where the crash was."""
    from app.recording import RunRecorder
    from ddpg.run.events import Checkpoint, RunStarted

    def started(step=0, episode=0):
        return RunStarted("Pendulum-v1", "uniform", 3, 1, 1000, None, 0, step, episode)

    def episode(n, ret):
        return Episode(n, 200 * n, ret, 200, {"all": 200 * n}, None, 1.0)

    with RunStore(tmp_path) as store:
        run_id = store.create_run(RunConfig())
        crashed = RunRecorder(store, run_id, tensorboard=False)
        for e in [started(), episode(1, -10.0), Checkpoint(200, 1, "x"), episode(2, -20.0),
                  Update(450, 50, 9.0, 9.0, 9.0), Eval(400, 2, -5.0, 1.0, 0.0, 0.0, (-5.0,)), episode(3, -30.0)]:
            crashed(e)  # killed here: no Finished
        resumed = RunRecorder(store, run_id, tensorboard=False)
        resumed(started(200, 1))
        assert [r["episode"] for r in store.episodes(run_id)] == [1]
        row = store.get_run(run_id)
        assert (row.status, row.steps, row.episodes, row.last_return) == ("running", 200, 1, -10.0)
        for e in [episode(2, -21.0), Finished("interrupted", 400, 2, "stopped")]:
            resumed(e)
        assert [(r["episode"], r["return"]) for r in store.episodes(run_id)] == [(1, -10.0), (2, -21.0)]
        assert store.evals(run_id) == [] and store.updates(run_id) == []  # from after the checkpoint: dropped


NEWEST_FIRST = "SELECT * FROM runs ORDER BY created_at DESC, run_id DESC LIMIT 50"


def _plan(db, query: str) -> str:
    return " / ".join(row[3] for row in db.execute(f"EXPLAIN QUERY PLAN {query}"))


def test_a_store_made_before_the_indexes_gets_them_on_open(tmp_path):
    with RunStore(tmp_path) as store:
        run_id = fill_store(store)
    db = sqlite3.connect(tmp_path / DB_NAME)
    for (name,) in db.execute("SELECT name FROM sqlite_master WHERE type = 'index' AND sql IS NOT NULL").fetchall():
        db.execute(f"DROP INDEX {name}")
    db.commit()
    assert "TEMP B-TREE" in _plan(db, NEWEST_FIRST)  # as an old store was: every run read and sorted
    db.close()
    with RunStore(tmp_path) as store:
        plan = _plan(store.db, NEWEST_FIRST)
        assert "USING INDEX" in plan and "TEMP B-TREE" not in plan, plan
        assert "USING COVERING INDEX" in _plan(store.db, "SELECT count(*), max(updated_at) FROM runs")
        assert [r.run_id for r in store.newest_runs(5)] == [run_id]
        assert store.integrity_ok()


def test_newest_runs_pages_through_every_run_once_newest_first(tmp_path):
    with RunStore(tmp_path) as store:
        with store.transaction():
            for i in range(7):  # runs 2k and 2k+1 share a creation time: the run id orders them
                store.insert_run(f"run-{i}", RunConfig(), "finished", 1000.0 + i // 2)
        pages = [store.newest_runs(3)]
        for _ in range(5):  # a page that repeated its last run would never run out
            if pages[-1]:
                pages.append(store.newest_runs(3, older_than=pages[-1][-1]))
        assert [len(page) for page in pages] == [3, 3, 1, 0]
        assert [r.run_id for page in pages for r in page] == [f"run-{i}" for i in range(6, -1, -1)]
        assert [r.run_id for r in store.newest_runs()] == [r.run_id for r in reversed(store.runs())]
        assert store.count_runs() == 7


def test_last_change_moves_with_each_write_and_names_the_runs_written(tmp_path):
    with RunStore(tmp_path) as store:
        assert store.last_change() == (0, None)
        first, second = store.create_run(RunConfig(), "run-a"), store.create_run(RunConfig(), "run-b")
        seen = store.last_change()
        assert seen[0] == 2 and store.last_change() == seen  # reading changes nothing
        store.record(first, Episode(1, 200, -900.0, 200, {"all": 200}, None, 150.0))
        now = store.last_change()
        assert now[0] == 2 and now[1] > seen[1]
        assert [r.run_id for r in store.runs_changed_since(now[1])] == [first]
        assert {r.run_id for r in store.runs_changed_since(seen[1])} == {first, second}


def test_episode_columns_reads_many_runs_at_once_as_each_run_alone(tmp_path, monkeypatch):
    import app.store

    monkeypatch.setattr(app.store, "IN_CHUNK", 2)  # five runs in three queries
    with RunStore(tmp_path) as store:
        run_ids = [fill_store(store) for _ in range(4)]
        for k, run_id in enumerate(run_ids):
            store.record(run_id, Episode(3, 600, -100.0 * k, 200, {"all": 600}, None, 150.0, float(k)))
        run_ids.append(store.create_run(RunConfig()))  # no episodes yet
        returns = store.episode_columns(run_ids, "return")
        assert returns == {r: [row["return"] for row in store.episodes(r)] for r in run_ids}
        assert returns[run_ids[1]] == [-1500.0, -1200.0, -100.0] and returns[run_ids[-1]] == []
        assert store.episode_columns(run_ids[:2], "distance") == {r: [None, None, float(k)]
                                                                   for k, r in enumerate(run_ids[:2])}
        with pytest.raises(ValueError, match="return or distance"):
            store.episode_columns(run_ids, "fill_json")


def test_record_all_stores_what_record_stores_in_one_transaction(tmp_path):
    events = [Episode(1, 200, -1500.0, 200, {"all": 200}, None, 150.0), Update(250, 50, 0.5, 3.0, -3.0),
              Eval(400, 2, -900.0, 10.0, -30.0, -35.0, (-890.0, -910.0)), Finished("finished", 400, 2)]

    def rows(store, run_id):
        run = store.get_run(run_id)
        return ((run.status, run.episodes, run.steps, run.last_return, run.best_eval, run.final_eval),
                [tuple(r)[1:] for r in store.episodes(run_id) + store.evals(run_id) + store.updates(run_id)])

    with RunStore(tmp_path / "one") as one, RunStore(tmp_path / "all") as many:
        one.create_run(RunConfig(), "run")
        for event in events:
            one.record("run", event)
        many.create_run(RunConfig(), "run")
        many.record_all("run", events)
        assert rows(many, "run") == rows(one, "run")

        broken = [Episode(3, 600, -1.0, 200, {"all": 600}, None, 150.0),
                  Episode(4, 800, -1.0, 200, {"all": object()}, None, 150.0)]  # its fill is no JSON
        with pytest.raises(TypeError):
            many.record_all("run", broken)
        assert rows(many, "run") == rows(one, "run")  # neither episode: all or nothing
