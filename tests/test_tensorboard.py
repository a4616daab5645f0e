"""TensorBoard: the event-file format, read back by TensorBoard's own reader; the default
(each run's own folder), --no-tensorboard and --tensorboard DIR; run names and HParams as
TensorBoard's plugins parse them; runs, sweeps, populations, the dashboard's recording path,
bad paths and resumed runs."""

import json
import resource
import sqlite3
import struct
import subprocess
import time
from pathlib import Path

import pytest
from conftest import CLI, TINY, checkpoint_growth, run_cli
from hypothesis import given, settings
from hypothesis import strategies as st
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from tensorboard.backend.event_processing.plugin_event_multiplexer import EventMultiplexer
from tensorboard.compat.proto import event_pb2, summary_pb2
from tensorboard.compat.tensorflow_stub.pywrap_tensorflow import masked_crc32c as tb_masked_crc32c
from tensorboard.plugins.hparams import api_pb2, plugin_data_pb2
from tensorboard.plugins.hparams import metadata as hparams_metadata
from tensorboard.plugins.text import metadata as text_metadata
from tensorboard.util import tensor_util

from app.store import RunStore
from app.tensorboard import NAME_TAG, RunAbout, TensorBoardWriter, check_log_dir, dotted_fields, scalars
from app.tfevents import (HPARAMS_SUCCESS, crc32c, event, masked_crc32c, new_event_file_path, session_end_value,
                          session_start_value, text_value, tfrecord)
from ddpg.configuration.models import RunConfig
from ddpg.run.events import Checkpoint, Episode, Eval, Finished, RunStarted, Update


def f32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


def read(folder: Path) -> EventAccumulator:
    acc = EventAccumulator(str(folder), size_guidance={"scalars": 0, "tensors": 0})  # keep every point
    acc.Reload()
    return acc


def run_name(acc: EventAccumulator) -> str:
    return tensor_util.make_ndarray(acc.Tensors(NAME_TAG)[-1].tensor_proto).item().decode()


def session_start(acc: EventAccumulator) -> plugin_data_pb2.SessionStartInfo:
    content = acc.PluginTagToContent(hparams_metadata.PLUGIN_NAME)[hparams_metadata.SESSION_START_INFO_TAG]
    return hparams_metadata.parse_session_start_info_plugin_data(content)


def hparams(acc: EventAccumulator) -> dict[str, object]:
    return {name: getattr(value, value.WhichOneof("kind")) for name, value in session_start(acc).hparams.items()}


def session_end(acc: EventAccumulator) -> plugin_data_pb2.SessionEndInfo:
    content = acc.PluginTagToContent(hparams_metadata.PLUGIN_NAME)[hparams_metadata.SESSION_END_INFO_TAG]
    return hparams_metadata.parse_session_end_info_plugin_data(content)


def points(acc: EventAccumulator, tag: str) -> list[tuple[int, float]]:
    return [(s.step, s.value) for s in acc.Scalars(tag)]


def store_episodes(runs_dir: Path, run_id: str) -> list[tuple[int, float]]:
    with sqlite3.connect(runs_dir / "runs.sqlite") as db:
        return db.execute("SELECT step, return FROM episodes WHERE run_id = ? ORDER BY episode",
                          (run_id,)).fetchall()


def run_ids(runs_dir: Path) -> list[str]:
    with sqlite3.connect(runs_dir / "runs.sqlite") as db:
        return [r[0] for r in db.execute("SELECT run_id FROM runs ORDER BY run_id")]


def stored_run(runs_dir: Path, run_id: str) -> tuple[dict, float]:
    with sqlite3.connect(runs_dir / "runs.sqlite") as db:
        config_json, final_eval = db.execute("SELECT config_json, final_eval FROM runs WHERE run_id = ?",
                                             (run_id,)).fetchone()
    return json.loads(config_json), final_eval


def event_files(folder: Path) -> list[Path]:
    return sorted(folder.rglob("events.out.tfevents.*"))


UNIFORM_TAGS = {"episode/return", "episode/length", "speed/steps_per_second", "buffer/size", "loss/critic",
                "loss/actor", "q/mean", "eval/mean_return", "eval/std_return", "eval/q_estimate",
                "eval/discounted_return", "eval/value_states"}
