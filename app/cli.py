"""The ``ddpg-tui`` command line.

Exit codes scripts rely on: 0 finished, 1 training failed, 2 invalid input,
3 below ``--fail-below``, 130 interrupted.
"""

from __future__ import annotations

import enum
import inspect
import json
import os
import sqlite3
import sys
from pathlib import Path
from typing import NoReturn, Optional, get_args

import typer
from pydantic import ValidationError
from rich.console import Console
from rich.table import Table

from ddpg import __version__, strategies
from ddpg.configuration.models import AgentConfig, RunConfig
from ddpg.configuration.grids import grid_names
from ddpg.configuration.spaces import space_names
from ddpg.configuration.presets import (PresetError, build_config, describe_errors, field_overrides, list_presets, parse_set,
                          preset_names)

EXIT_FAILED, EXIT_INVALID, EXIT_BELOW, EXIT_INTERRUPTED = 1, 2, 3, 130

app = typer.Typer(
    name="ddpg-tui",
    help="DDPG with replay-buffer sampling strategies: train, watch and compare runs.\n\n"
    "With no command, opens the dashboard; where stdin or stdout is not a terminal it prints "
    "this help instead, and `run` trains headless as with --no-ui.",
    no_args_is_help=False,  # no command opens the dashboard (help where stdout is no terminal)
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # Click's plain help: "[default: ...]" in a help text is text, not Rich markup
    context_settings={"help_option_names": ["-h", "--help"]},
)
err = Console(stderr=True, highlight=False)


StrategyKind = enum.Enum("StrategyKind", {kind: kind for kind in strategies.kinds()}, type=str)
Device = enum.Enum("Device", {d: d for d in get_args(AgentConfig.model_fields["device"].annotation)}, type=str)


def choices(kinds: type[enum.Enum]) -> str:
    """A choice option's metavar, as Click writes one: ``[cpu|cuda]``."""
    return "[" + "|".join(k.value for k in kinds) + "]"


def fail(title: str, lines: list[str] = (), code: int = EXIT_INVALID) -> NoReturn:
    err.print(f"[bold red]ddpg-tui: {title}[/]", markup=True)
    for line in list(lines)[:20]:
        err.print(f"  {line}", markup=False, soft_wrap=True)
    raise typer.Exit(code)


def runs_dir_option(value: Optional[Path]) -> Path:
    return value or Path(os.environ.get("DDPG_TUI_RUNS_DIR") or "runs")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"ddpg-tui {__version__}")
        raise typer.Exit()


def _store_rows(ctx: typer.Context, query: str) -> list[tuple]:
    """Rows of the store that the command's ``--runs-dir`` (or its default) names, read through
    the read-only connection; none where there is no store or no such table yet."""
    from app.store import StoreError
    from app.sweeps.reader import SweepReader

    try:
        with SweepReader(runs_dir_option(ctx.params.get("runs_dir"))) as reader:
            return [tuple(row) for row in reader.db.execute(query)]
    except (StoreError, sqlite3.Error):
        return []


def complete_run_ids(ctx: typer.Context) -> list[tuple[str, str]]:
    """Shell completion: the store's run ids, each described by status, env and strategy."""
    return _store_rows(ctx, "SELECT run_id, status || ' ' || env_id || ' ' || strategy FROM runs ORDER BY created_at")


def complete_sweep_ids(ctx: typer.Context) -> list[tuple[str, str]]:
    """Shell completion: the store's sweep ids, each described by its grid."""
    return _store_rows(ctx, "SELECT sweep_id, grid FROM sweeps ORDER BY created_at")


def complete_study_ids(ctx: typer.Context) -> list[tuple[str, str]]:
    """Shell completion: the store's study ids, each described by its space and status."""
    return _store_rows(ctx, "SELECT study_id, space || ' ' || status FROM studies ORDER BY created_at")


def complete_compare_targets(ctx: typer.Context) -> list[tuple[str, str]]:
    return complete_sweep_ids(ctx) + complete_run_ids(ctx)


RUNS_DIR = typer.Option(None, "--runs-dir", metavar="DIR",
                        help="Run store folder [default: $DDPG_TUI_RUNS_DIR or ./runs].")
JSON = typer.Option(False, "--json", help="Machine-readable output on stdout.")
FAIL_BELOW = typer.Option(None, "--fail-below", metavar="RETURN", help="Exit 3 if the final eval mean is below.")
TENSORBOARD = typer.Option(None, "--tensorboard", metavar="DIR",
                           help="Write TensorBoard event files to DIR/RUN_ID/ instead of the run's own "
                                "folder, RUNS_DIR/RUN_ID/.")
NO_TENSORBOARD = typer.Option(False, "--no-tensorboard", help="Write no TensorBoard event files.")


def tensorboard_option(value: Optional[Path], off: bool) -> Path | bool:
    """Where runs write for TensorBoard: True (their folder in the store), DIR, or False.
    Checked before anything is written: exits 2 naming --tensorboard."""
    from app.tensorboard import check_log_dir

    if value is None:
        return not off
    if off:
        fail("invalid options", ["--tensorboard DIR and --no-tensorboard: give one"])
    try:
        check_log_dir(value)
    except ValueError as exc:
        fail("invalid options", [f"--tensorboard {value}: {exc}"])
    return value


