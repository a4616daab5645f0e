"""app/bench_launcher.py: `ddpg-tui bench` starts the checkout's harness, `python -m bench`, as a
process of its own, and says so where there is no checkout."""

import os
import signal
import textwrap
import threading
from pathlib import Path

import pytest
from typer.testing import CliRunner

from app import bench_launcher
from app.bench_launcher import launch
from app.cli import app


def fake_checkout(root: Path, main: str) -> Path:
    (root / "bench").mkdir(parents=True)
    (root / "bench" / "__init__.py").write_text("")
    (root / "bench" / "__main__.py").write_text(textwrap.dedent(main))
    return root


@pytest.mark.slow
def test_it_runs_the_harness_of_the_checkout_under_its_own_name(capfd):
    assert launch(["--help"]) == 0
    out = capfd.readouterr().out
    assert out.startswith("usage: ddpg-tui bench ") and "--quick" in out and "--only [big|store]" in out, out


def test_without_a_checkout_the_command_says_so_and_exits_2(tmp_path, monkeypatch):
    monkeypatch.setattr(bench_launcher, "CHECKOUT", tmp_path)  # what an installed package sees
    result = CliRunner().invoke(app, ["bench", "--help"])
    assert result.exit_code == 2, result.output
    assert "ddpg-tui: ddpg-tui bench needs a source checkout" in result.stderr, result.stderr
    assert "an installed package does not carry" in result.stderr and "make install" in result.stderr
    assert result.stdout == ""


@pytest.mark.slow
def test_the_harness_starts_in_the_checkout_knows_the_callers_directory_and_its_status_is_returned(
        tmp_path, monkeypatch, capfd):
    root = fake_checkout(tmp_path / "checkout", """
        import os, sys
        print(os.getcwd(), os.environ["DDPG_TUI_BENCH_CWD"], os.environ["DDPG_TUI_BENCH_PROG"], *sys.argv[1:], sep="|")
        raise SystemExit(3)
    """)
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    assert launch(["--out", "report.md"], root=root) == 3
    assert capfd.readouterr().out.strip().split("|") == [str(root), str(tmp_path / "elsewhere"), "ddpg-tui bench",
                                                         "--out", "report.md"]


@pytest.mark.slow
def test_ctrl_c_stops_the_harness_and_exits_130(tmp_path, monkeypatch):
    """Here only this process gets the SIGINT (a terminal's Ctrl-C reaches the harness too): the
    harness, still running after the grace, is terminated."""
    root = fake_checkout(tmp_path, """
        import pathlib, time
        pathlib.Path("started").write_text("")
        time.sleep(120)
    """)
    monkeypatch.setattr(bench_launcher, "STOP_GRACE_S", 0.5)

    def interrupt_once_started():
        while not (root / "started").exists():
            threading.Event().wait(0.05)
        os.kill(os.getpid(), signal.SIGINT)

    # Python's own Ctrl-C handler, as the CLI has it (a pytest-xdist worker ignores SIGINT).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        threading.Thread(target=interrupt_once_started, daemon=True).start()
        assert launch([], root=root) == 130
    finally:
        signal.signal(signal.SIGINT, previous)

