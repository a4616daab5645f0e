"""The return chart draws an env's episode distance (rolling mean, right axis) where the run
has one: BipedalWalker's stall shows as return and distance both flat near 0."""

from __future__ import annotations

from textual.widgets import DataTable
from tui_helpers import run_async, store_run

from app.tui.app import make_app
from app.tui.screens.live import LiveScreen
from app.tui.widgets.return_chart import ReturnChart
from ddpg.configuration.builder import build_config

EPISODES = 40


async def points_drawn(app, pilot, run_id: str) -> tuple[int, list[float]]:
    await pilot.press("ctrl+r")
    table = app.screen.query_one(DataTable)
    table.move_cursor(row=table.get_row_index(run_id))
    await pilot.press("enter")
    await pilot.pause()
    live = app.screen
    assert isinstance(live, LiveScreen) and live.run_id == run_id
    drawn = live.query_one(ReturnChart).points_drawn, list(live.history.distance.y)
    await pilot.press("escape")
    return drawn


def test_the_return_chart_adds_the_rolling_distance_only_for_a_run_that_has_one(runs_dir):
    config = build_config("bipedal-stratified")
    store_run(runs_dir, "walks", config, episodes=EPISODES, distance=lambda ep: 0.5 * ep)
    store_run(runs_dir, "silent", config, episodes=EPISODES)

    async def scenario():
        async with make_app(runs_dir).run_test(size=(160, 40)) as pilot:
            with_distance, rolling = await points_drawn(pilot.app, pilot, "walks")
            without, none = await points_drawn(pilot.app, pilot, "silent")
        assert none == [] and len(rolling) == EPISODES
        assert rolling[-1] == sum(0.5 * ep for ep in range(31, 41)) / 10  # the last 10 episodes' mean
        assert with_distance == without + EPISODES

    run_async(scenario())
