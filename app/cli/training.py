"""``run`` and ``resume``: train one run (or a population) in the dashboard or headless."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from pydantic import ValidationError

from app.cli.completion import complete_run_ids
from app.cli.configs import check_preflight, flag_overrides, resolve_config
from app.cli.exits import EXIT_FAILED, exit_for, fail
from app.cli.options import (FAIL_BELOW, JSON, NO_TENSORBOARD, RUNS_DIR, TENSORBOARD, Algorithm, Device, StrategyKind,
                             choices, episodes_option, interactive, runs_dir_option, set_option, steps_option,
                             tensorboard_option)
from app.cli.root import app, open_dashboard
from app.cli.ids import full_id
from app.cli.strategy_flags import given_parameters, with_strategy_flags
from ddpg.configuration.models import RunConfig
from ddpg.configuration.presets import describe_errors, preset_names

QUIET = typer.Option(False, "--quiet", "-q", help="Headless, without progress: the summary (or the --json "
                                                  "lines), a stopped run's resume command and the exit code stay.")


@app.command()
@with_strategy_flags
def run(
    preset: Optional[str] = typer.Option(None, "--preset", "-p", metavar="NAME|FILE", autocompletion=preset_names,
                                         help="Preset name (`ddpg-tui presets`) or path to a TOML file."),
    env: Optional[str] = typer.Option(None, "--env", metavar="ENV_ID", help="Gymnasium env id (continuous actions)."),
    algorithm: Optional[Algorithm] = typer.Option(
        None, "--algorithm", metavar=choices(Algorithm),
        help="The update: ddpg or td3 (agent.algorithm) [the preset's, or ddpg]. td3 also reads "
             "agent.policy_noise, agent.noise_clip and agent.policy_delay, which --set sets.",
    ),
    strategy: Optional[StrategyKind] = typer.Option(None, "--strategy", metavar=choices(StrategyKind),
                                                    help="Buffer sampling strategy."),
    buffer_size: Optional[int] = typer.Option(None, "--buffer-size", metavar="N", help="Replay capacity (transitions)."),
    episodes: Optional[int] = episodes_option(),
    steps: Optional[int] = steps_option(),
    seed: Optional[int] = typer.Option(None, "--seed", metavar="N",
                                       help="Seeds networks, noise, env and buffer (train.seed) [the preset's, or 0]."),
    set_: list[str] = set_option(),
    runs_dir: Optional[Path] = RUNS_DIR,
    no_ui: bool = typer.Option(
        False, "--no-ui",
        help="Headless: progress on stderr, summary at the end. Also what happens without "
             "this flag when stdin or stdout is not a terminal (scripts, CI), or with --json or --quiet.",
    ),
    json_out: bool = JSON,
    quiet: bool = QUIET,
    fail_below: Optional[float] = FAIL_BELOW,
    population: int = typer.Option(1, "--population", min=1, max=256, metavar="K",
                                   help="Train K agents (seeds seed..seed+K-1) together in one process, headless."),
    device: Optional[Device] = typer.Option(None, "--device", metavar=choices(Device),
                                            help="cpu or cuda (agent.device) [cpu]."),
    tensorboard: Optional[Path] = TENSORBOARD,
    no_tensorboard: bool = NO_TENSORBOARD,
    **strategy_params,  # a flag per strategy parameter (with_strategy_flags)
) -> None:
    """Train one run from a preset and/or flags: in the dashboard's live view, or headless."""
    flags = flag_overrides(env, given_parameters(strategy_params), buffer_size, episodes, steps, seed,
                           algorithm=algorithm, device=device)
    config = resolve_config(preset, strategy, flags, set_)
    check_preflight(config)
    tensorboard = tensorboard_option(tensorboard, no_tensorboard)
    output = dict(json_out=json_out, tensorboard=tensorboard, quiet=quiet,
                  resume_args=_resume_args(runs_dir, tensorboard))
    if population > 1:
        exit_for(*_population(config, population, runs_dir_option(runs_dir), output), fail_below)
        return
    if not (no_ui or json_out or quiet) and interactive():
        exit_for(*_dashboard_outcome(runs_dir_option(runs_dir), config, tensorboard), fail_below)
        return
    from app.headless import run_headless  # imports torch: only once the input is valid
    from app.store import StoreError

    try:
        outcome = run_headless(config, runs_dir_option(runs_dir), **output)
    except StoreError as exc:
        fail("cannot store the run", [str(exc)])
    exit_for(*outcome, fail_below)


