"""Snapshots of the main screens at 80x24 and 160x48 (regenerate: pytest --snapshot-update).

The live view shows a stored run made of fixed numbers, so no timing reaches a snapshot.
"""

from __future__ import annotations

import pytest
from tui_helpers import store_run

from app.tui.app import make_app
from ddpg.configuration.builder import build_config

SIZES = [(80, 24), (160, 48)]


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