def interactive() -> bool:
    """The dashboard needs a terminal on both ends; scripts and CI get the headless path."""
    return sys.stdin.isatty() and sys.stdout.isatty()


def open_dashboard(runs_dir: Path, start: RunConfig | None = None, tensorboard: Path | bool = True) -> str | None:
    """Run the Textual app until it quits; returns the id of the run ``start`` began."""
    from app.store import StoreError
    from app.tui.app import make_app

    try:
        dashboard = make_app(runs_dir, start=start, tensorboard=tensorboard)
    except StoreError as exc:
        fail("cannot open the run store", [str(exc)])
    dashboard.run()
    return dashboard.first_run_id if start is not None else None


@app.callback(invoke_without_command=True)
def main(
    ctx: typer.Context,
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
    runs_dir: Optional[Path] = RUNS_DIR,
) -> None:
    """With no command: the dashboard (see the app's help)."""
    if ctx.invoked_subcommand is not None:
        return
    if not interactive():
        typer.echo(ctx.get_help())
        raise typer.Exit()
    open_dashboard(runs_dir_option(runs_dir))


def _flag_overrides(env, beta, x, ratio, buffer_size, episodes, steps, seed) -> dict:
    if episodes is not None and steps is not None:
        fail("invalid options", ["--episodes and --steps: give one budget, not both"])
    budget = ("episodes", episodes) if episodes is not None else ("steps", steps) if steps is not None else None
    params = {k: v for k, v in (("beta", beta), ("x", x), ("ratio", ratio)) if v is not None}
    return field_overrides(env=env, strategy_params=params, buffer_size=buffer_size, budget=budget, seed=seed)


def resolve_config(preset, strategy, flags: dict, sets: list[str]) -> RunConfig:
    """Preset, then flags, then ``--set``; exits 2 with the field and the rule on bad input."""
    try:
        overrides = [flags, *(parse_set(s) for s in sets)]
        return build_config(preset, *overrides, strategy_kind=strategy.value if strategy else None)
    except PresetError as exc:
        fail("invalid preset", [str(exc)])
    except ValidationError as exc:
        fail("invalid configuration", describe_errors(exc))


def check_preflight(config: RunConfig) -> None:
    """Device, env and memory, as the dashboard checks them before Start; exits 2."""
    from ddpg.run.preflight import PreflightError, preflight

    try:
        preflight(config)
    except PreflightError as exc:
        fail("invalid configuration", exc.lines)


@app.command()
def run(
    preset: Optional[str] = typer.Option(None, "--preset", "-p", metavar="NAME|FILE", autocompletion=preset_names,
                                         help="Preset name (`ddpg-tui presets`) or path to a TOML file."),
    env: Optional[str] = typer.Option(None, "--env", metavar="ENV_ID", help="Gymnasium env id (continuous actions)."),
    strategy: Optional[StrategyKind] = typer.Option(None, "--strategy", metavar=choices(StrategyKind),
                                                    help="Buffer sampling strategy."),
    beta: Optional[float] = typer.Option(None, "--beta", metavar="FLOAT", help="Softmax temperature (> 0)."),
    x: Optional[float] = typer.Option(None, "--x", metavar="FLOAT", help="Stratified threshold offset in std units."),
    ratio: Optional[float] = typer.Option(None, "--ratio", metavar="FLOAT",
                                          help="Stratified share of good samples [0, 1]."),
    buffer_size: Optional[int] = typer.Option(None, "--buffer-size", metavar="N", help="Replay capacity (transitions)."),
    episodes: Optional[int] = typer.Option(None, "--episodes", metavar="N", help="Budget in episodes."),
    steps: Optional[int] = typer.Option(None, "--steps", metavar="N", help="Budget in env steps."),
    seed: Optional[int] = typer.Option(None, "--seed", metavar="N",
                                       help="Seeds networks, noise, env and buffer (train.seed) [the preset's, or 0]."),
    set_: list[str] = typer.Option([], "--set", metavar="FIELD=VALUE",
                                   help="Override any field: dotted.field=value (repeatable)."),
    runs_dir: Optional[Path] = RUNS_DIR,
    no_ui: bool = typer.Option(
        False, "--no-ui",
        help="Headless: progress bar on stderr, summary at the end. Also what happens without "
             "this flag when stdin or stdout is not a terminal (scripts, CI) or with --json.",
    ),
    json_out: bool = JSON,
    fail_below: Optional[float] = FAIL_BELOW,
    population: int = typer.Option(1, "--population", min=1, max=256, metavar="K",
                                   help="Train K agents (seeds seed..seed+K-1) together in one process, headless."),
    device: Optional[Device] = typer.Option(None, "--device", metavar=choices(Device),
                                            help="cpu or cuda (agent.device) [cpu]."),
    tensorboard: Optional[Path] = TENSORBOARD,
    no_tensorboard: bool = NO_TENSORBOARD,
) -> None:
    """Train one run from a preset and/or flags: in the dashboard's live view, or headless."""
    flags = _flag_overrides(env, beta, x, ratio, buffer_size, episodes, steps, seed)
    if device is not None:
        flags["agent"] = {"device": device.value}
    config = resolve_config(preset, strategy, flags, set_)
    check_preflight(config)
    tensorboard = tensorboard_option(tensorboard, no_tensorboard)
    if population > 1:
        _exit_for(*_population(config, population, runs_dir_option(runs_dir), json_out, tensorboard), fail_below)
        return
    if not (no_ui or json_out) and interactive():
        _exit_for(*_dashboard_outcome(runs_dir_option(runs_dir), config, tensorboard), fail_below)
        return
    from app.headless import run_headless  # imports torch: only once the input is valid
    from app.store import StoreError

    try:
        outcome = run_headless(config, runs_dir_option(runs_dir), json_out=json_out, tensorboard=tensorboard)
    except StoreError as exc:
        fail("cannot store the run", [str(exc)])
    _exit_for(*outcome, fail_below)