FINAL_TAGS = {"final/return", "final/eval"}


def assert_matches_store(tb: Path, runs_dir: Path, run_id: str) -> EventAccumulator:
    acc = read(tb / run_id)
    expected = [(step, f32(ret)) for step, ret in store_episodes(runs_dir, run_id)]
    assert expected and points(acc, "episode/return") == expected
    for tag in ("loss/critic", "eval/mean_return", "buffer/size"):
        steps = [s for s, _ in points(acc, tag)]
        assert steps and steps == sorted(set(steps)), tag  # each step once, in order
    return acc


# -- the format ------------------------------------------------------------------------------

@pytest.mark.parametrize("data, crc", [
    (b"", 0),
    (b"a", 0xC1D04330),
    (b"123456789", 0xE3069283),
    (bytes(32), 0x8A9136AA),  # RFC 3720, B.4
    (b"\xff" * 32, 0x62A8AB43),
    (bytes(range(32)), 0x46DD794E),
])
def test_crc32c_known_vectors(data, crc):
    assert crc32c(data) == crc


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_masked_crc_matches_tensorboards(data):
    assert masked_crc32c(data) == tb_masked_crc32c(data)


@settings(max_examples=200, deadline=None)
@given(wall_time=st.floats(allow_nan=False), step=st.integers(-2**63, 2**63 - 1),
       values=st.dictionaries(st.text(min_size=1, max_size=30), st.floats(width=32, allow_nan=False), max_size=5))
def test_events_decode_as_protobuf_encodes_them(wall_time, step, values):
    parse = event_pb2.Event.FromString
    summary = summary_pb2.Summary(value=[summary_pb2.Summary.Value(tag=t, simple_value=v) for t, v in values.items()])
    expected = event_pb2.Event(wall_time=wall_time, step=step, summary=summary if values else None)
    assert parse(event(wall_time, step, scalars=values)) == expected
    start = event_pb2.Event(wall_time=wall_time, step=step,
                            session_log=event_pb2.SessionLog(status=event_pb2.SessionLog.START))
    assert parse(event(wall_time, step, session_start=True)) == start
    version = event_pb2.Event(wall_time=wall_time, step=step, file_version="brain.Event:2")
    assert parse(event(wall_time, step, file_version="brain.Event:2")) == version
    if wall_time and step:  # proto3 leaves zeros out; otherwise the bytes are protobuf's own
        assert event(wall_time, step, scalars=values) == expected.SerializeToString()


@settings(max_examples=100, deadline=None)
@given(text=st.text(max_size=200),
       params=st.dictionaries(st.text(min_size=1, max_size=20),
                              st.one_of(st.text(max_size=20), st.booleans(), st.floats(allow_nan=False),
                                        st.integers(-2**53, 2**53)), max_size=8),
       when=st.floats(0, 4e9))
def test_text_and_hparams_values_parse_as_tensorboards_plugins_read_them(text, params, when):
    parse = summary_pb2.Summary.Value.FromString
    value = parse(text_value("run/name", text))
    assert value.tag == "run/name" and value.metadata.plugin_data.plugin_name == text_metadata.PLUGIN_NAME
    text_metadata.parse_plugin_metadata(value.metadata.plugin_data.content)
    assert tensor_util.make_ndarray(value.tensor).item().decode() == text

    start = parse(session_start_value(params, when))
    assert start.tag == hparams_metadata.SESSION_START_INFO_TAG
    assert start.metadata.plugin_data.plugin_name == hparams_metadata.PLUGIN_NAME
    assert start.tensor == hparams_metadata.NULL_TENSOR
    info = hparams_metadata.parse_session_start_info_plugin_data(start.metadata.plugin_data.content)
    assert info.start_time_secs == when
    assert {k: getattr(v, v.WhichOneof("kind")) for k, v in info.hparams.items()} == params

    end = parse(session_end_value(HPARAMS_SUCCESS, when))
    assert end.tag == hparams_metadata.SESSION_END_INFO_TAG
    info = hparams_metadata.parse_session_end_info_plugin_data(end.metadata.plugin_data.content)
    assert info.status == api_pb2.STATUS_SUCCESS and info.end_time_secs == when


