"""The live view with the real trainer in a real child process (tiny networks)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from tui_helpers import run_async, tiny_config, wait_for

from app.store import RunStore
from app.tui.app import make_app
from app.tui.screens.confirm import ConfirmScreen
from app.tui.screens.help import HelpScreen
from app.tui.screens.live import LiveScreen
from app.tui.widgets.buffer_chart import BufferChart
from app.tui.widgets.return_chart import ReturnChart

pytestmark = pytest.mark.slow  # a real training child under the dashboard


def status_text(app) -> str:
    return str(app.screen.query_one("#status").render())


def idle(pid: int, window: float = 1.0):
    """A predicate for wait_for: true once process ``pid`` used no CPU time (user + system,
    /proc's clock ticks) over the last ``window`` seconds."""
    samples: list[tuple[float, int]] = []

    def check() -> bool:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        samples.append((time.monotonic(), int(fields[11]) + int(fields[12])))  # utime, stime
        now, ticks = samples[-1]
        earlier = [t for at, t in samples if now - at >= window]
        return bool(earlier) and earlier[-1] == ticks

    return check


def test_a_real_run_fills_the_charts_pauses_resumes_and_stops(runs_dir):
    async def scenario():
        app = make_app(runs_dir, start=tiny_config(steps=100_000))
        async with app.run_test(size=(120, 36)) as pilot:
            live = app.screen
            assert isinstance(live, LiveScreen)
            history = live.history
            await wait_for(pilot, lambda: history.episode >= 3, what="three episodes")
            returns = live.query_one(ReturnChart)
            buffer = live.query_one(BufferChart)
            # dots and rolling mean of >= 3 episodes; each chart is redrawn within a second
            await wait_for(pilot, lambda: returns.points_drawn >= 2 * 3, timeout=5, what="the return chart")
            await wait_for(pilot, lambda: buffer.points_drawn >= 2 * 3, timeout=5, what="the buffer chart")
            assert set(history.fill) == {"good", "bad"}
            good, bad = history.fill["good"].y[-1], history.fill["bad"].y[-1]
            assert good + bad == history.fill["good"].x[-1]  # every stored step is in one part
            assert "good" in str(buffer.render()) and "bad" in str(buffer.render())

            await pilot.press("p")
            assert live.run.process.paused and "paused" in status_text(app)
            # The child yields what it was computing, then waits: once its CPU time stands
            # still, the events it sent are in and the step must stay put.
            await wait_for(pilot, idle(live.run.process.pid), what="the paused child to stop computing")
            app.pump()  # what it sent last, into the history now
            frozen = history.step
            await pilot.pause(2.0)
            assert history.step == frozen, "the step counter moved while paused"
            assert f"step {frozen:,}" in status_text(app)

            await pilot.press("p")  # resume
            await wait_for(pilot, lambda: history.step > frozen, what="steps after resume")
            await wait_for(pilot, lambda: "running" in status_text(app), timeout=5, what="the status line")

            await pilot.press("q")  # quitting while training asks first
            await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), timeout=10, what="the question")
            await pilot.press("n")
            await wait_for(pilot, lambda: app.screen is live, timeout=10, what="the live view again")
            assert history.active

            await pilot.press("s")
            await wait_for(pilot, lambda: not history.active, what="the stop")
            assert history.status == "interrupted"
            # the status line is redrawn on the next tick after the run's end
            await wait_for(pilot, lambda: "interrupted" in status_text(app), timeout=5, what="the status line")
            run_id = history.run_id
        with RunStore(runs_dir) as store:
            row = store.get_run(run_id)
            assert row.status == "interrupted"
            assert row.steps == history.step and row.steps % 200 == 0  # stopped at an episode end
            assert len(store.episodes(run_id)) == history.episode

    run_async(scenario())


def test_a_killed_child_is_shown_and_the_app_lives_on(runs_dir):
    async def scenario():
        app = make_app(runs_dir, start=tiny_config(steps=100_000))
        async with app.run_test(size=(100, 30)) as pilot:
            live = app.screen
            await wait_for(pilot, lambda: live.history.episode >= 1, what="the first episode")
            os.kill(live.run.process.pid, signal.SIGKILL)
            await wait_for(pilot, lambda: not live.history.active, timeout=10, what="the crash to be noticed")
            assert live.history.status == "failed"
            # The screen shows the error when it handles RunEnded, a message after the history's update.
            await wait_for(pilot, lambda: "killed by SIGKILL" in str(live.query_one("#error").render()),
                           timeout=5, what="the error line")
            await wait_for(pilot, lambda: "failed" in status_text(app), timeout=5, what="the status line")
            await pilot.press("question_mark")  # still answering keys
            assert isinstance(app.screen, HelpScreen)
            await pilot.press("escape")
            assert app.screen is live
            run_id = live.history.run_id
            await pilot.press("q")  # nothing trains: quits without asking
        assert app.return_code in (0, None)
        with RunStore(runs_dir) as store:
            row = store.get_run(run_id)
            assert row.status == "failed" and "SIGKILL" in row.message

    run_async(scenario())