def _dashboard_outcome(runs_dir: Path, config: RunConfig, tensorboard: Path | bool) -> tuple[str, float | None]:
    """The dashboard's first run, as the exit code sees it (quitting mid-run: interrupted)."""
    from app.store import RunStore

    run_id = open_dashboard(runs_dir, start=config, tensorboard=tensorboard)
    if run_id is None:
        return "failed", None
    with RunStore(runs_dir) as store:
        row = store.get_run(run_id)
    return row.status, row.final_eval


def _population(config: RunConfig, size: int, runs_dir: Path, json_out: bool,
                tensorboard: Path | bool) -> tuple[str, float | None]:
    from app.headless import run_population_headless
    from app.store import StoreError
    from ddpg.run.population_rules import check_population

    configs = [config.model_copy(update={"train": config.train.model_copy(update={"seed": config.train.seed + k})})
               for k in range(size)]
    try:
        check_population(configs)
        return run_population_headless(configs, runs_dir, json_out=json_out, tensorboard=tensorboard)
    except ValueError as exc:
        fail("invalid configuration", [f"--population: {exc}"])
    except StoreError as exc:
        fail("cannot store the run", [str(exc)])


def _exit_for(status: str, final_eval: float | None, fail_below: float | None) -> None:
    if status == "failed":
        raise typer.Exit(EXIT_FAILED)
    if status == "interrupted":
        raise typer.Exit(EXIT_INTERRUPTED)
    if fail_below is not None and (final_eval is None or final_eval < fail_below):
        err.print(f"final evaluation {final_eval} is below --fail-below {fail_below}")
        raise typer.Exit(EXIT_BELOW)


