"""The CLI through its installed entry point, as scripts will call it."""

import csv
import json
import signal
import subprocess
import sys

import pytest
from conftest import CLI, ROOT, TINY, run_cli

from app.store import RunStore

pytestmark = pytest.mark.slow  # the CLI through its entry point


def test_version_and_help():
    out = run_cli("--version")
    assert out.returncode == 0 and out.stdout.startswith("ddpg-tui ")
    out = run_cli("--help")
    assert out.returncode == 0
    for command in ("run", "presets", "runs", "export"):
        assert command in out.stdout


def test_presets_json_lists_the_shipped_presets():
    out = run_cli("presets", "--json")
    assert out.returncode == 0
    records = {r["name"]: r for r in map(json.loads, out.stdout.splitlines())}
    assert {"pendulum-uniform", "bipedal-stratified"} <= set(records)
    assert sum(name.startswith("fig1-") for name in records) == 12
    assert records["pendulum-softmax"]["strategy"] == {"kind": "softmax", "beta": 1.0}
    assert records["bipedal-uniform"]["env"] == "BipedalWalker-v3"


BAD_INPUT = [
    (["--beta", "0", "--strategy", "softmax"], "buffer.strategy.beta"),
    (["--strategy", "softmax", "--beta", "nan"], "buffer.strategy.beta"),
    (["--ratio", "2", "--strategy", "stratified"], "buffer.strategy.ratio"),
    (["--buffer-size", "-1"], "buffer.size"),
    (["--buffer-size", "lots"], "--buffer-size"),
    (["--strategy", "greedy"], "--strategy"),
    (["--env", "CartPole-v1"], "env.id"),
    (["--env", "Pendulum-v7"], "env.id"),
    (["--preset", "no-such-preset"], "no preset named"),
    (["--preset", "pendulum-uniform", "--beta", "2"], "buffer.strategy.beta"),
    (["--set", "agent.taux=0.1"], "agent.taux"),
    (["--set", "nonsense"], "--set"),
    (["--episodes", "3", "--steps", "100"], "--steps"),
    (["--steps", "0"], "train.steps"),
    (["--seed", "-4"], "train.seed"),
]


@pytest.mark.parametrize("args, field", BAD_INPUT)
def test_bad_input_exits_2_naming_the_field_and_writes_nothing(tmp_path, args, field):
    runs = tmp_path / "runs"
    out = run_cli("run", "--no-ui", "--runs-dir", str(runs), *args)
    assert out.returncode == 2, out.stderr
    assert field in out.stderr
    assert "Traceback" not in out.stderr + out.stdout
    assert len(out.stderr.splitlines()) <= 24
    assert not runs.exists()


def test_malformed_and_oversized_preset_files(tmp_path):
    broken = tmp_path / "broken.toml"
    broken.write_text('[buffer\nsize = "x"')
    out = run_cli("run", "--no-ui", "--preset", str(broken), runs_dir=tmp_path / "runs")
    assert out.returncode == 2 and "malformed TOML" in out.stderr
    junk = tmp_path / "junk.toml"
    junk.write_bytes(b"a = 1\n" * 2_000_000)
    out = run_cli("run", "--no-ui", "--preset", str(junk), runs_dir=tmp_path / "runs")
    assert out.returncode == 2 and "larger than a preset may be" in out.stderr
    assert not (tmp_path / "runs").exists()


def json_events(stdout: str) -> list[dict]:
    return [json.loads(line) for line in stdout.splitlines()]