def test_dotted_fields_flatten_a_configuration():
    config = {"env": {"id": "Pendulum-v1"}, "agent": {"hidden": [32, 32], "noise": {"sigma": 0.1}},
              "train": {"steps": None, "episodes": 5, "seed": 3}, "buffer": {"strategy": {"kind": "per"}},
              "flag": True}
    assert dotted_fields(config) == {"env.id": "Pendulum-v1", "agent.hidden": "[32, 32]", "agent.noise.sigma": 0.1,
                                     "train.episodes": 5, "train.seed": 3, "buffer.strategy.kind": "per",
                                     "flag": True}


def test_a_trials_name_is_its_configuration_and_its_hparams_say_its_sweep():
    config = {"env": {"id": "Pendulum-v1"}, "train": {"seed": 3}}
    run = RunAbout.of(config, "stratified x=-0.5 ratio=0.5", {})
    assert run.name == "Pendulum-v1 · stratified x=-0.5 ratio=0.5 · seed 3"
    trial = RunAbout.of(config, "uniform", {"sweep_id": "s1", "trial": 7, "configuration": "sb-uniform"})
    assert trial.name == "Pendulum-v1 · sb-uniform · seed 3"
    assert trial.hparams == {"name": trial.name, "sweep_id": "s1", "trial": 7, "configuration": "sb-uniform",
                             "env.id": "Pendulum-v1", "train.seed": 3}


def test_tfrecord_framing():
    record = tfrecord(b"payload")
    assert struct.unpack("<Q", record[:8]) == (7,)
    assert struct.unpack("<I", record[8:12]) == (masked_crc32c(record[:8]),)
    assert record[12:19] == b"payload"
    assert struct.unpack("<I", record[19:]) == (masked_crc32c(b"payload"),)


def test_values_beyond_float32_show_as_infinite():
    parsed = event_pb2.Event.FromString(event(0.0, 1, scalars={"a": 1e39, "b": -1e300, "c": float("nan")}))
    a, b, c = (v.simple_value for v in parsed.summary.value)
    assert a == float("inf") and b == float("-inf") and c != c


def test_a_new_file_sorts_after_the_files_already_there(tmp_path):
    future = tmp_path / f"events.out.tfevents.{int(time.time()) + 100:010d}.otherhost.1"
    future.write_bytes(b"")
    assert new_event_file_path(tmp_path).name > future.name


# -- the sink, on a synthetic stream ---------------------------------------------------------

def started(start_step=0, start_episode=0):
    return RunStarted("Pendulum-v1", "stratified", 3, 1, 1000, None, 0, start_step, start_episode)


def episode(n, step, ret):
    return Episode(n, step, ret, 200, {"good": 10 * n, "bad": 190 * n}, 0.25 * n, 1000.0 + n)


def test_synthetic_stream_reads_back_exactly(tmp_path):
    writer = TensorBoardWriter(tmp_path, "run-a")
    for e in [started(), Update(150, 50, 1.5, -2.0, 3.25), episode(1, 200, -1234.5),
              Eval(200, 1, -1000.0, 12.5, -80.0, -90.0, (-1000.0,)), Checkpoint(200, 1, "x"),
              Update(300, 100, 0.75, -4.0, 6.5), episode(2, 400, -900.25), Finished("finished", 400, 2)]:
        writer(e)
    assert writer.file is None  # closed at Finished
    (path,) = (tmp_path / "run-a").iterdir()
    assert path.name.startswith("events.out.tfevents.")
    acc = read(tmp_path / "run-a")
    assert points(acc, "episode/return") == [(200, -1234.5), (400, -900.25)]
    assert points(acc, "episode/length") == [(200, 200.0), (400, 200.0)]
    assert points(acc, "buffer/fill_good") == [(200, 10.0), (400, 20.0)]
    assert points(acc, "buffer/fill_bad") == [(200, 190.0), (400, 380.0)]
    assert points(acc, "buffer/size") == [(200, 200.0), (400, 400.0)]
    assert points(acc, "buffer/threshold") == [(200, 0.25), (400, 0.5)]
    assert points(acc, "speed/steps_per_second") == [(200, 1001.0), (400, 1002.0)]
    assert points(acc, "loss/critic") == [(150, 1.5), (300, 0.75)]
    assert points(acc, "loss/actor") == [(150, -2.0), (300, -4.0)]
    assert points(acc, "q/mean") == [(150, 3.25), (300, 6.5)]
    assert points(acc, "eval/mean_return") == [(200, -1000.0)]
    assert points(acc, "eval/std_return") == [(200, 12.5)]
    assert points(acc, "eval/q_estimate") == [(200, -80.0)]
    assert points(acc, "eval/discounted_return") == [(200, -90.0)]
    assert len(acc.Tags()["scalars"]) == 14


