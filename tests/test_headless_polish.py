"""Headless output through the installed entry point: an honest rate and ETA, plain progress
lines without a terminal, what Ctrl-C and a closed stdout do, and a resumed run's summary."""

import json
import os
import re
import shlex
import signal
import subprocess

import pytest
from conftest import CLI, TINY, run_cli

from app.store import RunStore

pytestmark = pytest.mark.slow  # the CLI through its entry point

EVERY_EPISODE = {"DDPG_TUI_PROGRESS_EVERY": "0"}  # a progress line at each episode's end
RATE = re.compile(r"· ([\d,]+) steps/s ·")


def start(*args: str, env: dict[str, str] | None = None) -> subprocess.Popen:
    """``ddpg-tui ARGS`` with piped stdout and stderr, as a script starts it."""
    return subprocess.Popen([CLI, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "COLUMNS": "120", **(env or {})})


def stop_after_episode(proc: subprocess.Popen, episode: int) -> tuple[str, str]:
    """Ctrl-C once the JSON stdout of ``proc`` shows ``episode``: (run id, its stderr)."""
    for line in proc.stdout:
        event = json.loads(line)
        if event["event"] == "episode" and event["episode"] >= episode:
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    return event["run_id"], err


def rates(stderr: str) -> list[int]:
    return [int(m.group(1).replace(",", "")) for m in RATE.finditer(stderr)]


def summary_row(stdout: str, name: str) -> str:
    (row,) = [line for line in stdout.splitlines() if f" {name} " in line]
    return row.split("│")[2].strip()


def test_problem2_a_resumed_runs_rate_is_a_fresh_runs_and_warm_up_shows_as_warm_up(runs_dir):
    args = ["--steps", "6000", *TINY, "--set", "train.warmup_steps=1000", "--runs-dir", str(runs_dir)]
    run_id, fresh = stop_after_episode(start("run", "--no-ui", "--json", *args, env=EVERY_EPISODE), 28)
    warm = [line for line in fresh.splitlines() if "warm-up" in line]
    assert [re.search(r"warm-up ([\d,]+)/1,000", line).group(1) for line in warm] == ["200", "400", "600", "800"]
    assert all("steps/s" not in line and "ETA" not in line for line in warm)
    trained = [line for line in fresh.splitlines() if RATE.search(line)]
    assert len(trained) >= 20 and all(re.search(r"ETA \d+:\d\d:\d\d", line) for line in trained)
    fresh_rate = rates(fresh)[-1]

    resumed = run_cli("resume", run_id, "--no-ui", "--runs-dir", str(runs_dir), env={**os.environ, **EVERY_EPISODE})
    assert resumed.returncode == 0, resumed.stderr
    printed = rates(resumed.stderr) + [int(summary_row(resumed.stdout, "steps/s").replace(",", ""))]
    assert all(fresh_rate / 10 < rate < 3 * fresh_rate for rate in printed), (fresh_rate, printed)


def test_problem3_without_a_tty_progress_is_uncut_lines_at_the_interval_and_quiet_silences_it(runs_dir):
    args = ["run", "--no-ui", "--steps", "1000", *TINY, "--runs-dir", str(runs_dir)]
    proc = start(*args, env={**EVERY_EPISODE, "COLUMNS": "40"})
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    lines = [line for line in err.splitlines() if line.startswith("Pendulum-v1 · ep ")]
    assert [re.search(r" ep (\d+) · step", line).group(1) for line in lines] == ["1", "2", "3", "4", "5"]
    assert all(re.search(r"step [\d,]+/1,000 · .* · return -?[\d,]+\.\d · avg\d+ -?[\d,]+\.\d$", line)
               for line in lines), lines
    assert max(map(len, lines)) > 40  # longer than the terminal width it was told: not cut

    proc = start(*args, "--quiet", env=EVERY_EPISODE)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert err == "" and "finished" in summary_row(out, "status")
    proc = start(*args, "--quiet", "--json", env=EVERY_EPISODE)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert [json.loads(line)["event"] for line in out.splitlines()][-1] == "finished"
    assert "Pendulum-v1 · ep" not in err and "finished" in summary_row(err, "status")  # the summary stays


def test_problem4_ctrl_c_says_what_it_does_and_how_to_resume(runs_dir):
    args = ["run", "--no-ui", "--json", "--steps", "100000", *TINY, "--runs-dir", str(runs_dir)]
    run_id, err = stop_after_episode(start(*args), 2)
    assert "stopping after this episode, checkpointing" in err
    command = f"ddpg-tui resume {run_id} --runs-dir {shlex.quote(str(runs_dir))}"
    assert command in err.splitlines()[-1]
    proc = start(*shlex.split(command)[1:], "--json")
    for line in proc.stdout:
        if json.loads(line)["event"] == "episode":
            break
    proc.send_signal(signal.SIGINT)  # a second signal right after the first: it stops at once
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "stopping now" in err and command in err.splitlines()[-1]
    (run,) = [json.loads(line) for line in run_cli("runs", "--json", runs_dir=runs_dir).stdout.splitlines()]
    assert run["run_id"] == run_id and run["status"] == "interrupted" and run["episodes"] > 2


def test_problem5_a_closed_stdout_stops_the_run_resumably_with_exit_141(runs_dir):
    proc = start("run", "--no-ui", "--json", "--steps", "2000", *TINY, "--runs-dir", str(runs_dir))
    first = json.loads(proc.stdout.readline())  # `| head -1`: the reader goes after one line
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 141, err
    assert "Traceback" not in err and "BrokenPipe" not in err
    (run,) = [json.loads(line) for line in run_cli("runs", "--json", runs_dir=runs_dir).stdout.splitlines()]
    assert run["run_id"] == first["run_id"] and run["status"] == "interrupted"
    assert run["checkpoint_step"] == run["steps"] > 0
    resumed = run_cli("resume", first["run_id"], "--no-ui", runs_dir=runs_dir)
    assert resumed.returncode == 0, resumed.stderr
    assert "finished" in summary_row(resumed.stdout, "status")
    assert summary_row(resumed.stdout, "episodes / steps") == "10 / 2,000"


def test_problem11_a_resumed_runs_summary_covers_the_whole_run(runs_dir):
    args = ["run", "--no-ui", "--json", "--steps", "3000", *TINY, "--runs-dir", str(runs_dir)]
    run_id, _ = stop_after_episode(start(*args), 7)
    resumed = run_cli("resume", run_id, "--no-ui", "--fail-below", "1000", runs_dir=runs_dir)
    assert resumed.returncode == 3, resumed.stderr
    with RunStore(runs_dir) as store:
        returns = [row["return"] for row in store.episodes(run_id)]
        run = store.get_run(run_id)
    assert len(returns) == 15
    assert summary_row(resumed.stdout, "episodes / steps") == "15 / 3,000"
    assert summary_row(resumed.stdout, "return (last 10)") == f"{sum(returns[-10:]) / 10:,.1f}"
    assert summary_row(resumed.stdout, "best eval") == f"{run.best_eval:,.1f} (step {run.best_step:,})"
    # returns print rounded: "-1,234.5", never "-1234.4912109375"
    assert f"final evaluation {run.final_eval:,.1f} is below --fail-below 1,000" in resumed.stderr