def _dashboard_outcome(runs_dir: Path, config: RunConfig, tensorboard: Path | bool) -> tuple[str, float | None]:
    """The dashboard's first run, as the exit code sees it (quitting mid-run: interrupted)."""
    from app.store import RunStore

    run_id = open_dashboard(runs_dir, start=config, tensorboard=tensorboard)
    if run_id is None:
        return "failed", None
    with RunStore(runs_dir) as store:
        row = store.get_run(run_id)
    return row.status, row.final_eval


def _resume_args(runs_dir: Optional[Path], tensorboard: Path | bool) -> list[str]:
    """What ``ddpg-tui resume RUN_ID`` needs to be told again of a stopped run: where it is stored."""
    args = ["--runs-dir", str(runs_dir)] if runs_dir is not None else []
    if tensorboard is False:
        return [*args, "--no-tensorboard"]
    return [*args, "--tensorboard", str(tensorboard)] if tensorboard is not True else args


def _population(config: RunConfig, size: int, runs_dir: Path, output: dict) -> tuple[str, float | None]:
    from app.headless import run_population_headless
    from app.store import StoreError
    from ddpg.run.population_rules import check_population

    configs = [config.model_copy(update={"train": config.train.model_copy(update={"seed": config.train.seed + k})})
               for k in range(size)]
    try:
        check_population(configs)
        return run_population_headless(configs, runs_dir, **output)
    except ValueError as exc:
        fail("invalid configuration", [f"--population: {exc}"])
    except StoreError as exc:
        fail("cannot store the run", [str(exc)])


@app.command()
def resume(
    run_id: str = typer.Argument(..., metavar="RUN_ID", autocompletion=complete_run_ids,
                                 help="The run to continue (see `ddpg-tui runs`)."),
    runs_dir: Optional[Path] = RUNS_DIR,
    no_ui: bool = typer.Option(False, "--no-ui", help="Headless: progress on stderr, summary at the end."),
    json_out: bool = JSON,
    quiet: bool = QUIET,
    fail_below: Optional[float] = FAIL_BELOW,
    tensorboard: Optional[Path] = TENSORBOARD,
    no_tensorboard: bool = NO_TENSORBOARD,
) -> None:
    """Continue an interrupted or crashed run from its last checkpoint to its planned end."""
    from app.headless import resume_headless
    from app.store import RunStore, StoreError, check_run_id
    from ddpg.checkpoints.names import CheckpointError
    from ddpg.configuration.models import stored_config
    from ddpg.run.preflight import PreflightError, check_env

    tensorboard = tensorboard_option(tensorboard, no_tensorboard)
    run_id = full_id(runs_dir, "run", run_id)
    try:
        with RunStore(runs_dir_option(runs_dir), create=False) as store:
            check_env(stored_config(store.get_run(check_run_id(run_id)).config_json).env.id)
        outcome = resume_headless(check_run_id(run_id), runs_dir_option(runs_dir), json_out=json_out,
                                  tensorboard=tensorboard, quiet=quiet,
                                  resume_args=_resume_args(runs_dir, tensorboard))
    except StoreError as exc:
        fail("cannot resume", [str(exc)])
    except PreflightError as exc:
        fail("cannot resume", exc.lines)
    except ValidationError as exc:
        fail("cannot resume: its stored config does not validate here", describe_errors(exc))
    except CheckpointError as exc:
        fail("cannot resume: damaged checkpoint", [str(exc)], code=EXIT_FAILED)
    exit_for(*outcome, fail_below)