def test_single_part_buffers_write_no_fill_parts():
    values = scalars(Episode(1, 200, -5.0, 200, {"all": 200}, None, 10.0))
    assert values == {"episode/return": -5.0, "episode/length": 200, "speed/steps_per_second": 10.0,
                      "buffer/size": 200}


def test_a_threshold_not_yet_known_is_left_out():
    assert "buffer/threshold" not in scalars(Episode(1, 200, -5.0, 200, {"good": 0, "bad": 200}, float("-inf"), 1.0))


def test_a_restart_drops_what_the_stopped_process_wrote_after_its_checkpoint(tmp_path):
    first = TensorBoardWriter(tmp_path, "run-b")
    for e in [started(), episode(1, 200, -10.0), Checkpoint(200, 1, "x"), episode(2, 400, -20.0),
              Update(450, 50, 9.0, 9.0, 9.0), episode(3, 600, -30.0), Finished("failed", 600, 3, "boom")]:
        first(e)
    second = TensorBoardWriter(tmp_path, "run-b")  # resumed from the checkpoint at step 200
    for e in [started(200, 1), episode(2, 400, -21.0), Update(450, 50, 1.0, 1.0, 1.0),
              episode(3, 600, -31.0), episode(4, 800, -41.0), Finished("finished", 800, 4)]:
        second(e)
    assert len(list((tmp_path / "run-b").iterdir())) == 2
    acc = read(tmp_path / "run-b")
    assert points(acc, "episode/return") == [(200, -10.0), (400, -21.0), (600, -31.0), (800, -41.0)]
    assert points(acc, "loss/critic") == [(450, 1.0)]


