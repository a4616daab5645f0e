"""Watching a run's policy: frames of a real checkpoint drawn in half blocks; GIF export."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import needs_mujoco, require_renderer, run_cli
from PIL import Image
from tui_helpers import run_async, store_run, tiny_config, wait_for

from app.tui.app import make_app
from app.tui.screens.agent import AgentScreen
from app.tui.widgets.agent_view import HALF_BLOCK, AgentView, fit_pixels
from ddpg.run.render import policy_frames
from ddpg.run.trainer import train


def trained_run(runs_dir, run_id="watched", preset="pendulum-uniform") -> str:
    config = tiny_config(preset, steps=400)
    store_run(runs_dir, run_id, config, episodes=2)
    list(train(config, checkpoint_dir=runs_dir / run_id))
    return run_id


def test_policy_frames_are_a_noise_free_rollout(runs_dir):
    run_id = trained_run(runs_dir)
    frames = list(policy_frames(runs_dir / run_id / "latest.pt", max_steps=30))
    assert len(frames) == 31 and frames[0].rgb.shape == (500, 500, 3) and frames[0].rgb.dtype == np.uint8
    again = list(policy_frames(runs_dir / run_id / "latest.pt", max_steps=30))
    assert [f.episode_return for f in frames] == [f.episode_return for f in again]  # no noise
    assert not np.array_equal(frames[0].rgb, frames[-1].rgb)  # the pendulum moved


def test_fit_pixels_keeps_the_aspect_ratio():
    pixels = fit_pixels(np.zeros((500, 1000, 3), np.uint8), cols=80, rows=24)
    assert pixels.shape == (40, 80, 3)


@pytest.mark.parametrize("preset", ["pendulum-uniform", pytest.param("halfcheetah-uniform", marks=needs_mujoco)])
def test_the_agent_screen_draws_coloured_half_blocks(runs_dir, preset, monkeypatch):
    """Pendulum draws with pygame; HalfCheetah with MuJoCo's OpenGL, on the renderer chosen
    here without a display (EGL or OSMesa; the choice set in this process is undone after)."""
    if preset.startswith("halfcheetah"):
        require_renderer()
        for variable in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY"):
            monkeypatch.setenv(variable, "")
    run_id = trained_run(runs_dir, preset=preset)

    async def scenario():
        app = make_app(runs_dir, watch=run_id)
        async with app.run_test(size=(80, 24)) as pilot:
            await wait_for(pilot, lambda: isinstance(app.screen, AgentScreen)
                           and app.screen.query_one(AgentView).frames_shown >= 5, what="frames")
            view = app.screen.query_one(AgentView)
            strips = [view.render_line(y) for y in range(view.size.height)]
            cells = [s for strip in strips for s in strip if s.text == HALF_BLOCK]
            assert len(cells) > 500
            assert len({(s.style.color, s.style.bgcolor) for s in cells}) > 3  # a picture, not a fill
            await pilot.press("escape")
            assert not isinstance(app.screen, AgentScreen)

    run_async(scenario())


@pytest.mark.slow
def test_view_exports_a_gif_and_refuses_runs_without_checkpoints(runs_dir, tmp_path):
    run_id = trained_run(runs_dir)
    target = tmp_path / "policy.gif"
    out = run_cli("view", run_id, "--gif", str(target), "--max-steps", "20", runs_dir=runs_dir)
    assert out.returncode == 0, out.stderr
    assert Image.open(target).n_frames == 21
    store_run(runs_dir, "no-checkpoint", tiny_config(), episodes=1)
    out = run_cli("view", "no-checkpoint", "--gif", str(tmp_path / "x.gif"), runs_dir=runs_dir)
    assert out.returncode == 2 and "no checkpoint" in out.stderr
    assert not (tmp_path / "x.gif").exists()
