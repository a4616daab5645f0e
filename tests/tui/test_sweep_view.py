"""The sweep view: the trials table, the curves over seeds against a hand computation from the
stored rows, following rows another connection writes, reaching it by keys; snapshots."""

from __future__ import annotations

import re
import sqlite3
import statistics

import pytest
from rich.style import Style
from scipy.stats import t as student_t
from sweep_helpers import LENGTH, PLAN, SWEEP_ID, make_sweep, record_episodes, run_id_of, trial_return
from textual.widgets import DataTable
from tui_helpers import open_sweeps_list, run_async, wait_for

from app.store import RunStore
from app.tui.app import help_sections, make_app
from app.tui.screens.help import help_text
from app.tui.screens.live import LiveScreen
from app.tui.screens.runs import RunsScreen
from app.tui.screens.sweep import SweepScreen
from app.tui.widgets.sweep_chart import SweepChart
from app.tui.widgets.sweep_legend import SweepLegend
from app.tui.widgets.trials_table import TrialsTable
from ddpg.run.events import Finished

SIZES = [(80, 24), (120, 40), (160, 48)]
UNIFORM, SOFTMAX = [0, 1, 2], [3, 4, 5]  # trials of each configuration (configuration-major)


@pytest.fixture
def sweep_dir(runs_dir):
    make_sweep(runs_dir)
    return runs_dir


def hand_band(runs_dir, trials: list[int], episode: int) -> tuple[float, float, int]:
    """Mean over the trials that reached ``episode`` of their mean return over episodes
    episode-9..episode, and the 95% Student-t half-width; read straight from the rows."""
    with sqlite3.connect(runs_dir / "runs.sqlite") as db:
        means = []
        for trial in trials:
            rows = [r for (r,) in db.execute(
                "SELECT return FROM episodes WHERE run_id = ? AND episode BETWEEN ? AND ?",
                (run_id_of(trial), episode - 9, episode))]
            reached = db.execute("SELECT max(episode) FROM episodes WHERE run_id = ?", (run_id_of(trial),)).fetchone()[0]
            if reached is not None and reached >= episode:
                means.append(sum(rows) / len(rows))
    n = len(means)
    half = student_t.ppf(0.975, n - 1) * statistics.stdev(means) / n ** 0.5 if n > 1 else float("nan")
    return sum(means) / n, half, n


def cells(table: DataTable, trial: int) -> dict[str, str]:
    row = table.get_row(str(trial))
    return {str(c.key.value): str(v) for c, v in zip(table.ordered_columns, row)}


def test_table_shows_every_trial_with_status_and_progress(sweep_dir):
    async def scenario():
        app = make_app(sweep_dir, sweep=SWEEP_ID)
        async with app.run_test(size=(120, 40)):
            screen = app.screen
            assert isinstance(screen, SweepScreen) and screen.sweep_id == SWEEP_ID
            table = screen.query_one(TrialsTable)
            assert table.row_count == len(PLAN)
            for trial, (status, episodes) in PLAN.items():
                row = cells(table, trial)
                assert row["status"] == status
                assert row["progress"] == f"{episodes * LENGTH / (20 * LENGTH):.0%}"
                assert row["last return"] == (f"{trial_return(trial, episodes):,.1f}" if episodes else "")
                assert row["final eval"] == (f"{trial_return(trial, 20) + 50:,.1f}" if episodes == 20
                                             else f"{trial_return(trial, 10) + 50:,.1f}" if episodes >= 10 else "")
            assert [cells(table, t)["configuration"] for t in range(6)] == ["uniform"] * 3 + ["softmax"] * 3
            title = str(screen.query_one("#sweep-title").render())
            assert "3/6 finished" in title and "1 running" in title and "1 failed" in title

    run_async(scenario())


