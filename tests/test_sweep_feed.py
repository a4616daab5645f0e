"""Following a sweep read-only: the band over seeds, incremental polls, a rewound trial, and a
reader that never writes."""

import math
import sqlite3
import statistics

import numpy as np
import pytest
from scipy.stats import t as student_t
from sweep_helpers import SWEEP_ID, make_sweep, record_episodes, run_id_of, trial_return

from app.store import RunStore, StoreError
from app.sweeps.curves import seed_band
from app.sweeps.feed import SweepFeed
from app.sweeps.read_only_store import ReadOnlyStore
from ddpg.configuration.builder import build_config
from ddpg.run.events import Episode


def test_band_averages_the_trials_that_reached_each_episode():
    a, b, c = [1.0, 3.0, 5.0, 7.0], [2.0, 2.0, 8.0, 0.0], [4.0, 6.0]
    band = seed_band([a, [], b, c], window=2)  # [] is a trial not started
    smooth = {"a": [1, 2, 4, 6], "b": [2, 2, 5, 4], "c": [4, 5]}  # trailing means of 2, by hand
    assert band.episode.tolist() == [1, 2, 3, 4] and band.seeds.tolist() == [3, 3, 2, 2]
    for i in range(4):
        values = [s[i] for s in smooth.values() if len(s) > i]
        half = student_t.ppf(0.975, len(values) - 1) * statistics.stdev(values) / math.sqrt(len(values))
        assert band.mean[i] == pytest.approx(statistics.mean(values))
        assert (band.low[i], band.high[i]) == pytest.approx((statistics.mean(values) - half, statistics.mean(values) + half))
    one = seed_band([[5.0, 7.0]])
    assert one.mean.tolist() == [5.0, 6.0] and np.isnan(one.low).all() and one.seeds.tolist() == [1, 1]
    assert len(seed_band([[], []])) == 0


def _returns_in_store(runs_dir, trial):
    with sqlite3.connect(runs_dir / "runs.sqlite") as db:
        return [r for (r,) in db.execute("SELECT return FROM episodes WHERE run_id = ? ORDER BY episode",
                                         (run_id_of(trial),))]


def test_polls_read_only_what_moved_and_follow_a_rewound_trial(runs_dir):
    make_sweep(runs_dir)
    with ReadOnlyStore(runs_dir) as reader, RunStore(runs_dir) as writer:
        feed = SweepFeed(reader, SWEEP_ID)
        first = feed.poll()
        assert first.trials == set(range(6)) and first.configurations == {"uniform", "softmax"}
        assert not feed.poll()  # nothing written: nothing read
        version = feed.version

        reads = []
        original = reader.returns
        reader.returns = lambda run_id, after, upto: reads.append((run_id, after, upto)) or original(run_id, after, upto)
        record_episodes(writer, run_id_of(2), 2, 13, 14)
        changes = feed.poll()
        assert changes.trials == {2} and changes.configurations == {"uniform"}
        assert reads == [(run_id_of(2), 11, 14)]  # the two new rows, and the last known one again
        assert feed.returns[2] == _returns_in_store(runs_dir, 2) and feed.version == version + 1

        # A resumed trial drops the rows after its checkpoint (episode 10) and replays them
        # with other returns; between two polls it may even get past where it was.
        writer.rewind(run_id_of(2), 10 * 200, 10)
        for ep in range(11, 16):
            writer.record(run_id_of(2), Episode(ep, ep * 200, trial_return(2, ep) - 100, 200, {"all": ep * 200}, None, 400.0))
        feed.poll()
        assert feed.returns[2] == _returns_in_store(runs_dir, 2)
        assert feed.returns[2][10] == trial_return(2, 11) - 100
        assert feed.bands["uniform"].seeds[14] == 3


def test_the_reader_never_writes(runs_dir):
    with RunStore(runs_dir) as store:  # a store with runs but no sweep tables yet
        store.create_run(build_config("pendulum-uniform"), run_id="plain-run")
    with ReadOnlyStore(runs_dir) as reader:
        assert reader.sweeps() == []
        with pytest.raises(StoreError, match="no sweep 'sweep-x'.*has no sweeps"):
            reader.get("sweep-x")
        with pytest.raises(sqlite3.OperationalError, match="readonly"):
            reader.db.execute("CREATE TABLE sweeps (x)")
    with sqlite3.connect(runs_dir / "runs.sqlite") as db:
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    assert "sweeps" not in tables and "trials" not in tables
    with pytest.raises(StoreError, match="no run store"):
        ReadOnlyStore(runs_dir.parent / "elsewhere")