@app.command()
def resume(
    run_id: str = typer.Argument(..., metavar="RUN_ID", autocompletion=complete_run_ids,
                                 help="The run to continue (see `ddpg-tui runs`)."),
    runs_dir: Optional[Path] = RUNS_DIR,
    no_ui: bool = typer.Option(False, "--no-ui", help="Headless: progress bar on stderr, summary at the end."),
    json_out: bool = JSON,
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
    try:
        with RunStore(runs_dir_option(runs_dir), create=False) as store:
            check_env(stored_config(store.get_run(check_run_id(run_id)).config_json).env.id)
        outcome = resume_headless(check_run_id(run_id), runs_dir_option(runs_dir), json_out=json_out,
                                  tensorboard=tensorboard)
    except StoreError as exc:
        fail("cannot resume", [str(exc)])
    except PreflightError as exc:
        fail("cannot resume", exc.lines)
    except ValidationError as exc:
        fail("cannot resume: its stored config does not validate here", describe_errors(exc))
    except CheckpointError as exc:
        fail("cannot resume: damaged checkpoint", [str(exc)], code=EXIT_FAILED)
    _exit_for(*outcome, fail_below)


def _key_parameters(config: RunConfig) -> str:
    budget = f"{config.train.steps:,} steps" if config.train.steps else f"{config.train.episodes:,} episodes"
    return f"buffer {config.buffer.size:,}, {budget}, seed {config.train.seed}"


@app.command()
def presets(json_out: bool = JSON) -> None:
    """List the shipped presets."""
    infos = list_presets()
    if json_out:
        for info in infos:
            c = info.config
            record = {"name": info.name, "error": info.error}
            if c is not None:
                strategy = c.buffer.strategy.model_dump()
                record = {"name": info.name, "description": c.description, "env": c.env.id,
                          "strategy": strategy, "buffer_size": c.buffer.size,
                          "steps": c.train.steps, "episodes": c.train.episodes}
            typer.echo(json.dumps(record))
        return
    table = Table("name", "env", "strategy", "parameters", title="presets", title_justify="left")
    for info in infos:
        c = info.config
        if c is None:
            table.add_row(info.name, "[red]invalid[/]", info.error or "", "")
        else:
            table.add_row(info.name, c.env.id, c.strategy_summary(), _key_parameters(c))
    Console().print(table)


def _open_store(runs_dir: Optional[Path]):
    from app.store import RunStore, StoreError

    try:
        return RunStore(runs_dir_option(runs_dir), create=False)
    except StoreError as exc:
        fail("no runs", [str(exc)])


RUNS_LIMIT = 50  # runs the table lists unless --limit or --all says otherwise


@app.command()
def runs(
    runs_dir: Optional[Path] = RUNS_DIR,
    json_out: bool = typer.Option(False, "--json", help="Machine-readable output on stdout: every run "
                                          "(--limit N: the newest N), oldest first."),
    limit: Optional[int] = typer.Option(None, "--limit", "-n", min=1, metavar="N",
                                        help=f"List the newest N runs [{RUNS_LIMIT}; with --json, all]."),
    all_runs: bool = typer.Option(False, "--all", "-a", help="List every run."),
) -> None:
    """List the runs in the store: the newest, oldest first (--limit N, --all)."""
    if limit is not None and all_runs:
        fail("invalid options", ["--limit N and --all: give one"])
    if limit is None and not (all_runs or json_out):
        limit = RUNS_LIMIT
    with _open_store(runs_dir) as store:
        rows = store.newest_runs(limit)[::-1]
        total = store.count_runs() if limit is not None else len(rows)
    if json_out:
        for row in rows:
            typer.echo(json.dumps(row.to_dict()))
        return
    title = f"runs in {runs_dir_option(runs_dir)}"
    if len(rows) < total:
        title += f" · the newest {len(rows):,} of {total:,} (--all lists every run, --limit N the newest N)"
    table = Table("run id", "status", "env", "strategy", "products", "episodes", "steps", "last return",
                  "best eval", title=title, title_justify="left")
    for r in rows:
        fmt = lambda v: "" if v is None else f"{v:,.1f}"  # noqa: E731
        table.add_row(r.run_id, r.status, r.env_id, r.strategy, r.precision or "", f"{r.episodes:,}", f"{r.steps:,}",
                      fmt(r.last_return), fmt(r.best_eval))
    Console().print(table)


@app.command()
def export(
    run_ids: list[str] = typer.Argument(..., metavar="RUN_ID", autocompletion=complete_run_ids,
                                        help="One or more run ids."),
    csv_path: Path = typer.Option(..., "--csv", metavar="FILE", help="CSV file to write ('-' for stdout)."),
    evals: bool = typer.Option(False, "--evals", help="Export the evaluation rows instead of episodes."),
    runs_dir: Optional[Path] = RUNS_DIR,
) -> None:
    """Export runs' per-episode (or evaluation) rows as CSV."""
    from app.store import StoreError, export_csv
    from ddpg.checkpoints.atomic import atomic_write

    with _open_store(runs_dir) as store:
        try:
            if str(csv_path) == "-":
                export_csv(store, run_ids, sys.stdout, evals=evals)
                return
            with atomic_write(csv_path, "w", newline="", encoding="utf-8") as out:
                count = export_csv(store, run_ids, out, evals=evals)  # checks every id first
        except StoreError as exc:
            fail("cannot export", [str(exc)])
    err.print(f"wrote {count:,} rows to {csv_path}")


class CompareMetric(str, enum.Enum):
    final = "final"
    auc = "auc"
    eval = "eval"
    distance = "distance"


class PrimaryTest(str, enum.Enum):
    paired_t = "paired-t"
    wilcoxon = "wilcoxon"


class HolmFamily(str, enum.Enum):
    metric = "metric"
    all = "all"


@app.command()
def compare(
    targets: list[str] = typer.Argument(..., metavar="SWEEP_ID | RUN_ID", autocompletion=complete_compare_targets,
                                        help="A sweep (its configurations), or runs grouped by configuration."),
    png: Optional[Path] = typer.Option(None, "--png", metavar="FILE",
                                       help="Write the return curves (report's Figure 1) as PNG."),
    csv_path: Optional[Path] = typer.Option(None, "--csv", metavar="FILE", help="Write every number as CSV."),
    baseline: Optional[str] = typer.Option(None, "--baseline", metavar="CONFIGURATION",
                                           help="Configuration to compare against (name or unique prefix) "
                                                "[the grid's analysis.baseline, else the only uniform one]."),
    seed: int = typer.Option(0, "--seed", min=0, metavar="N", help="Seed of the IQM's BCa bootstrap (10 runs or more)."),
    metric: Optional[CompareMetric] = typer.Option(None, "--metric", metavar=choices(CompareMetric),
                                                   help="The metric reported first: final or AUC training return, eval "
                                                        "(the run's last noise-free evaluation), or distance (the body's "
                                                        "x progress over the last 10 episodes) [the grid's, else final]."),
    test: Optional[PrimaryTest] = typer.Option(None, "--test", metavar=choices(PrimaryTest),
                                               help="The primary test of paired differences, with its own interval: "
                                                    "the paired t test (mean, t interval) or the Wilcoxon signed-rank "
                                                    "test (Hodges-Lehmann pseudo-median, exact interval) [the grid's, "
                                                    "else paired-t]."),
    margin: Optional[str] = typer.Option(None, "--margin", metavar="M",
                                         help="Equivalence margin: a return, or 5% of the baseline's mean; adds the "
                                              "TOST and the verdict 'equivalent within ±M' [the grid's, else none]."),
    family: Optional[HolmFamily] = typer.Option(None, "--family", metavar=choices(HolmFamily),
                                                help="Holm's family: every comparison of one metric, or all metrics "
                                                     "and comparisons at once [the grid's, else metric]."),
    plan_effect: Optional[str] = typer.Option(None, "--plan", metavar="EFFECT",
                                              help="Read the runs as a pilot: the seeds a paired t test needs to detect "
                                                   "EFFECT (a return, or 10% of the baseline's mean) with 80% power "
                                                   "after Holm, and the fresh seed block to add."),
    runs_dir: Optional[Path] = RUNS_DIR,
    json_out: bool = JSON,
) -> None:
    """Compare configurations against a baseline: one primary test per comparison (paired t by default) with its own interval, Holm over a named family, equivalence within a margin, the minimum detectable effect, a verdict."""
    from app.compare import CompareError, check_outputs, compare_groups, declared_analysis, resolve_options, \
        resolve_targets
    from app.compare_report import json_lines, render_table, write_outputs

    with _open_store(runs_dir) as store:
        try:
            check_outputs(png, csv_path)
            analysis, grid = declared_analysis(store, targets)
            options, effect = resolve_options(analysis, seed=seed, test=test and test.value, margin=margin,
                                              family=family and family.value, plan=plan_effect)
            groups, notes = resolve_targets(store, targets)
            comparison = compare_groups(store, groups, baseline or analysis.baseline,
                                        metric=metric.value if metric else analysis.metric, options=options,
                                        notes=notes, baseline_option="--baseline" if baseline else "[analysis] baseline")
            if effect is not None and (png or csv_path):
                raise CompareError("--plan: prints a plan, not a comparison; give --png or --csv without it")
        except CompareError as exc:
            fail("cannot compare", exc.lines)
    for note in comparison.notes:
        err.print(f"note: {note}", markup=False)
    if effect is not None:
        _print_plan(comparison, effect, grid, json_out)
        return
    if json_out:
        for line in json_lines(comparison):
            typer.echo(line)
    else:
        Console().print(render_table(comparison))
    try:
        for line in write_outputs(comparison, png, csv_path):
            err.print(line, markup=False)
    except OSError as exc:
        fail("cannot write the comparison", [str(exc)], code=EXIT_FAILED)


def _print_plan(comparison, effect: tuple[float, bool], grid: str | None, json_out: bool) -> None:
    from app.planning import plan, render_plan

    planned = plan(comparison, effect)
    if json_out:
        for row in planned.rows:
            typer.echo(json.dumps(row.record(planned.first_fresh_seed), ensure_ascii=False))
    else:
        Console().print(render_plan(planned, comparison, grid))


class SweepBackend(str, enum.Enum):
    local = "local"
    ray = "ray"


@app.command()
def sweep(
    grid: Optional[str] = typer.Argument(None, metavar="GRID", autocompletion=grid_names,
                                         help="A shipped grid's name (`presets/grids/`) or a TOML path."),
    resume_id: Optional[str] = typer.Option(None, "--resume", metavar="SWEEP_ID", autocompletion=complete_sweep_ids,
                                            help="Continue a sweep: finished trials are kept, the rest resume from their checkpoints."),
    seeds: Optional[int] = typer.Option(None, "--seeds", min=1, max=10_000, metavar="N",
                                        help="Seeds per configuration [the grid's]."),
    seed_start: Optional[int] = typer.Option(None, "--seed-start", min=0, max=2**31 - 10_001, metavar="K",
                                             help="First seed: seeds K..K+N-1, a fresh block to replicate a result "
                                                  "[the grid's seed_start, else 0]."),
    episodes: Optional[int] = typer.Option(None, "--episodes", metavar="N", help="Budget of every trial, in episodes."),
    steps: Optional[int] = typer.Option(None, "--steps", metavar="N", help="Budget of every trial, in env steps."),
    set_: list[str] = typer.Option([], "--set", metavar="FIELD=VALUE",
                                   help="Override a field of every trial: dotted.field=value (repeatable)."),
    backend: SweepBackend = typer.Option(SweepBackend.local, "--backend", metavar=choices(SweepBackend),
                                         help="local: a process pool; ray: Ray Tune."),
    workers: Optional[int] = typer.Option(None, "--workers", metavar="N", help="Processes at once [one per core]."),
    population: int = typer.Option(1, "--population", min=1, max=256, metavar="K",
                                   help="Train up to K fresh trials of one env, network shape and steps budget "
                                        "per process, as one population with batched networks (local backend)."),
    address: Optional[str] = typer.Option(None, "--address", metavar="ADDRESS",
                                          help="Ray cluster to join: auto or HOST:PORT [a local Ray]."),
    runs_dir: Optional[Path] = RUNS_DIR,
    no_ui: bool = typer.Option(False, "--no-ui", help="Headless, as every sweep driver runs: one progress bar for the "
                               "sweep; watch it in the dashboard with `ddpg-tui sweeps --watch SWEEP_ID`."),
    json_out: bool = JSON,
    tensorboard: Optional[Path] = TENSORBOARD,
    no_tensorboard: bool = NO_TENSORBOARD,
) -> None:
    """Run a grid of configurations x seeds as trials on a process pool or a Ray cluster."""
    from app.store import StoreError
    from app.sweeps.errors import SweepError
    from app.sweeps.start import make_backend, plan, resume_sweep, start_sweep

    if (grid is None) == (resume_id is None):
        fail("invalid sweep", ["give a GRID to start a sweep, or --resume SWEEP_ID to continue one (not both)"])
    tensorboard = tensorboard_option(tensorboard, no_tensorboard)
    try:
        if resume_id is not None:
            given = [n for n, v in (("--seeds", seeds), ("--seed-start", seed_start), ("--episodes", episodes),
                                    ("--steps", steps)) if v is not None]
            if given or set_:
                raise SweepError(f"{', '.join(given + ['--set'] * bool(set_))}: a resumed sweep keeps its trials' configs")
            runner = make_backend(backend.value, workers, address, population)
            counts = resume_sweep(runs_dir_option(runs_dir), resume_id, runner, json_out=json_out,
                                  tensorboard=tensorboard)
        else:
            flags = _flag_overrides(None, None, None, None, None, episodes, steps, None)
            planned = plan(grid, [flags, *(parse_set(s) for s in set_)], seeds, seed_start)
            for config in {t.configuration: t.config for t in planned}.values():
                check_preflight(config)
            runner = make_backend(backend.value, workers, address, population)
            sweep_id, counts = start_sweep(runs_dir_option(runs_dir), grid, planned, runner, json_out=json_out,
                                           tensorboard=tensorboard)
            err.print(f"sweep {sweep_id}", markup=False)
    except (SweepError, PresetError) as exc:
        fail("invalid sweep", getattr(exc, "lines", [str(exc)]))
    except StoreError as exc:
        fail("cannot run the sweep", [str(exc)])
    err.print("trials: " + ", ".join(f"{n} {status}" for status, n in sorted(counts.items())), markup=False)
    if counts.get("failed"):
        raise typer.Exit(EXIT_FAILED)
    if set(counts) != {"finished"}:
        raise typer.Exit(EXIT_INTERRUPTED)


@app.command()
def sweeps(
    watch: Optional[str] = typer.Option(None, "--watch", metavar="SWEEP_ID", autocompletion=complete_sweep_ids,
                                        help="Follow the sweep in the dashboard (without a terminal, or with --json: print its trials)."),
    runs_dir: Optional[Path] = RUNS_DIR,
    json_out: bool = JSON,
) -> None:
    """List the sweeps in the store, or watch one: its trials and each configuration's curve over seeds."""
    from app.sweeps.listing import check_sweep, print_sweep, print_sweeps

    _list_or_watch(("sweep", "sweeps"), runs_dir, watch, json_out, print_sweeps, print_sweep, check_sweep)


def _list_or_watch(names: tuple[str, str], runs_dir: Optional[Path], watch: Optional[str], json_out: bool,
                   print_all, print_one, check_one) -> None:
    """``sweeps`` and ``studies``: list them, print one (``--watch`` without a terminal or with
    ``--json``), or open the dashboard on one once the store is known to hold it."""
    from app.store import StoreError

    kind, kinds = names
    root = runs_dir_option(runs_dir)
    headless = json_out or not interactive()
    try:
        if watch is None:
            print_all(root, json_out=json_out)
        elif headless:
            print_one(root, watch, json_out=json_out)
        else:
            check_one(root, watch)
    except StoreError as exc:
        fail(f"cannot read the {kinds}" if watch is None else f"cannot watch the {kind}", [str(exc)])
    if watch is not None and not headless:
        from app.tui.app import make_app

        make_app(root, **{kind: watch}).run()


class Pruner(str, enum.Enum):
    median = "median"
    none = "none"


def _given(**options) -> list[str]:
    """The names of the options given (not None, not empty), as ``--seeds, --set``."""
    return [f"--{name.replace('_', '-')}" for name, value in options.items() if value not in (None, [])]


@app.command()
def tune(
    space: Optional[str] = typer.Argument(None, metavar="SPACE", autocompletion=space_names,
                                          help="A shipped search space's name (`presets/spaces/`) or a TOML path."),
    resume_id: Optional[str] = typer.Option(None, "--resume", metavar="STUDY_ID", autocompletion=complete_study_ids,
                                            help="Continue a study: its unfinished trials from their runs' "
                                                 "checkpoints, then new trials."),
    confirm_id: Optional[str] = typer.Option(None, "--confirm", metavar="STUDY_ID", autocompletion=complete_study_ids,
                                             help="Train the study's best trial again on fresh seeds beside its base "
                                                  "(and --against presets), and compare them paired by seed."),
    against: list[str] = typer.Option([], "--against", metavar="PRESET", autocompletion=preset_names,
                                      help="With --confirm: a preset to set against the best too, on the study's "
                                           "budget (repeatable)."),
    trials: Optional[int] = typer.Option(None, "--trials", min=1, max=100_000, metavar="N",
                                         help="Trials to run [the space's]; with --resume, trials to add."),
    seeds: Optional[int] = typer.Option(None, "--seeds", min=1, max=1_000, metavar="K",
                                        help="Runs per trial, seeds 0..K-1 [the space's]; with --confirm, the fresh "
                                             "seeds [10]."),
    episodes: Optional[int] = typer.Option(None, "--episodes", metavar="N", help="Budget of every run, in episodes."),
    steps: Optional[int] = typer.Option(None, "--steps", metavar="N", help="Budget of every run, in env steps."),
    set_: list[str] = typer.Option([], "--set", metavar="FIELD=VALUE",
                                   help="Override a field of every run: dotted.field=value (repeatable)."),
    metric: Optional[CompareMetric] = typer.Option(None, "--metric",
                                                   help="A trial's value: the IQM over its seeds of the final or AUC "
                                                        "training return, of the last evaluation, or of the final "
                                                        "distance, as in compare [final]."),
    pruner: Optional[Pruner] = typer.Option(None, "--pruner",
                                            help="median: stop a trial whose curve falls below the median of the "
                                                 "complete trials at the same episode (the space's [pruner] sets its "
                                                 "patience); on --backend ray, ASHA, which keeps the better half of "
                                                 "the trials at each rung from warmup_episodes on; none [median]."),
    seed: Optional[int] = typer.Option(None, "--seed", min=0, max=2**31 - 1, metavar="N",
                                       help="Seed of the sampler (TPE) [the space's]; runs' seeds are 0..K-1."),
    backend: SweepBackend = typer.Option(SweepBackend.local, "--backend", metavar=choices(SweepBackend),
                                         help="local: trials one after another, a trial's runs on a process pool; "
                                              "ray: trials at once as Ray Tune trials, pruned by ASHA."),
    workers: Optional[int] = typer.Option(None, "--workers", metavar="N",
                                          help="Processes at once [one per core]; on Ray, trials at once [the "
                                               "cluster's CPUs]."),
    population: int = typer.Option(1, "--population", min=1, max=256, metavar="K",
                                   help="Train a trial's fresh runs K to a process, as one population with batched "
                                        "networks (local backend; on Ray a trial's seeds train as one where they "
                                        "can)."),
    address: Optional[str] = typer.Option(None, "--address", metavar="ADDRESS",
                                          help="Ray cluster to join: auto or HOST:PORT [a local Ray]."),
    best_preset: Optional[Path] = typer.Option(None, "--best-preset", metavar="FILE",
                                               help="Write the best configuration as a preset "
                                                    "[RUNS_DIR/STUDY_ID-best.toml]."),
    runs_dir: Optional[Path] = RUNS_DIR,
    no_ui: bool = typer.Option(False, "--no-ui", help="Headless, as every study driver runs: a progress bar a trial "
                               "(on Ray, one for the study), a line as each trial ends."),
    json_out: bool = typer.Option(False, "--json", help="On stdout, a JSON line as each trial ends, then one for the "
                                  "study; nothing else."),
    tensorboard: Optional[Path] = TENSORBOARD,
    no_tensorboard: bool = NO_TENSORBOARD,
) -> None:
    """Search a space of hyperparameters with Optuna, locally or on Ray Tune: each trial a few seeded runs, its value their IQM; pruning, resume, the best as a preset."""
    from app.compare import CompareError, check_output_path
    from app.store import StoreError
    from app.sweeps.errors import SweepError
    from app.tuning.report import TrialPrinter
    from app.tuning.start import conclude, plan_study, resume_study, start_study, study_driver
    from ddpg.configuration.spaces import SpaceError

    if sum(x is not None for x in (space, resume_id, confirm_id)) != 1:
        fail("invalid study", ["give a SPACE to start a study, --resume STUDY_ID to continue one, or --confirm "
                               "STUDY_ID to confirm its best trial (one of them)"])
    tensorboard = tensorboard_option(tensorboard, no_tensorboard)
    root = runs_dir_option(runs_dir)
    if confirm_id is not None:
        given = _given(trials=trials, episodes=episodes, steps=steps, set=set_, metric=metric, pruner=pruner,
                       seed=seed, best_preset=best_preset)
        if given:
            fail("invalid study", [f"{', '.join(given)}: a confirmation trains on the study's budget and settings"])
        _confirm(root, confirm_id, seeds, against, make_backend_or_fail(backend.value, workers, population, address),
                 json_out=json_out, tensorboard=tensorboard)
        return
    if against:
        fail("invalid study", ["--against: only with --confirm STUDY_ID"])
    printer = TrialPrinter(resume_id, json_out=json_out, err=err)
    try:
        if best_preset is not None:
            check_output_path(best_preset, "--best-preset")
        if resume_id is not None:
            given = _given(seeds=seeds, episodes=episodes, steps=steps, set=set_, metric=metric, pruner=pruner,
                           seed=seed)
            if given:
                raise SweepError(f"{', '.join(given)}: a resumed study keeps its space, budget and settings")
            driver = study_driver(backend.value, workers, address, population)
            session = resume_study(root, resume_id, driver, more=trials, on_trial=printer, tensorboard=tensorboard)
        else:
            flags = _flag_overrides(None, None, None, None, None, episodes, steps, None)
            overrides = [o for o in [flags, *(parse_set(s) for s in set_)] if o]
            plan = plan_study(space, overrides, seeds=seeds, trials=trials, seed=seed,
                              metric=(metric or CompareMetric.final).value, pruner=(pruner or Pruner.median).value)
            for config in {c.model_dump_json(exclude={"description"}): c for c in plan.checked}.values():
                check_preflight(config)
            driver = study_driver(backend.value, workers, address, population)
            session = start_study(root, plan, driver, printer, tensorboard=tensorboard)
    except (SpaceError, SweepError, PresetError, CompareError) as exc:
        fail("invalid study", getattr(exc, "lines", [str(exc)]))
    except StoreError as exc:
        fail("cannot run the study", [str(exc)])
    if session.message:
        err.print(f"study {session.status}: {session.message}", markup=False)
    conclude(root, printer.study_id, best_preset=best_preset, json_out=json_out, out=Console(), err=err)
    if session.status == "failed" or any(t.state == "failed" for t in session.ended):
        raise typer.Exit(EXIT_FAILED)
    if session.status != "finished":
        raise typer.Exit(EXIT_INTERRUPTED)


def make_backend_or_fail(kind: str, workers: int | None, population: int, address: str | None = None):
    from app.sweeps.errors import SweepError
    from app.sweeps.start import make_backend

    try:
        return make_backend(kind, workers, address, population)
    except SweepError as exc:
        fail("invalid study", getattr(exc, "lines", [str(exc)]))


def _confirm(root: Path, study_id: str, seeds: int | None, against: list[str], backend, *, json_out: bool,
             tensorboard) -> None:
    """``tune --confirm``: the comparison on stdout (a table and a verdict a contender, or
    ``compare --json``'s lines and a ``confirmation`` line), exit 1 or 130 where runs failed or
    were stopped."""
    from app.compare import CompareError
    from app.compare_report import json_lines, render_table
    from app.store import StoreError
    from app.tuning.confirm import DEFAULT_SEEDS, plan_confirmation, verdicts
    from app.tuning.start import confirm_study

    def planned(store):
        confirmation = plan_confirmation(store, study_id, seeds or DEFAULT_SEEDS, against)
        for contender in confirmation.contenders:
            check_preflight(contender.config)
        return confirmation

    try:
        sweep_id, counts, comparison = confirm_study(root, planned, backend, tensorboard=tensorboard, err=err)
    except CompareError as exc:
        fail("invalid confirmation", exc.lines)
    except StoreError as exc:
        fail("cannot confirm the study", [str(exc)])
    if comparison is None:
        if counts.get("failed"):
            err.print(f"confirmation {sweep_id}: {counts['failed']} runs failed; see `ddpg-tui sweeps --watch "
                      f"{sweep_id}`", markup=False)
            raise typer.Exit(EXIT_FAILED)
        err.print(f"confirmation {sweep_id} stopped; `ddpg-tui tune --confirm {study_id}` (with the same "
                  "--seeds and --against) continues it", markup=False)
        raise typer.Exit(EXIT_INTERRUPTED)
    for note in comparison.notes:
        err.print(f"note: {note}", markup=False)
    found = verdicts(comparison)
    if json_out:
        for line in json_lines(comparison):
            typer.echo(line)
        typer.echo(json.dumps({"event": "confirmation", "study_id": study_id, "sweep_id": sweep_id,
                               "metric": comparison.metric, "verdicts": [v.record() for v in found]}))
        return
    console = Console()
    console.print(render_table(comparison))
    for verdict in found:
        console.print(verdict.line(), markup=False, highlight=False)


@app.command()
def studies(
    watch: Optional[str] = typer.Option(None, "--watch", metavar="STUDY_ID", autocompletion=complete_study_ids,
                                        help="Follow the study in the dashboard (without a terminal, or with --json: "
                                             "print its trials)."),
    runs_dir: Optional[Path] = RUNS_DIR,
    json_out: bool = JSON,
) -> None:
    """List the studies in the store (trials done, complete, pruned, failed, the best value), or watch one: its trials and the best value so far."""
    from app.tuning.listing import check_study, print_studies, print_study

    _list_or_watch(("study", "studies"), runs_dir, watch, json_out, print_studies, print_study, check_study)


@app.command(context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
             add_help_option=False)
def bench(ctx: typer.Context) -> None:
    """Benchmark steps/s against SB3 and a CleanRL-style loop; writes BENCHMARKS.md (`bench --help`)."""
    root = Path(__file__).resolve().parents[1]
    if not (root / "bench" / "harness.py").is_file():
        fail("ddpg-tui bench needs a source checkout", [
            "the benchmark harness is the repository's bench/ folder, which an installed package does not carry;",
            "clone the repository and run `make install`, then `.venv/bin/ddpg-tui bench` from there",
        ])
    sys.path.insert(0, str(root))
    from bench.harness import main as bench_main

    raise typer.Exit(bench_main(ctx.args, prog="ddpg-tui bench"))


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

    with _open_store(runs_dir) as store:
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


for _command in app.registered_commands:  # listed whole in `ddpg-tui --help`, not cut at 45 characters
    _command.short_help = inspect.getdoc(_command.callback).split("\n\n")[0]


def entry() -> None:
    app()


if __name__ == "__main__":
    entry()