def test_a_write_error_stops_the_writer_not_the_run(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    writer = TensorBoardWriter(blocker, "run-c")
    writer(started())
    writer(episode(1, 200, -1.0))
    writer(Finished("finished", 200, 1))
    assert writer.error and "cannot write" in capsys.readouterr().err


def test_check_log_dir(tmp_path):
    check_log_dir(tmp_path / "new" / "nested")
    check_log_dir(tmp_path)
    (tmp_path / "file").write_text("")
    for bad in (tmp_path / "file", tmp_path / "file" / "below"):
        with pytest.raises(ValueError, match="not a folder"):
            check_log_dir(bad)
    assert not (tmp_path / "new").exists()


# -- through the CLI -------------------------------------------------------------------------

@pytest.mark.slow
def test_a_plain_run_writes_its_name_hparams_and_final_metrics_into_its_own_folder(runs_dir):
    out = run_cli("run", "--preset", "pendulum-uniform", "--steps", "600", "--seed", "3", *TINY, "--no-ui",
                  runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    (run_id,) = run_ids(runs_dir)
    assert [p.parent for p in event_files(runs_dir)] == [runs_dir / run_id]  # the store's run folder
    logdir = EventMultiplexer().AddRunsFromDirectory(str(runs_dir))  # `tensorboard --logdir runs`
    assert list(logdir.Runs()) == [run_id]
    acc = assert_matches_store(runs_dir, runs_dir, run_id)
    assert set(acc.Tags()["scalars"]) == UNIFORM_TAGS | FINAL_TAGS

    name = "Pendulum-v1 · uniform · seed 3"
    assert run_name(acc) == name
    config, final_eval = stored_run(runs_dir, run_id)
    params = hparams(acc)
    assert params == {"name": name, **dotted_fields(config)}
    assert params["env.id"] == "Pendulum-v1" and params["buffer.strategy.kind"] == "uniform"
    assert params["train.seed"] == 3 and params["train.steps"] == 600 and params["agent.hidden"] == "[32, 32]"
    assert "train.episodes" not in params  # unset

    returns = [r for _, r in store_episodes(runs_dir, run_id)]
    assert points(acc, "final/return") == [(600, f32(sum(returns) / len(returns)))]  # 3 episodes: all in the window
    assert points(acc, "final/eval") == [(600, f32(final_eval))]
    assert session_end(acc).status == api_pb2.STATUS_SUCCESS


@pytest.mark.slow
def test_no_tensorboard_writes_no_event_file(runs_dir):
    out = run_cli("run", "--preset", "pendulum-uniform", "--steps", "200", *TINY, "--no-ui", "--no-tensorboard",
                  runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    assert run_ids(runs_dir) and event_files(runs_dir) == []


@pytest.mark.slow
def test_tensorboard_dir_and_no_tensorboard_together_exit_2(tmp_path, runs_dir):
    out = run_cli("run", "--steps", "200", "--no-ui", "--tensorboard", str(tmp_path / "tb"), "--no-tensorboard",
                  runs_dir=runs_dir)
    assert out.returncode == 2 and "--no-tensorboard" in out.stderr
    assert not runs_dir.exists() and not (tmp_path / "tb").exists()


@pytest.mark.slow
def test_a_run_writes_one_folder_with_the_stores_episodes(tmp_path, runs_dir):
    tb = tmp_path / "tb"
    out = run_cli("run", "--preset", "pendulum-uniform", "--steps", "600", *TINY, "--no-ui",
                  "--tensorboard", str(tb), runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    (run_id,) = run_ids(runs_dir)
    assert [p.name for p in tb.iterdir()] == [run_id]
    acc = assert_matches_store(tb, runs_dir, run_id)
    assert [s for s, _ in points(acc, "episode/return")] == [200, 400, 600]
    assert "buffer/fill_good" not in acc.Tags()["scalars"]  # uniform: one part
    assert run_name(acc) == "Pendulum-v1 · uniform · seed 0"
    assert event_files(runs_dir) == []  # DIR instead of the run's folder


@pytest.mark.slow
def test_a_population_writes_a_folder_per_member(tmp_path, runs_dir):
    tb = tmp_path / "tb"
    out = run_cli("run", "--preset", "pendulum-uniform", "--steps", "400", *TINY, "--no-ui",
                  "--population", "2", "--tensorboard", str(tb), runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    ids = run_ids(runs_dir)
    assert len(ids) == 2 and sorted(p.name for p in tb.iterdir()) == ids
    for run_id in ids:
        assert_matches_store(tb, runs_dir, run_id)


SMALL_GRID = """
base = "pendulum-uniform"
seeds = 2
[set]
"buffer.size" = 5000
[[axes]]
field = "buffer.strategy"
values = [{ kind = "uniform" }, { kind = "stratified", x = -0.5, ratio = 0.7 }]
labels = ["uniform", "stratified"]
"""


@pytest.mark.slow
def test_a_sweep_writes_a_folder_per_trial(tmp_path, runs_dir):
    grid = tmp_path / "small.toml"
    grid.write_text(SMALL_GRID)
    tb = tmp_path / "tb"
    out = run_cli("sweep", str(grid), "--steps", "600", "--workers", "2", *TINY, "--tensorboard", str(tb),
                  runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    ids = run_ids(runs_dir)
    assert len(ids) == 4 and sorted(p.name for p in tb.iterdir()) == ids
    stratified = 0
    for run_id in ids:
        acc = assert_matches_store(tb, runs_dir, run_id)
        stratified += "buffer/fill_good" in acc.Tags()["scalars"]
    assert stratified == 2
    with sqlite3.connect(runs_dir / "runs.sqlite") as db:
        trials = db.execute("SELECT sweep_id, trial, configuration, seed, run_id FROM trials").fetchall()
    for sweep_id, trial, configuration, seed, run_id in trials:  # grouped under the sweep in the HParams tab
        acc = read(tb / run_id)
        name = f"Pendulum-v1 · {configuration} · seed {seed}"
        assert run_name(acc) == name
        params = hparams(acc)
        assert {k: params[k] for k in ("name", "sweep_id", "trial", "configuration")} == {
            "name": name, "sweep_id": sweep_id, "trial": trial, "configuration": configuration}
        assert set(acc.Tags()["scalars"]) >= FINAL_TAGS


@pytest.mark.slow
@pytest.mark.parametrize("command", [
    ["run", "--preset", "pendulum-uniform", "--steps", "200", "--no-ui"],
    ["run", "--steps", "200", "--no-ui", "--population", "2"],
    ["sweep", "seed-figure1"],
    ["resume", "20990101-000000-abcdef"],
])
def test_an_unusable_tensorboard_dir_exits_2_and_writes_nothing(tmp_path, runs_dir, command):
    blocker = tmp_path / "file"
    blocker.write_text("")
    out = run_cli(*command, "--tensorboard", str(blocker / "tb"), runs_dir=runs_dir)
    assert out.returncode == 2, out.stderr
    assert "--tensorboard" in out.stderr and "not a folder" in out.stderr
    assert not runs_dir.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


@pytest.mark.slow
def test_a_failed_then_resumed_run_shows_each_step_once(tmp_path):
    """The run fails at its third checkpoint (disk full) after writing episode 3; resumed from
    the second checkpoint, it writes episode 3 again: TensorBoard must show it once."""
    args = ["run", "--no-ui", "--strategy", "stratified", "--set", "train.warmup_steps=100",
            "--set", "train.checkpoint_every=1", "--set", "train.eval_every=200", "--set", "train.eval_episodes=1",
            "--set", "train.log_every=50"]
    # Default networks (not TINY's): the store's files must stay under the limit set below.
    first, growth = checkpoint_growth(args, tmp_path)
    limit = int(first + 1.5 * growth)  # the checkpoints of episodes 1 and 2 fit, the third's does not

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    runs, tb = tmp_path / "runs", tmp_path / "tb"
    out = subprocess.run([CLI, *args, "--steps", "1000", "--runs-dir", str(runs), "--tensorboard", str(tb)],
                         capture_output=True, text=True, preexec_fn=small_files, timeout=300)
    assert out.returncode == 1, out.stderr
    (run_id,) = run_ids(runs)
    before = read(tb / run_id)
    assert [s for s, _ in points(before, "episode/return")] == [200, 400, 600]  # 600: after the checkpoint
    assert hparams_metadata.SESSION_END_INFO_TAG not in before.PluginTagToContent(hparams_metadata.PLUGIN_NAME)

    out = run_cli("resume", run_id, "--no-ui", "--tensorboard", str(tb), runs_dir=runs)
    assert out.returncode == 0, out.stderr
    assert len(list((tb / run_id).iterdir())) == 2
    acc = assert_matches_store(tb, runs, run_id)
    assert [s for s, _ in points(acc, "episode/return")] == [200, 400, 600, 800, 1000]
    unpurged = EventAccumulator(str(tb / run_id), size_guidance={"scalars": 0}, purge_orphaned_data=False)
    unpurged.Reload()  # both files hold step 600: the restart marker is what drops the first
    assert [s for s, _ in points(unpurged, "episode/return")] == [200, 400, 600, 600, 800, 1000]
    assert [s for s, _ in points(acc, "final/return")] == [1000]  # the failed process's final metrics are dropped
    assert session_end(acc).status == api_pb2.STATUS_SUCCESS  # only the finished process ends the session


@pytest.mark.slow
def test_the_dashboards_recorded_run_writes_its_folder(tmp_path):
    config = RunConfig.model_validate({
        "env": {"id": "Pendulum-v1"}, "agent": {"hidden": [32, 32], "batch_size": 32},
        "train": {"steps": 400, "warmup_steps": 100, "eval_every": 200, "eval_episodes": 1, "log_every": 50},
    })
    from app.training_process import RecordedRun

    runs_dir, tb = tmp_path / "runs", tmp_path / "tb"
    with RunStore(runs_dir) as store:
        run = RecordedRun(store, config, tensorboard=tb).start()
        deadline = time.monotonic() + 240
        while run.active and time.monotonic() < deadline:
            run.pump()
            time.sleep(0.1)
        run.process.close()
        assert store.get_run(run.run_id).status == "finished"
    assert_matches_store(tb, runs_dir, run.run_id)
