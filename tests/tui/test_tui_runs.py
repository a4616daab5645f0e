"""The runs list, opening stored runs, the overlay, and resizing."""

from __future__ import annotations

from textual.widgets import DataTable
from tui_helpers import run_async, store_many_runs, store_run, wait_for

from app.store import RunStore
from app.tui.app import make_app
from app.tui.screens.live import LiveScreen
from app.tui.screens.overlay import OverlayScreen
from app.tui.screens.runs import COLUMNS, RunsScreen
from app.tui.widgets.overlay_chart import OverlayChart
from app.tui.widgets.return_chart import ReturnChart
from ddpg.configuration.builder import build_config
from ddpg.run.events import Episode


def test_runs_are_listed_opened_and_overlaid(runs_dir):
    store_run(runs_dir, "run-a", build_config("pendulum-stratified"), episodes=40)
    store_run(runs_dir, "run-b", build_config("pendulum-softmax"), episodes=25, status="interrupted")
    store_run(runs_dir, "run-c", build_config("pendulum-uniform"), episodes=10)

    async def scenario():
        app = make_app(runs_dir)
        async with app.run_test(size=(120, 30)) as pilot:
            await pilot.press("ctrl+r")
            screen = app.screen
            assert isinstance(screen, RunsScreen)
            table = screen.query_one(DataTable)
            assert table.row_count == 3
            rows = {table.get_row_at(i)[1]: table.get_row_at(i) for i in range(3)}
            assert str(rows["run-b"][2]) == "interrupted" and str(rows["run-b"][3]) == "25"
            strategy, env = COLUMNS.index("strategy"), COLUMNS.index("env")
            assert "softmax" in rows["run-b"][strategy] and rows["run-b"][env] == "Pendulum-v1"

            table.move_cursor(row=table.get_row_index("run-a"))
            await pilot.press("enter")
            await pilot.pause()
            live = app.screen
            assert isinstance(live, LiveScreen) and live.run_id == "run-a"
            assert live.history.episode == 40 and len(live.history.evals) == 8
            assert live.query_one(ReturnChart).points_drawn >= 40
            assert "finished" in str(live.query_one("#status").render())
            assert not live.check_action("stop", ()) and not live.check_action("pause", ())

            await pilot.press("r")
            assert app.screen is screen
            await pilot.press("o")  # nothing marked: refused with a hint
            assert app.screen is screen
            for run_id in ("run-a", "run-b"):
                table.move_cursor(row=table.get_row_index(run_id))
                await pilot.press("space")
            await pilot.press("o")
            await pilot.pause()
            overlay = app.screen
            assert isinstance(overlay, OverlayScreen)
            assert [h.run_id for h in overlay.histories] == ["run-a", "run-b"]
            chart = overlay.query_one(OverlayChart)
            assert chart.points_drawn == 40 + 25
            rendered = str(chart.render())
            assert "un-a" in rendered and "un-b" in rendered  # the legend names both runs

    run_async(scenario())


def test_resizing_never_crashes(runs_dir):
    store_run(runs_dir, "run-a", build_config("pendulum-stratified"), episodes=300)

    async def scenario():
        app = make_app(runs_dir)
        async with app.run_test(size=(80, 24)) as pilot:
            app.open_run("run-a")
            await pilot.pause()
            for size in [(160, 48), (40, 12), (20, 6), (1, 1), (250, 80), (79, 23), (80, 24)]:
                await pilot.resize_terminal(*size)
                await pilot.pause()
                app.screen.refresh_charts()
                await pilot.pause()
                assert isinstance(app.screen, LiveScreen)
            await pilot.press("ctrl+t")  # light theme, then dark again
            await pilot.pause()
            assert not app.current_theme.dark
            await pilot.press("ctrl+t")
            await pilot.pause()
            assert app.current_theme.dark
            chart = app.screen.query_one(ReturnChart)
            width = chart.size.width
            # 300 returns, 300 means and 60 evaluations, drawn as at most 2 + 1 + 2 points per column
            assert 0 < chart.points_drawn <= 5 * width < 660

    run_async(scenario())


def test_two_thousand_runs_open_a_page_at_a_time_and_end_reaches_the_oldest(runs_dir):
    oldest, *_, newest = run_ids = store_many_runs(runs_dir, 2_000)

    async def scenario():
        app = make_app(runs_dir)
        async with app.run_test(size=(120, 30)) as pilot:
            await pilot.press("ctrl+r")
            screen = app.screen
            table = screen.query_one(DataTable)
            first_page = table.row_count
            assert 0 < first_page < 2_000  # not every run read at once
            assert table.get_row_at(0)[1] == newest and screen.current_run_id() == newest
            assert "2,000 runs" in str(screen.query_one("#runs-title").render())
            while table.row_count == first_page:  # page down: the next page is read before the end
                at = table.cursor_row
                await pilot.press("pagedown")
                assert table.cursor_row > at and table.cursor_row < table.row_count - 1
            assert [table.get_row_at(i)[1] for i in range(table.row_count)] == run_ids[::-1][:table.row_count]

            await pilot.press("end")
            assert table.row_count == 2_000 and table.cursor_row == 1_999
            assert screen.current_run_id() == oldest and oldest in str(screen.query_one("#runs-hint").render())
            await pilot.press("pageup")
            assert 0 < table.cursor_row < 1_999
            await pilot.press("home")
            assert screen.current_run_id() == newest

            with RunStore(runs_dir) as writer:  # another process writes; the row follows in place
                writer.record(oldest, Episode(7, 1_400, -321.0, 200, {"all": 1_400}, None, 150.0))
            await wait_for(pilot, lambda: str(table.get_row(oldest)[3]) == "7", what="the oldest run's episodes")
            assert str(table.get_row(oldest)[COLUMNS.index("last return")]) == "-321.0" and table.row_count == 2_000
            store_run(runs_dir, "run-new", build_config("pendulum-softmax"), episodes=12)
            await wait_for(pilot, lambda: table.get_row_at(0)[1] == "run-new", what="the new run first")
            assert table.row_count == 2_001 and str(table.get_row_at(0)[3]) == "12"

    run_async(scenario())
