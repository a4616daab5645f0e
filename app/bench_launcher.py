"""``ddpg-tui bench``: the benchmark harness of a source checkout, ``python -m bench``, in a
process of its own. The product never imports bench/ (an installed wheel does not carry it);
this module only finds the checkout and starts the harness there."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

CHECKOUT = Path(__file__).resolve().parents[1]
PROG = "ddpg-tui bench"
# Read by bench/__main__.py: the name its usage and its report show, and the directory the
# command was given in (a relative --out is the caller's, though the harness starts in the checkout).
PROG_VAR = "DDPG_TUI_BENCH_PROG"
CWD_VAR = "DDPG_TUI_BENCH_CWD"
EXIT_INTERRUPTED = 130
STOP_GRACE_S = 10.0  # after Ctrl-C, how long the harness has to stop on its own before SIGTERM


class NoCheckout(Exception):
    """There is no bench/ to run: an installed package, not a source checkout."""

    lines = ("the benchmark harness is the repository's bench/ folder, which an installed package does not carry;",
             "clone the repository and run `make install`, then `.venv/bin/ddpg-tui bench` from there")


def launch(args: list[str], root: Path | None = None) -> int:
    """Run ``python -m bench ARGS`` in the checkout ``root`` (this one's by default) and return
    its exit status: 130 where Ctrl-C stopped it, 128+N where signal N killed it. Raises
    NoCheckout where ``root`` has no bench/."""
    root = CHECKOUT if root is None else root
    if not (root / "bench" / "__main__.py").is_file():
        raise NoCheckout()
    env = {**os.environ, PROG_VAR: PROG, CWD_VAR: os.getcwd()}
    proc = subprocess.Popen([sys.executable, "-m", "bench", *args], cwd=root, env=env)
    try:
        code = proc.wait()
    except KeyboardInterrupt:  # the terminal sent the harness the same SIGINT (its process group)
        _stop(proc)
        return EXIT_INTERRUPTED
    return 128 - code if code < 0 else code


def _stop(proc: subprocess.Popen) -> None:
    """Wait for the interrupted harness to stop; SIGTERM after the grace (or a second Ctrl-C),
    SIGKILL if that is not enough either."""
    try:
        proc.wait(timeout=STOP_GRACE_S)
        return
    except (subprocess.TimeoutExpired, KeyboardInterrupt):
        pass
    for sig in (signal.SIGTERM, signal.SIGKILL):
        proc.send_signal(sig)
        try:
            proc.wait(timeout=5)
            return
        except (subprocess.TimeoutExpired, KeyboardInterrupt):
            continue