def test_headless_json_run_records_and_exports(runs_dir, tmp_path):
    out = run_cli("run", "--preset", "pendulum-stratified", "--no-ui", "--json", "--steps", "1000",
                  "--seed", "3", *TINY, runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    events = json_events(out.stdout)  # stdout carries nothing but JSON lines
    kinds = [e["event"] for e in events]
    assert kinds[0] == "run_started" and kinds[-1] == "finished"
    run_id = events[0]["run_id"]
    assert events[-1] == {**events[-1], "run_id": run_id, "status": "finished"}
    episodes = [e for e in events if e["event"] == "episode"]
    assert [e["episode"] for e in episodes] == [1, 2, 3, 4, 5]  # 200-step Pendulum episodes
    for e in episodes:
        assert set(e) >= {"episode", "step", "return", "length", "fill", "threshold"}
        assert set(e["fill"]) == {"good", "bad"} and e["length"] == 200
    assert episodes[0]["threshold"] is None  # -inf before two episodes: JSON null
    assert all(isinstance(e["threshold"], float) for e in episodes[2:])
    assert sum(episodes[-1]["fill"].values()) == 1000
    evals = [e for e in events if e["event"] == "eval"]
    assert [e["step"] for e in evals] == [200, 400, 600, 800, 1000]
    assert all({"mean_return", "std_return", "q_estimate", "discounted_return"} <= set(e) for e in evals)

    listed = json_events(run_cli("runs", "--json", runs_dir=runs_dir).stdout)
    assert [(r["run_id"], r["status"], r["episodes"]) for r in listed] == [(run_id, "finished", 5)]

    target = tmp_path / "out.csv"
    out = run_cli("export", run_id, "--csv", str(target), runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    rows = list(csv.DictReader(target.open()))
    assert [float(r["return"]) for r in rows] == pytest.approx([e["return"] for e in episodes])
    assert rows[-1]["fill_good"] != "" and rows[-1]["fill_all"] == ""


def test_fail_below_exits_3_and_keeps_the_run(runs_dir):
    out = run_cli("run", "--no-ui", "--steps", "300", *TINY, "--fail-below", "1000", runs_dir=runs_dir)
    assert out.returncode == 3, out.stderr
    (run,) = json_events(run_cli("runs", "--json", runs_dir=runs_dir).stdout)
    assert run["status"] == "finished"


def test_summary_table_is_printed_without_json(runs_dir):
    out = run_cli("run", "--no-ui", "--steps", "400", *TINY, runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    assert "status" in out.stdout and "finished" in out.stdout and "last eval" in out.stdout
    # The scores to report are the final evaluations', on fresh episodes, not the last periodic one's.
    (final,) = [line for line in out.stdout.splitlines() if "final policy" in line]
    assert "fresh episodes, step 400" in final


def test_export_and_runs_refuse_bad_ids(runs_dir, tmp_path):
    target = tmp_path / "x.csv"
    out = run_cli("runs", runs_dir=runs_dir)
    assert out.returncode == 2 and "no run store" in out.stderr
    run_cli("run", "--no-ui", "--steps", "200", *TINY, runs_dir=runs_dir)
    for bad in ("../../etc/passwd", "no-such-run"):
        out = run_cli("export", bad, "--csv", str(target), runs_dir=runs_dir)
        assert out.returncode == 2, out.stderr
        assert not target.exists()


@pytest.mark.parametrize("args", [
    ["resume", "../../etc/passwd"], ["resume", "20990101-000000-abcdef"], ["view", "no-such-run"],
    ["tune", "--confirm", "study-nope"], ["sweep", "no-such-grid"], ["compare", "no-such-run"],
])
def test_bad_ids_and_names_exit_2_before_torch_or_scipy_stats_is_imported(runs_dir, args):
    """Refusing a bad id or name is quick: torch (~1.5 s to import) and scipy.stats (~1 s) load
    only for a command that goes on to train, load or compare something."""
    RunStore(runs_dir).close()
    script = ("import sys\nfrom app.cli import entry\n"
              f"sys.argv = ['ddpg-tui', *{args!r}, '--runs-dir', {str(runs_dir)!r}]\n"
              "try:\n    entry()\nexcept SystemExit as exc:\n"
              "    print(exc.code, [m for m in ('torch', 'scipy.stats') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.stdout.strip() == "2 []", out.stdout + out.stderr


def test_ctrl_c_finishes_the_episode_and_exits_130(runs_dir):
    proc = subprocess.Popen(
        [CLI, "run", "--no-ui", "--json", "--steps", "100000", *TINY, "--runs-dir", str(runs_dir)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    first = json.loads(proc.stdout.readline())
    assert first["event"] == "run_started"
    while json.loads(proc.stdout.readline())["event"] != "episode":
        pass
    proc.send_signal(signal.SIGINT)
    rest, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130
    events = json_events(rest)
    assert events[-1]["event"] == "finished" and events[-1]["status"] == "interrupted"
    assert events[-1]["step"] % 200 == 0  # stopped at an episode boundary
    (run,) = json_events(run_cli("runs", "--json", runs_dir=runs_dir).stdout)
    assert run["status"] == "interrupted"


def test_population_flag_trains_k_runs_in_one_process(runs_dir):
    out = run_cli("run", "--no-ui", "--json", "--population", "3", "--steps", "400", "--seed", "5", *TINY,
                  runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    events = json_events(out.stdout)
    started = [e for e in events if e["event"] == "run_started"]
    assert sorted(e["seed"] for e in started) == [5, 6, 7]
    listed = json_events(run_cli("runs", "--json", runs_dir=runs_dir).stdout)
    assert len(listed) == 3 and all(r["status"] == "finished" and r["episodes"] == 2 for r in listed)
    out = run_cli("run", "--no-ui", "--population", "2", "--episodes", "2", runs_dir=runs_dir)
    assert out.returncode == 2 and "steps budget" in out.stderr


def test_device_cuda_without_a_gpu_exits_2_and_writes_nothing(runs_dir):
    import torch

    if torch.cuda.is_available():
        pytest.skip("a GPU is present")
    done = run_cli("run", "--preset", "pendulum-uniform", "--device", "cuda", "--no-ui", runs_dir=runs_dir)
    assert done.returncode == 2 and "agent.device" in done.stderr and "no CUDA GPU" in done.stderr
    assert not runs_dir.exists()


def test_device_cuda_trains_where_a_gpu_exists(runs_dir):
    import torch

    if not torch.cuda.is_available():
        pytest.skip("no CUDA GPU")
    done = run_cli("run", "--preset", "pendulum-uniform", "--steps", "600", "--device", "cuda", "--population", "4",
                   *TINY, "--no-ui", runs_dir=runs_dir)
    assert done.returncode == 0, done.stderr


def test_runs_lists_the_newest_and_every_run_on_request(runs_dir):
    import re

    from app.cli.records import RUNS_LIMIT
    from app.store import RunStore
    from ddpg.configuration.models import RunConfig

    count = RUNS_LIMIT + 5
    with RunStore(runs_dir) as store, store.transaction():
        for i in range(count):
            store.insert_run(f"run-{i:03d}", RunConfig(), "finished", 1_000.0 + i)
    ids = lambda text: re.findall(r"run-\d{3}", text)  # noqa: E731
    every = [f"run-{i:03d}" for i in range(count)]

    out = run_cli("runs", runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    assert ids(out.stdout) == every[-RUNS_LIMIT:]  # the newest, oldest first as before
    title = " ".join(out.stdout.split())  # the title wraps at the terminal's width
    assert f"the newest {RUNS_LIMIT} of {count}" in title and "--all" in title
    out = run_cli("runs", "--limit", "3", runs_dir=runs_dir)
    assert ids(out.stdout) == every[-3:]
    out = run_cli("runs", "--all", runs_dir=runs_dir)
    assert ids(out.stdout) == every and "the newest" not in out.stdout
    out = run_cli("runs", "--json", runs_dir=runs_dir)  # scripts still get every run
    assert [r["run_id"] for r in map(json.loads, out.stdout.splitlines())] == every
    out = run_cli("runs", "--json", "-n", "2", runs_dir=runs_dir)
    assert [r["run_id"] for r in map(json.loads, out.stdout.splitlines())] == every[-2:]

    for bad, says in ((["--limit", "3", "--all"], "--limit N and --all"), (["--limit", "0"], "--limit")):
        out = run_cli("runs", *bad, runs_dir=runs_dir)
        assert out.returncode == 2 and says in out.stderr and not out.stdout, out.stderr
