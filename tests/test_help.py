"""Every command's ``--help`` through the installed entry point, and shell completion."""

import hashlib
import os
import subprocess
from types import SimpleNamespace

import pytest
import typer
from conftest import CLI, run_cli
from sweep_helpers import SWEEP_ID, make_sweep

from app.cli import app
from app.cli.completion import complete_compare_targets, complete_run_ids, complete_sweep_ids
from app.sweeps.read_only_store import ReadOnlyStore
from ddpg.configuration.grids import grid_names
from ddpg.configuration.presets import preset_names

pytestmark = pytest.mark.slow  # help and completion through the entry point

GROUP = typer.main.get_command(app)
COMMANDS = {name: GROUP.commands[name] for name in GROUP.list_commands(None)}
PASSED_THROUGH = {name for name, c in COMMANDS.items() if not c.add_help_option}  # bench: its own parser's help

# The bracketed notes Rich markup used to swallow, by command.
NOTES = {
    "run": ["[default: $DDPG_TUI_RUNS_DIR or ./runs]", "[cpu]", "[the preset's, or 0]", "[the preset's, or ddpg]",
            "[default: 1; 1<=x<=256]"],
    "sweep": ["[one per core]", "[a local Ray]", "[the grid's]", "[default: local]", "[1<=x<=10000]"],
    "compare": ["[default: 0; x>=0]"],
}


def squashed(text: str) -> str:
    """Whitespace-free, so a help text wrapped over lines still reads as one string."""
    return "".join(text.split())


def shown_default(param) -> str | None:
    default = param.default
    if param.param_type_name != "option" or not param.show_default or param.is_flag or default in (None, [], ()):
        return None
    return str(getattr(default, "value", default))


def assert_clean(out: subprocess.CompletedProcess) -> str:
    assert out.returncode == 0, out.stderr
    assert out.stderr == ""
    for noise in ("<bool>", "[[", "]]", "[/"):
        assert noise not in out.stdout, noise
    return squashed(out.stdout)


@pytest.mark.parametrize("name", sorted(set(COMMANDS) - PASSED_THROUGH))
def test_command_help_is_complete_and_clean(name):
    command = COMMANDS[name]
    text = assert_clean(run_cli(name, "--help"))
    assert squashed(f"Usage: ddpg-tui {name}") in text and "-h,--help" in text
    assert squashed(command.help.split("\n\n")[0]) in text
    for param in command.params:
        assert param.help, f"{name}: {param.name} has no help text"
        assert squashed(param.help) in text, f"{name}: {param.name}'s help is cut"
        for name_shown in param.opts if param.param_type_name == "option" else [param.metavar]:
            assert squashed(name_shown) in text
        if (default := shown_default(param)) is not None:
            assert f"[default:{default}" in text, f"{name}: {param.name} hides its default"
    for note in NOTES.get(name, []):
        assert squashed(note) in text


def test_app_help_lists_every_command_whole_and_the_completion_options():
    text = assert_clean(run_cli("--help"))
    for name, command in COMMANDS.items():
        assert squashed(f"{name} {command.short_help}") in text
    for param in GROUP.params:
        assert param.help and squashed(param.help) in text, param.name
        assert all(opt in text for opt in param.opts)
    assert "--install-completion" in text and "--show-completion" in text


def test_short_help_option_matches_the_long_one():
    assert run_cli("-h").stdout == run_cli("--help").stdout
    assert run_cli("sweep", "-h").stdout == run_cli("sweep", "--help").stdout


@pytest.mark.parametrize("name", sorted(PASSED_THROUGH))
def test_passed_through_help_is_its_own_parsers(name):
    out = run_cli(name, "--help")
    assert out.returncode == 0, out.stderr
    assert f"usage: ddpg-tui {name}" in out.stdout


def test_device_is_a_choice():
    out = run_cli("run", "--device", "tpu", "--no-ui")
    assert out.returncode == 2 and "--device" in out.stderr and "cuda" in out.stderr


def store_hash(runs_dir) -> str:
    return hashlib.sha256((runs_dir / "runs.sqlite").read_bytes()).hexdigest()


def test_run_and_sweep_id_completions_read_the_store_and_leave_it_untouched(runs_dir, tmp_path):
    make_sweep(runs_dir)
    before = store_hash(runs_dir)
    ctx = SimpleNamespace(params={"runs_dir": runs_dir})
    runs = complete_run_ids(ctx)
    with ReadOnlyStore(runs_dir) as reader:
        assert sorted(run_id for run_id, _ in runs) == sorted(t.run_id for t in reader.trials(SWEEP_ID))
    assert all("Pendulum-v1" in about for _, about in runs)
    assert complete_sweep_ids(ctx) == [(SWEEP_ID, "tests/small.toml")]
    assert complete_compare_targets(ctx) == complete_sweep_ids(ctx) + runs
    assert store_hash(runs_dir) == before
    nowhere = SimpleNamespace(params={"runs_dir": tmp_path / "nothing"})
    assert complete_run_ids(nowhere) == [] and complete_sweep_ids(nowhere) == []
    assert not (tmp_path / "nothing").exists()


def complete(monkeypatch, words: str) -> list[str]:
    """A bash TAB at the end of ``words``, through the entry point (Click's protocol)."""
    monkeypatch.setenv("_DDPG_TUI_COMPLETE", "complete_bash")
    monkeypatch.setenv("COMP_WORDS", words)
    monkeypatch.setenv("COMP_CWORD", str(len(words.split()) - (not words.endswith(" "))))
    out = run_cli()
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


def test_completion_through_the_entry_point(monkeypatch, runs_dir):
    assert complete(monkeypatch, "ddpg-tui run --preset pen") == [n for n in preset_names() if n.startswith("pen")]
    assert complete(monkeypatch, "ddpg-tui run --device ") == ["cpu", "cuda"]
    assert complete(monkeypatch, "ddpg-tui run --algorithm ") == ["ddpg", "td3"]
    assert complete(monkeypatch, "ddpg-tui sweep ") == grid_names() and "seed-figure1" in grid_names()
    make_sweep(runs_dir)
    run_ids = [run_id for run_id, _ in complete_run_ids(SimpleNamespace(params={"runs_dir": runs_dir}))]
    assert complete(monkeypatch, f"ddpg-tui resume --runs-dir {runs_dir} ") == run_ids
    assert complete(monkeypatch, f"ddpg-tui sweeps --runs-dir {runs_dir} --watch sw") == [SWEEP_ID]


def in_bash(*args: str, home) -> subprocess.CompletedProcess:
    """The entry point with bash as its parent (``; exit`` stops bash from exec-ing it), so
    ``--show-completion`` and ``--install-completion`` find the shell they are for."""
    env = {**os.environ, "HOME": str(home)}
    return subprocess.run(["bash", "-c", f'"{CLI}" {" ".join(args)}; exit $?'], capture_output=True, text=True,
                          timeout=60, env=env)


def test_show_and_install_completion(tmp_path):
    shown = in_bash("--show-completion", home=tmp_path)
    assert shown.returncode == 0, shown.stderr
    assert "_DDPG_TUI_COMPLETE=complete_bash" in shown.stdout and "complete " in shown.stdout
    installed = in_bash("--install-completion", home=tmp_path)
    assert installed.returncode == 0, installed.stderr
    script = tmp_path / ".bash_completions" / "ddpg-tui.sh"
    assert script.read_text().strip() == shown.stdout.strip()
    assert str(script) in (tmp_path / ".bashrc").read_text()
