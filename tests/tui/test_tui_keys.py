"""The live view's keys with the real trainer in a real child: `K` kills at once, `n` starts
another run from this one's settings (Textual's Pilot); and quitting `ddpg-tui run`'s dashboard
mid-run exits 130 (the installed entry point in a real terminal, tmux)."""

from __future__ import annotations

import shlex
import subprocess
import uuid

import pytest
from conftest import CLI, TINY
from test_tui_terminal import SOCKET, TMUX, episodes, keys, tmux, wait_screen
from tui_helpers import run_async, tiny_config, wait_for

from app.store import RunStore
from app.tui.app import QUIT_MESSAGE, make_app
from app.tui.screens.configure import ConfigureScreen
from app.tui.screens.confirm import ConfirmScreen
from app.tui.screens.live import LiveScreen
from ddpg.checkpoints.files import LATEST

pytestmark = pytest.mark.slow  # a real training child under the dashboard, a terminal


def test_K_kills_at_once_and_n_starts_a_new_run_from_its_settings(runs_dir):
    config = tiny_config(steps=100_000, seed=7)

    async def scenario():
        app = make_app(runs_dir, start=config)
        async with app.run_test(size=(120, 36)) as pilot:
            live = app.screen
            history = live.history
            await wait_for(pilot, lambda: history.episode >= 1, timeout=300, what="the first episode")
            # Paused, the child waits: only a kill ends it now, where a stop would wake it up
            # to finish the episode and checkpoint.
            await pilot.press("p")
            await pilot.press("K")
            await wait_for(pilot, lambda: not history.active, timeout=60, what="the kill")
            assert (history.status, history.message) == ("interrupted", "killed from the dashboard")
            killed = history.run_id
            assert not (runs_dir / killed / LATEST).exists()  # no checkpoint: it never reached the episode's end

            await pilot.press("n")
            await pilot.pause()
            form = app.screen
            assert isinstance(form, ConfigureScreen)
            assert form.result.config == config  # the form holds the killed run's settings
            await pilot.press("ctrl+s")
            await pilot.pause()
            assert isinstance(app.screen, LiveScreen) and app.screen.run_id != killed
            started = app.screen.run_id
            assert app.screen.history.config == config

            await pilot.press("q")
            await pilot.pause()
            assert isinstance(app.screen, ConfirmScreen)
            await pilot.press("y")
        return killed, (history.step, history.episode), started

    killed, position, started = run_async(scenario())
    with RunStore(runs_dir) as store:
        row = store.get_run(killed)
        assert (row.status, row.message) == ("interrupted", "killed from the dashboard")
        assert (row.steps, row.episodes) == position >= (200, 1)  # kept with what it recorded
        assert store.get_run(started).config_json == row.config_json
        assert (store.get_run(started).status, store.get_run(started).message) == ("interrupted", QUIT_MESSAGE)


@pytest.mark.skipif(TMUX is None, reason="tmux is not installed")
def test_quitting_the_dashboard_of_run_mid_run_exits_130(tmp_path):
    runs = tmp_path / "runs"
    session = f"ddpg-tui-test-{uuid.uuid4().hex[:8]}"
    run = shlex.join([CLI, "run", "--steps", "100000", *TINY])
    command = f"unset COLUMNS LINES; DDPG_TUI_RUNS_DIR={runs} {run}; echo DASHBOARD-EXIT=$?; sleep 120"
    tmux("new-session", "-d", "-s", session, "-x", "110", "-y", "34", "sh", "-c", command)
    try:
        wait_screen(session, lambda s: "running" in s and episodes(s) >= 1, timeout=300,
                    what="the run's first episode")
        keys(session, "q")
        wait_screen(session, lambda s: "Quit?" in s, timeout=60, what="the question")
        keys(session, "y")
        after = wait_screen(session, lambda s: "DASHBOARD-EXIT=" in s, timeout=120, what="the shell again")
        assert "DASHBOARD-EXIT=130" in after
    finally:
        subprocess.run([TMUX, "-L", SOCKET, "kill-server"], capture_output=True)
    with RunStore(runs) as store:
        (row,) = store.runs()
        assert (row.status, row.message) == ("interrupted", QUIT_MESSAGE)
