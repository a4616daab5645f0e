"""Regenerate docs/live-view.svg: a short real run (tiny networks) captured by Textual.

    .venv/bin/python docs/make_screenshot.py
"""

from __future__ import annotations

import asyncio
import tempfile
from pathlib import Path

from app.tui.app import make_app
from ddpg.configuration.builder import build_config

OUT = Path(__file__).with_name("live-view.svg")
CONFIG = build_config("pendulum-stratified", {
    "agent": {"hidden": [64, 64], "batch_size": 64},
    "train": {"steps": 8000, "warmup_steps": 400, "eval_every": 800, "eval_episodes": 2, "log_every": 100},
})


async def capture() -> None:
    with tempfile.TemporaryDirectory() as runs:
        app = make_app(runs, start=CONFIG)
        async with app.run_test(size=(120, 36)) as pilot:
            history = app.screen.history
            while history.active:
                await pilot.pause(0.5)
            await pilot.pause(1.5)  # every chart redrawn once more
            app.save_screenshot(str(OUT))


if __name__ == "__main__":
    asyncio.run(capture())
    print(f"wrote {OUT}")
