"""Where people touch the command line, through the real entry point: run ids that can be
typed (a table that never cuts them, unique prefixes), help in command-line words, typos
answered with the nearest names, not-found errors that name the listing command, and no raw
floats. Each test's name says which problem it covers."""

from __future__ import annotations

import os
import re
import subprocess

import pytest

from conftest import CLI, TINY, run_cli

from app.cli import app as cli_app

COMMANDS = ["", *(c.name or c.callback.__name__ for c in cli_app.registered_commands)]  # "": the root's help

pytestmark = pytest.mark.slow  # the real entry point, in subprocesses


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    runs = tmp_path_factory.mktemp("polish") / "runs"
    ids = []
    for seed in (1, 2):
        out = run_cli("run", "--no-ui", "--json", "--preset", "pendulum-uniform", *TINY, "--steps", "400",
                      "--seed", str(seed), runs_dir=runs)
        assert out.returncode == 0, out.stderr
        ids.append(out.stdout.split('"run_id": "')[1].split('"')[0])
    return runs, ids


def _in_terminal(*args, runs, columns):
    """``ddpg-tui ARGS`` as a terminal of ``columns`` shows it (rich's FORCE_COLOR)."""
    env = {**os.environ, "COLUMNS": str(columns), "FORCE_COLOR": "1", "DDPG_TUI_RUNS_DIR": str(runs)}
    return subprocess.run([CLI, *args], capture_output=True, text=True, timeout=120, env=env)


def test_run_ids_and_values_are_never_cut_in_the_runs_table(two_runs):
    runs, ids = two_runs
    narrow = re.sub(r"\x1b\[[0-9;]*m", "", _in_terminal("runs", runs=runs, columns=80).stdout)
    assert all(run_id in narrow for run_id in ids) and "…" not in narrow  # whole values, columns left out
    assert "columns left out at this width (--wide shows them)" in " ".join(narrow.split()) and "best eval" in narrow
    piped = run_cli("runs", runs_dir=runs).stdout  # no terminal: plain text, every column, whole
    assert "┃" not in piped and all(run_id in piped for run_id in ids) and "Pendulum-v1" in piped
    assert run_cli("runs", "--wide", runs_dir=runs).stdout == piped


def test_run_ids_accept_a_unique_prefix_and_an_ambiguous_one_lists_the_candidates(two_runs):
    runs, ids = two_runs
    prefix = os.path.commonprefix(ids)
    unique = ids[1][:len(prefix) + 1]
    out = run_cli("eval", unique, "--episodes", "1", "--json", runs_dir=runs)
    assert out.returncode == 0 and f'"run_id": "{ids[1]}"' in out.stdout, out.stderr
    out = run_cli("export", prefix, "--csv", "-", runs_dir=runs)
    assert out.returncode == 2 and "ambiguous run id" in out.stderr
    assert all(run_id in out.stderr for run_id in ids) and "give more of it" in out.stderr


def test_help_is_in_cli_terms_for_every_command():
    for command in COMMANDS:
        out = run_cli(*filter(None, [command]), "--help")
        assert out.returncode == 0, (command, out.stderr)
        assert not re.search(r"<[^>\s]+>", out.stdout), (command, "a Python type")
        assert "{" not in out.stdout and "}" not in out.stdout, (command, "braces")
        for line in out.stdout.splitlines():  # an option that takes a value names it in words or choices
            found = re.match(r"\s+(?:-\w, )?(--[\w-]+)(?: (\S+))?", line)
            if found and found.group(2) and not found.group(2).startswith("-"):
                assert re.fullmatch(r"[A-Z][A-Z0-9_=.|-]*(\.\.\.)?|\[[\w.-]+(\|[\w.-]+)+\]\]?", found.group(2)), (
                    command, line)


@pytest.mark.parametrize("args, nearest", [
    (["run", "--strategy", "stratifed"], "did you mean 'stratified'?"),
    (["run", "--device", "cdua"], "did you mean 'cuda'?"),
    (["run", "--preset", "pendulum-unifrm"], "did you mean 'pendulum-uniform'"),
    (["run", "--env", "Pendulm-v1"], "did you mean 'Pendulum-v1'"),
    (["run", "--set", "agent.tua=0.1"], "did you mean 'tau'?"),
    (["sweep", "fig1-claim", "--no-ui"], "did you mean 'fig1-claims'"),
    (["tune", "pendulum-softmx-beta", "--no-ui"], "did you mean 'pendulum-softmax-beta'"),
    (["compare", "x", "--metric", "finl"], "did you mean 'final'?"),
    (["eval", "x", "--policy", "bst"], "did you mean 'best'?"),
])
def test_typos_suggest_the_nearest_names(args, nearest, tmp_path):
    out = run_cli(*args, runs_dir=tmp_path / "runs")
    assert out.returncode == 2 and nearest in out.stderr, out.stderr
    assert "Value error" not in out.stderr
    assert not (tmp_path / "runs").exists()  # nothing written


def test_not_found_errors_name_the_command_that_lists_what_exists(two_runs):
    runs, _ = two_runs
    for args, lister in ((["eval", "no-such-run"], "`ddpg-tui runs` lists them"),
                         (["export", "no-such-run", "--csv", "-"], "`ddpg-tui runs` lists them"),
                         (["sweeps", "--watch", "sweep-none"], "`ddpg-tui sweeps` lists them")):
        out = run_cli(*args, runs_dir=runs)
        assert out.returncode == 2 and lister in " ".join(out.stderr.split()), (args, out.stderr)


def test_returns_print_without_raw_floats(two_runs):
    runs, ids = two_runs
    out = run_cli("eval", ids[0], "--episodes", "1", "--fail-below", "1e9", runs_dir=runs)
    assert out.returncode == 3
    printed = out.stdout + out.stderr
    assert "nan" not in printed and not re.search(r"\d\.\d{3,}", printed), printed
