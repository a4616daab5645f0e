"""The installed ``ddpg-tui`` as a user runs it, for the soak: found next to this Python,
with the runs dir in the environment."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

CLI = shutil.which("ddpg-tui", path=str(Path(sys.executable).parent)) or "ddpg-tui"


def cli_env(runs_dir: Path) -> dict[str, str]:
    return {**os.environ, "DDPG_TUI_RUNS_DIR": str(runs_dir), "COLUMNS": "120"}


def run_cli(args: list[str], runs_dir: Path, timeout: float = 3600) -> subprocess.CompletedProcess:
    return subprocess.run([CLI, *args], env=cli_env(runs_dir), capture_output=True, text=True, timeout=timeout)


def spawn_cli(args: list[str], runs_dir: Path, out: Path) -> subprocess.Popen:
    """``ddpg-tui ARGS`` in the background, its stdout into ``out`` and its stderr beside it."""
    with out.open("w") as stdout, out.with_suffix(".err").open("w") as stderr:
        return subprocess.Popen([CLI, *args], env=cli_env(runs_dir), stdout=stdout, stderr=stderr)


def tail(path: Path, lines: int = 8) -> str:
    """The last lines of a log, for a failure message."""
    if not path.exists():
        return ""
    return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