def test_chart_draws_a_mean_and_band_per_configuration_matching_the_rows(sweep_dir):
    async def scenario():
        app = make_app(sweep_dir, sweep=SWEEP_ID)
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            chart = app.screen.query_one(SweepChart)
            chart.render()
            assert set(chart.drawn) == {"uniform", "softmax"}
            for series in chart.drawn.values():
                assert set(series) == {"mean", "low", "high"}
            for name, trials in (("uniform", UNIFORM), ("softmax", SOFTMAX)):
                x, y = chart.drawn[name]["mean"]
                assert x[-1] == 20
                mean, half, n = hand_band(sweep_dir, trials, 20)
                assert y[-1] == pytest.approx(mean)
            # uniform: its two finished trials reach episode 20, so the band is drawn to the end
            mean, half, n = hand_band(sweep_dir, UNIFORM, 20)
            assert n == 2
            assert chart.drawn["uniform"]["high"][1][-1] == pytest.approx(mean + half)
            # softmax: only one trial gets past episode 7, the band stops there
            assert chart.drawn["softmax"]["low"][0][-1] == 7
            mean7, half7, n7 = hand_band(sweep_dir, SOFTMAX, 7)
            assert n7 == 2 and chart.drawn["softmax"]["low"][1][-1] == pytest.approx(mean7 - half7)
            legend = [e.plain for e in app.screen.query_one(SweepLegend).entries]
            assert legend[0] == f"━━ uniform ep 20: {mean:,.1f} [{mean - half:,.1f}, {mean + half:,.1f}] · 2 seeds"
            softmax, _, _ = hand_band(sweep_dir, SOFTMAX, 20)
            assert legend[1] == f"━━ softmax ep 20: {softmax:,.1f} · 1 seed"  # one seed: no interval

            await pilot.press("b")  # the bands off, then on again
            chart.render()
            assert all(set(series) == {"mean"} for series in chart.drawn.values())
            await pilot.press("b")
            chart.render()
            assert set(chart.drawn["uniform"]) == {"mean", "low", "high"}

    run_async(scenario())


def test_view_follows_rows_written_by_another_connection(sweep_dir):
    async def scenario():
        app = make_app(sweep_dir, sweep=SWEEP_ID)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = app.screen
            table, chart = screen.query_one(TrialsTable), screen.query_one(SweepChart)
            assert cells(table, 2)["progress"] == "60%"
            with RunStore(sweep_dir) as writer:  # as the sweep driver would, from another process
                record_episodes(writer, run_id_of(2), 2, 13, 20)
                writer.record(run_id_of(2), Finished("finished", 20 * LENGTH, 20))
                writer.set_status(run_id_of(5), "running")
                record_episodes(writer, run_id_of(5), 5, 1, 3)
            await wait_for(pilot, lambda: cells(table, 2)["status"] == "finished", timeout=10,
                           what="the finished trial in the table")
            assert cells(table, 2)["progress"] == "100%"
            assert cells(table, 5)["status"] == "running" and cells(table, 5)["progress"] == "15%"
            assert "4/6 finished" in str(screen.query_one("#sweep-title").render())
            await pilot.pause()
            chart.render()
            mean, half, n = hand_band(sweep_dir, UNIFORM, 20)
            assert n == 3 and screen.feed.bands["uniform"].seeds[-1] == 3
            assert chart.drawn["uniform"]["mean"][1][-1] == pytest.approx(mean)
            assert chart.drawn["uniform"]["high"][1][-1] == pytest.approx(mean + half)
            mean3, _, n3 = hand_band(sweep_dir, SOFTMAX, 3)
            assert n3 == 3 and chart.drawn["softmax"]["mean"][1][2] == pytest.approx(mean3)

    run_async(scenario())


def test_keys_reach_the_sweep_from_the_runs_list(sweep_dir):
    async def scenario():
        app = make_app(sweep_dir)
        async with app.run_test(size=(120, 40)) as pilot:
            sweeps = await open_sweeps_list(app, pilot)
            table = sweeps.query_one(DataTable)
            assert table.row_count == 1
            assert [str(c) for c in table.get_row(SWEEP_ID)] == [SWEEP_ID, "small.toml", "running", "3/6"]
            await pilot.press("enter")
            await pilot.pause()
            assert isinstance(app.screen, SweepScreen) and app.screen.sweep_id == SWEEP_ID
            trials = app.screen.query_one(TrialsTable)
            trials.move_cursor(row=trials.get_row_index("2"))
            await pilot.press("enter")  # the trial's own run, live while it trains
            await pilot.pause()
            assert isinstance(app.screen, LiveScreen) and app.screen.run_id == run_id_of(2)
            await pilot.press("escape")
            assert isinstance(app.screen, SweepScreen)
            await pilot.press("escape")
            assert app.screen is sweeps
            await pilot.press("r")
            assert isinstance(app.screen, RunsScreen)

    run_async(scenario())


