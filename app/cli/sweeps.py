"""``compare``, ``sweep`` and ``sweeps``: grids of configurations x seeds, and their verdicts."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console

from app.cli.completion import complete_compare_targets, complete_sweep_ids
from app.cli.ids import full_id, full_target
from app.cli.configs import check_preflight, flag_overrides
from app.cli.exits import EXIT_FAILED, EXIT_INTERRUPTED, err, fail
from app.cli.options import (JSON, NO_TENSORBOARD, RAY_ADDRESS, RUNS_DIR, TENSORBOARD, CompareMetric, HolmFamily,
                             PrimaryTest, SweepBackend, choices, episodes_option, given_options, open_store, runs_dir_option,
                             set_option, steps_option, tensorboard_option)
from app.cli.root import app
from app.cli.watching import list_or_watch
from ddpg.configuration.grids import grid_names
from ddpg.configuration.presets import PresetError, parse_set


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
                                                        "(the run's last noise-free evaluation), distance (the body's "
                                                        "x progress over the last 10 episodes), or final-eval and "
                                                        "best-eval (the final evaluation of the final or the best "
                                                        "policy, on fresh env seeds) [the grid's, else final]."),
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
    from app.compare import (CompareError, check_outputs, compare_groups, declared_analysis, resolve_options,
                             resolve_targets)
    from app.compare_report import json_lines, render_table, write_outputs

    targets = [full_target(runs_dir, t) for t in targets]
    with open_store(runs_dir) as store:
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
    episodes: Optional[int] = episodes_option("every trial"),
    steps: Optional[int] = steps_option("every trial"),
    set_: list[str] = set_option("every trial"),
    backend: SweepBackend = typer.Option(SweepBackend.local, "--backend", metavar=choices(SweepBackend),
                                         help="local: a process pool; ray: Ray Tune."),
    workers: Optional[int] = typer.Option(None, "--workers", metavar="N", help="Processes at once [one per core]."),
    population: int = typer.Option(1, "--population", min=1, max=256, metavar="K",
                                   help="Train up to K fresh trials of one env, network shape and steps budget "
                                        "per process, as one population with batched networks (local backend)."),
    address: Optional[str] = RAY_ADDRESS,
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
    resume_id = resume_id and full_id(runs_dir, "sweep", resume_id)
    tensorboard = tensorboard_option(tensorboard, no_tensorboard)
    try:
        if resume_id is not None:
            given = given_options(seeds=seeds, seed_start=seed_start, episodes=episodes, steps=steps, set=set_)
            if given:
                raise SweepError(f"{', '.join(given)}: a resumed sweep keeps its trials' configs")
            runner = make_backend(backend.value, workers, address, population)
            counts = resume_sweep(runs_dir_option(runs_dir), resume_id, runner, json_out=json_out,
                                  tensorboard=tensorboard)
        else:
            flags = flag_overrides(episodes=episodes, steps=steps)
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

    watch = watch and full_id(runs_dir, "sweep", watch)
    list_or_watch(("sweep", "sweeps"), runs_dir, watch, json_out, print_sweeps, print_sweep, check_sweep)


