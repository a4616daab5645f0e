"""The dashboard trains a MuJoCo env: HalfCheetah-v5 in a real child process, live, stopped at
an episode end (its watched policy: test_tui_agent.py)."""

from __future__ import annotations

import pytest
from conftest import needs_mujoco
from tui_helpers import run_async, tiny_config, wait_for

from app.store import RunStore
from app.tui.app import make_app
from app.tui.screens.live import LiveScreen
from app.tui.widgets.return_chart import ReturnChart

pytestmark = [pytest.mark.slow, needs_mujoco]  # a real training child under the dashboard

EPISODE = 1_000  # HalfCheetah-v5's episodes, all cut by the time limit


def test_a_live_halfcheetah_run_charts_its_episodes_and_stops_at_an_episode_end(runs_dir):
    config = tiny_config("halfcheetah-uniform", steps=100 * EPISODE, eval_every=100 * EPISODE)

    async def scenario():
        app = make_app(runs_dir, start=config)
        async with app.run_test(size=(120, 36)) as pilot:
            live = app.screen
            assert isinstance(live, LiveScreen)
            history = live.history
            await wait_for(pilot, lambda: history.episode >= 1, timeout=120, what="the first episode")
            chart = live.query_one(ReturnChart)
            await wait_for(pilot, lambda: chart.points_drawn >= 2, timeout=5, what="the return chart")
            await pilot.press("s")
            await wait_for(pilot, lambda: not history.active, timeout=120, what="the stop")
            assert history.status == "interrupted"
            run_id = history.run_id
        with RunStore(runs_dir) as store:
            row = store.get_run(run_id)
            assert row.status == "interrupted" and row.env_id == "HalfCheetah-v5"
            assert row.steps == history.step and row.steps % EPISODE == 0  # stopped at an episode end
            assert [e["length"] for e in store.episodes(run_id)] == [EPISODE] * history.episode

    run_async(scenario())
