"""``view``: a run's trained policy, watched in the terminal or written as a GIF."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from pydantic import ValidationError

from app.cli.completion import complete_run_ids
from app.cli.exits import EXIT_FAILED, err, fail
from app.cli.options import RUNS_DIR, interactive, open_store, runs_dir_option
from app.cli.root import app
from ddpg.configuration.presets import describe_errors


@app.command()
def view(
    run_id: str = typer.Argument(..., metavar="RUN_ID", autocompletion=complete_run_ids,
                                 help="The run whose policy to watch."),
    gif: Optional[Path] = typer.Option(None, "--gif", metavar="FILE",
                                       help="Write an evaluation episode to this GIF instead."),
    seed: int = typer.Option(0, "--seed", min=0, metavar="N", help="Seed of the evaluation episode."),
    max_steps: Optional[int] = typer.Option(None, "--max-steps", min=1, metavar="N", help="Stop the episode early."),
    runs_dir: Optional[Path] = RUNS_DIR,
) -> None:
    """Watch a run's policy (latest checkpoint, no noise) in the terminal, or export a GIF."""
    from app.store import StoreError, check_run_id
    from ddpg.checkpoints.names import LATEST, CheckpointError
    from ddpg.configuration.models import stored_config
    from ddpg.envs.gl_platform import NoRenderer
    from ddpg.run.preflight import PreflightError, check_env

    with open_store(runs_dir) as store:
        try:
            config_json = store.get_run(check_run_id(run_id)).config_json
        except StoreError as exc:
            fail("cannot view", [str(exc)])
        checkpoint = store.run_dir(run_id) / LATEST
    if not checkpoint.exists():
        fail("cannot view", [f"run {run_id} has no checkpoint yet"])
    from ddpg.run.render import renderer_for  # torch: only for a run there is something to show of

    try:
        env_id = stored_config(config_json).env.id
        check_env(env_id)
        renderer = renderer_for(env_id)
    except PreflightError as exc:
        fail("cannot view", exc.lines)
    except ValidationError as exc:
        fail("cannot view: its stored config does not validate here", describe_errors(exc))
    except NoRenderer as exc:
        fail("cannot view", [str(exc)])
    if gif is None:
        if not interactive():
            fail("cannot view", ["watching needs a terminal; use --gif FILE to export instead"])
        from app.tui.app import make_app

        make_app(runs_dir_option(runs_dir), watch=run_id).run()
        return
    from app.gif import write_gif
    from ddpg.run.render import policy_frames

    try:
        count = write_gif((f.rgb for f in policy_frames(checkpoint, seed=seed, max_steps=max_steps)), gif)
    except CheckpointError as exc:
        fail("cannot view: damaged checkpoint", [str(exc)], code=EXIT_FAILED)
    except OSError as exc:
        fail("cannot write the GIF", [str(exc)], code=EXIT_FAILED)
    err.print(f"wrote {count} frames to {gif}" + (f", rendered with {renderer}" if renderer else ""))
