"""``view`` and ``eval``: a run's trained policy, watched in the terminal or as a GIF, and scored."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional

import typer
from pydantic import ValidationError

from app.cli.completion import complete_run_ids
from app.cli.exits import EXIT_BELOW, EXIT_FAILED, err, fail
from app.cli.ids import full_id
from app.cli.options import RUNS_DIR, choices, interactive, open_store, runs_dir_option
from app.cli.root import app
from app.cli.run_policies import (POLICY_HELP, PolicyChoice, env_checked_or_fail, policy_file,
                                  stored_config_or_fail)
from ddpg.configuration.presets import describe_errors
from ddpg.run.events import FinalEval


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
    """Watch a run's best policy in the terminal (p: its final or latest checkpoint's), or export a GIF of its checkpoint's."""
    from app.store import StoreError, check_run_id
    from ddpg.checkpoints.names import LATEST, CheckpointError
    from ddpg.configuration.models import stored_config
    from ddpg.envs.gl_platform import NoRenderer
    from ddpg.run.preflight import PreflightError, check_env

    run_id = full_id(runs_dir, "run", run_id)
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


EVAL_MAY_SET = ("env.id",)  # an env of the same spaces, say a harder variant; the rest is the policy's


@app.command("eval")
def evaluate(
    run_id: str = typer.Argument(..., metavar="RUN_ID", autocompletion=complete_run_ids,
                                 help="The run whose policy to score (see `ddpg-tui runs`)."),
    policy: PolicyChoice = typer.Option("best", "--policy", metavar=choices(PolicyChoice), help=POLICY_HELP),
    episodes: Optional[int] = typer.Option(None, "--episodes", min=1, max=10_000, metavar="N",
                                           help="Noise-free episodes [the run's train.final_eval_episodes, else 10]."),
    env_seed: Optional[int] = typer.Option(None, "--env-seed", min=0, metavar="S",
                                           help="Episode i resets with env seed S + i [the run's final evaluation's "
                                                "seeds, so its returns come again]."),
    set_: list[str] = typer.Option([], "--set", metavar="FIELD=VALUE",
                                   help="env.id=ENV_ID: score on another env with the same spaces."),
    gif: Optional[Path] = typer.Option(None, "--gif", metavar="FILE", help="Also write the first episode as a GIF."),
    fail_below: Optional[float] = typer.Option(None, "--fail-below", metavar="RETURN",
                                               help="Exit 3 if the mean return is below."),
    runs_dir: Optional[Path] = RUNS_DIR,
    json_out: bool = typer.Option(False, "--json", help="One JSON object on stdout: mean, sd, interval, returns."),
) -> None:
    """Score a stored run's best or final policy on noise-free episodes; the store is only read."""
    from ddpg.checkpoints.names import CheckpointError

    run_id = full_id(runs_dir, "run", run_id)
    path, config_json, _ = policy_file(runs_dir, run_id, policy.value, "evaluate")
    config = stored_config_or_fail(config_json, "evaluate")
    env_id = _eval_env(set_, config.env.id)
    env_checked_or_fail(env_id, "evaluate")
    from ddpg.checkpoints.policy_files import policy_actor  # torch: only once the input is valid
    from ddpg.run.policy_evaluation import evaluate_policy, final_eval_seed

    try:
        actor, info = policy_actor(path)
    except CheckpointError as exc:
        fail("cannot evaluate: damaged policy file", [str(exc)], code=EXIT_FAILED)
    info = _on_env(info, env_id)
    first_seed = final_eval_seed(config.train.seed) if env_seed is None else env_seed
    scored = evaluate_policy(actor, info, episodes or config.train.final_eval_episodes or 10, first_seed)
    if json_out:  # the fields of the run's own final_eval event, JSON as it writes them
        event = FinalEval(policy.value, info.step, len(scored.returns), scored.mean, scored.sd, scored.low,
                          scored.high, scored.returns, first_seed)
        typer.echo(json.dumps({"run_id": run_id, "env_id": env_id, **event.to_dict()}))
    else:
        interval = f" [{scored.low:,.1f}, {scored.high:,.1f}] (95% t)" if math.isfinite(scored.low) else ""
        spread = f", sd {scored.sd:,.1f}" if math.isfinite(scored.sd) else ""
        typer.echo(f"{run_id} {policy.value} policy (step {info.step:,}) on {env_id}: mean {scored.mean:,.1f}"
                   f"{interval}{spread}, {len(scored.returns)} episodes from env seed {first_seed}")
    if gif is not None:
        _write_gif(actor, env_id, first_seed, gif)
    if fail_below is not None and scored.mean < fail_below:
        err.print(f"mean return {scored.mean:,.1f} is below --fail-below {fail_below:g}", markup=False)
        raise typer.Exit(EXIT_BELOW)


def _eval_env(sets: list[str], env_id: str) -> str:
    from ddpg.configuration.presets import PresetError, flat_fields, parse_set

    for assignment in sets:
        try:
            fields = flat_fields(parse_set(assignment))
        except PresetError as exc:
            fail("invalid options", [str(exc)])
        for field, value in fields.items():
            if field not in EVAL_MAY_SET:
                fail("invalid options", [f"--set {field}: evaluation may set only {', '.join(EVAL_MAY_SET)}; the rest "
                                         "is the policy's"])
            env_id = str(value)
    return env_id


def _on_env(info, env_id: str):
    """The policy's info on ``env_id``, which must have the spaces the policy was trained on."""
    import dataclasses

    import numpy as np

    from ddpg.envs.make import create_env

    if env_id == info.env_id:
        return info
    env = create_env(env_id)
    obs_dim, act_dim = int(np.prod(env.observation_space.shape)), int(np.prod(env.action_space.shape))
    env.close()
    if (obs_dim, act_dim) != (info.obs_dim, info.act_dim):
        fail("invalid options", [f"--set env.id={env_id}: observations of {obs_dim} and actions of {act_dim}; the "
                                 f"policy takes {info.obs_dim} and gives {info.act_dim} ({info.env_id})"])
    return dataclasses.replace(info, env_id=env_id)


def _write_gif(actor, env_id: str, seed: int, gif: Path) -> None:
    from app.gif import write_gif
    from ddpg.run.render import actor_frames

    try:
        count = write_gif((f.rgb for f in actor_frames(actor, env_id, seed=seed)), gif)
    except OSError as exc:
        fail("cannot write the GIF", [str(exc)], code=EXIT_FAILED)
    err.print(f"wrote {count} frames to {gif}", markup=False)
