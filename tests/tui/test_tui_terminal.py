"""The dashboard in a real terminal: tmux runs `ddpg-tui`, keys start a preset, the charts
fill, `q` quits and the terminal comes back as it was."""

from __future__ import annotations

import re
import shutil
import subprocess
import time
import uuid

import pytest
from conftest import CLI  # tests/conftest.py: the installed console script

from app.store import RunStore

TMUX = shutil.which("tmux")
pytestmark = [pytest.mark.skipif(TMUX is None, reason="tmux is not installed"),
              pytest.mark.slow]  # the dashboard in a real terminal

OVERRIDES = ("agent.hidden=[32, 32] agent.batch_size=32 train.warmup_steps=100 "
             "train.log_every=50 train.eval_every=2000 train.eval_episodes=1")


SOCKET = f"ddpg-tui-test-{uuid.uuid4().hex[:8]}"  # a private tmux server: no one else's sessions


def tmux(*args: str) -> str:
    return subprocess.run([TMUX, "-L", SOCKET, *args], capture_output=True, text=True, check=True).stdout


def screen(session: str) -> str:
    return tmux("capture-pane", "-p", "-t", session)


def wait_screen(session: str, predicate, timeout: float = 60, what: str = "the screen") -> str:
    deadline = time.monotonic() + timeout
    text = ""
    while time.monotonic() < deadline:
        text = screen(session)
        if predicate(text):
            return text
        time.sleep(0.25)
    raise AssertionError(f"timed out waiting for {what}; the screen was:\n{text}")


def keys(session: str, *names: str, literal: bool = False) -> None:
    for name in names:
        tmux("send-keys", "-t", session, *(["-l"] if literal else []), name)
        time.sleep(0.15)


def episodes(text: str) -> int:
    found = re.search(r"\bep (\d+)", text)
    return int(found.group(1)) if found else -1


def braille(text: str) -> int:
    return sum(0x2800 < ord(ch) <= 0x28FF for ch in text)


def test_keys_start_a_preset_the_charts_fill_and_q_quits(tmp_path):
    runs = tmp_path / "runs"
    session = f"ddpg-tui-test-{uuid.uuid4().hex[:8]}"
    # COLUMNS/LINES inherited from the test session would override the pane's real size.
    command = (f"unset COLUMNS LINES; printf 'BEFORE-DASHBOARD\\n'; DDPG_TUI_RUNS_DIR={runs} {CLI}; "
               f"echo DASHBOARD-EXIT=$?; sleep 120")
    tmux("new-session", "-d", "-s", session, "-x", "110", "-y", "34", "sh", "-c", command)
    try:
        wait_screen(session, lambda s: "New run" in s and "Start" in s, what="the configure form")
        keys(session, "Enter")  # open the preset list; type to search, Enter picks
        wait_screen(session, lambda s: "fig1-" in s, what="the open preset list")
        keys(session, "pendulum-strat", literal=True)
        wait_screen(session, lambda s: "pendulum-stratified" in s, what="the preset search")
        keys(session, "Enter")
        wait_screen(session, lambda s: "stratified sampling" in s, what="the preset's description")
        # Focus order with a stratified DDPG preset: env, env list, algorithm, strategy, x, ratio, size,
        # budget kind, budget
        keys(session, *["Tab"] * 9, "End", "C-u")
        # Long enough (a few seconds) that the poll below sees the run while it trains.
        keys(session, "10000", literal=True)
        keys(session, "Tab", "Tab")
        keys(session, OVERRIDES, literal=True)
        # The form is ready once the overrides it has read in full make it valid again.
        wait_screen(session, lambda s: "eval_episodes=1" in s and "ready" in s, what="a valid form")
        keys(session, "C-s")

        early = wait_screen(session, lambda s: "running" in s and episodes(s) >= 3 and braille(s) > 20,
                            what="three episodes drawn")
        assert "Pendulum-v1 · stratified x=-0.5 ratio=0.5 · 10,000 steps" in early
        later = wait_screen(session, lambda s: "finished" in s, what="the end of the run")
        assert episodes(later) == 50 and braille(later) > braille(early), "the charts did not fill"
        assert "100%" in later and "good" in later and "bad" in later

        keys(session, "q")  # nothing trains any more: quits without asking
        after = wait_screen(session, lambda s: "DASHBOARD-EXIT=" in s, timeout=15, what="the shell again")
        assert "DASHBOARD-EXIT=0" in after
        assert "BEFORE-DASHBOARD" in after  # the primary screen came back as it was
        assert tmux("display", "-p", "-t", session, "#{alternate_on} #{cursor_flag}").split() == ["0", "1"]
        assert braille(after) == 0
    finally:
        subprocess.run([TMUX, "-L", SOCKET, "kill-server"], capture_output=True)

    with RunStore(runs) as store:
        (run,) = store.runs()
        assert run.status == "finished" and run.steps == 10000
        assert '"hidden":[32,32]' in run.config_json.replace(" ", "")
