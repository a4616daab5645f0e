"""Snapshots of the main screens at 80x24, 120x40 and 160x48 (regenerate: pytest --snapshot-update).

The live view shows a stored run made of fixed numbers, so no timing reaches a snapshot.
"""

from __future__ import annotations

import pytest
from tui_helpers import store_run

from app.tui.app import make_app
from ddpg.configuration.builder import build_config

SIZES = [(80, 24), (120, 40), (160, 48)]


@pytest.fixture
def stored(runs_dir):
    store_run(runs_dir, "run-stratified", build_config("pendulum-stratified"), episodes=60)
    store_run(runs_dir, "run-softmax", build_config("pendulum-softmax"), episodes=45, status="interrupted")
    return runs_dir


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_configure(snap_compare, runs_dir, size):
    app = make_app(runs_dir, preset="pendulum-stratified")
    assert snap_compare(app, terminal_size=size)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_live_view(snap_compare, stored, size):
    app = make_app(stored)

    async def open_run(pilot):
        pilot.app.open_run("run-stratified")
        await pilot.pause()

    assert snap_compare(app, terminal_size=size, run_before=open_run)


def test_live_view_light_theme(snap_compare, stored):
    app = make_app(stored, theme="textual-light")

    async def open_run(pilot):
        pilot.app.open_run("run-softmax")
        await pilot.pause()

    assert snap_compare(app, terminal_size=(80, 24), run_before=open_run)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_runs(snap_compare, stored, size, monkeypatch):
    monkeypatch.chdir(stored.parent)  # the title names the runs dir: keep it free of tmp paths
    assert snap_compare(make_app(stored.name), terminal_size=size, press=["ctrl+r"])


def test_help(snap_compare, runs_dir):
    assert snap_compare(make_app(runs_dir), terminal_size=(80, 24), press=["f1"])


@pytest.mark.parametrize("size", [(80, 24), (120, 40)], ids=lambda s: f"{s[0]}x{s[1]}")
def test_the_help_screen_fits_without_wrapping_at_80x24_and_120x40(runs_dir, size):
    """Cramped at 80x24: each line of the help is drawn as one line of the screen."""
    from textual.widgets import Static
    from tui_helpers import run_async

    from app.tui.screens.help import HelpScreen, help_text

    async def scenario():
        app = make_app(runs_dir)
        async with app.run_test(size=size) as pilot:
            await pilot.press("f1")
            await pilot.pause()
            assert isinstance(app.screen, HelpScreen)
            lines = help_text(app.screen.sections).plain.splitlines()
            assert app.screen.query_one(Static).size.height == len(lines), "a help line wraps"

    run_async(scenario())


@pytest.mark.parametrize("size", [(80, 24), (120, 40)], ids=lambda s: f"{s[0]}x{s[1]}")
def test_the_live_view_is_not_cramped_at_80x24_and_120x40(stored, size):
    """Cramped at 80x24: the title is whole, not cut, and side-by-side charts keep a gutter, so a
    left chart's right-axis labels never touch the next chart's left-axis ones."""
    from rich.cells import cell_len
    from textual.widgets import Static
    from tui_helpers import run_async

    async def scenario():
        app = make_app(stored)
        async with app.run_test(size=size) as pilot:
            app.open_run("run-stratified")
            await pilot.pause()
            title = app.screen.query_one("#run-title", Static)
            shown = title.render().plain
            assert cell_len(shown) <= title.size.width - 2 and shown.startswith("run-stratified · Pendulum-v1")
            assert "seed 0" in shown
            returns, buffer = app.screen.query_one("#returns"), app.screen.query_one("#buffer")
            assert buffer.region.x - returns.region.right >= 2

    run_async(scenario())