def test_help_and_footer_name_the_keys(sweep_dir):
    lines = help_text(help_sections()).plain.splitlines()
    assert any(re.match(r"\s+w\s+the sweeps in the store", line) for line in lines)  # in the runs section
    assert any(re.match(r"\s+b\s+show or hide the 95% bands", line) for line in lines)  # in the sweep section
    assert any(line.startswith("sweep    per configuration, the mean over its seeds") for line in lines)

    async def scenario():
        app = make_app(sweep_dir)
        async with app.run_test(size=(160, 40)) as pilot:
            await pilot.press("ctrl+r")
            await pilot.pause()
            shown = {key: b.binding.description for key, b in app.active_bindings.items() if b.binding.show}
            assert shown.get("w") == "Sweeps"  # in the runs list's footer

    run_async(scenario())


def test_an_unknown_sweep_is_refused_with_a_message(sweep_dir):
    async def scenario():
        app = make_app(sweep_dir)
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.press("ctrl+r")
            screen = app.screen
            app.open_sweep("sweep-nope")
            await pilot.pause()
            assert app.screen is screen

    run_async(scenario())


def contrast(a: tuple[int, int, int], b: tuple[int, int, int]) -> float:
    """WCAG 2's contrast ratio of two sRGB colours (3 is its minimum for graphics)."""
    def luminance(rgb):
        c = [v / 255 for v in rgb]
        c = [v / 12.92 if v <= 0.03928 else ((v + 0.055) / 1.055) ** 2.4 for v in c]
        return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
    high, low = sorted((luminance(a), luminance(b)), reverse=True)
    return (high + 0.05) / (low + 0.05)


def legend_and_chart_colours(screen) -> tuple[list[tuple], set[tuple], set[tuple]]:
    """The legend's colour per configuration, and the chart's foreground and background colours."""
    legend = screen.query_one(SweepLegend)
    keyed = [Style.parse(str(entry.spans[0].style)).color.get_truecolor() for entry in legend.entries]
    styles = [Style.parse(str(span.style)) for span in screen.query_one(SweepChart).render().spans]
    return ([tuple(c) for c in keyed], {tuple(s.color.get_truecolor()) for s in styles if s.color},
            {tuple(s.bgcolor.get_truecolor()) for s in styles if s.bgcolor})


def test_resizing_and_the_light_theme_never_crash(sweep_dir):
    async def scenario():
        app = make_app(sweep_dir, sweep=SWEEP_ID)
        async with app.run_test(size=(80, 24)) as pilot:
            for size in [(160, 48), (40, 12), (20, 6), (1, 1), (250, 80), (139, 30), (140, 30)]:
                await pilot.resize_terminal(*size)
                await pilot.pause()
                assert isinstance(app.screen, SweepScreen)
            assert app.screen.has_class("-side")  # 140 columns: the table beside the chart
            dark, _, _ = legend_and_chart_colours(app.screen)
            await pilot.press("ctrl+t")
            await pilot.pause()
            assert not app.current_theme.dark
            light, drawn, (background,) = legend_and_chart_colours(app.screen)
            # Each configuration keeps one colour in the legend and on the chart, another than
            # the dark theme's, and readable on the light background.
            assert len(light) == 2 and len(set(light)) == 2 and set(light).isdisjoint(dark)
            assert set(light) <= drawn
            assert all(contrast(colour, background) >= 3 for colour in light)
            assert app.screen.query_one(SweepChart).drawn["uniform"]["mean"][1]

    run_async(scenario())


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_sweep_snapshot(snap_compare, sweep_dir, size):
    assert snap_compare(make_app(sweep_dir, sweep=SWEEP_ID), terminal_size=size)
