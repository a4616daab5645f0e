"""``tune`` and ``studies``: hyperparameter searches with Optuna or Ray Tune, and confirming their best."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console

from app.cli.completion import complete_study_ids
from app.cli.ids import full_id
from app.cli.configs import check_preflight, flag_overrides
from app.cli.exits import EXIT_FAILED, EXIT_INTERRUPTED, err, fail
from app.cli.options import (JSON, NO_TENSORBOARD, RAY_ADDRESS, RUNS_DIR, TENSORBOARD, CompareMetric, Pruner,
                             SweepBackend, choices, episodes_option, given_options, runs_dir_option, set_option,
                             steps_option, tensorboard_option)
from app.cli.root import app
from app.cli.watching import list_or_watch
from ddpg.configuration.presets import PresetError, parse_set, preset_names
from ddpg.configuration.spaces import space_names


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
    episodes: Optional[int] = episodes_option("every run"),
    steps: Optional[int] = steps_option("every run"),
    set_: list[str] = set_option("every run"),
    metric: Optional[CompareMetric] = typer.Option(None, "--metric", metavar=choices(CompareMetric),
                                                   help="A trial's value: the IQM over its seeds of the final or AUC "
                                                        "training return, of the last evaluation, of the final "
                                                        "distance, or of the final evaluation of the final or best "
                                                        "policy, as in compare [final]."),
    pruner: Optional[Pruner] = typer.Option(None, "--pruner", metavar=choices(Pruner),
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
    address: Optional[str] = RAY_ADDRESS,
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
    resume_id, confirm_id = (named and full_id(runs_dir, "study", named) for named in (resume_id, confirm_id))
    if confirm_id is not None:
        given = given_options(trials=trials, episodes=episodes, steps=steps, set=set_, metric=metric, pruner=pruner,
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
            given = given_options(seeds=seeds, episodes=episodes, steps=steps, set=set_, metric=metric, pruner=pruner,
                           seed=seed)
            if given:
                raise SweepError(f"{', '.join(given)}: a resumed study keeps its space, budget and settings")
            driver = study_driver(backend.value, workers, address, population)
            session = resume_study(root, resume_id, driver, more=trials, on_trial=printer, tensorboard=tensorboard)
        else:
            flags = flag_overrides(episodes=episodes, steps=steps)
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

    watch = watch and full_id(runs_dir, "study", watch)
    list_or_watch(("study", "studies"), runs_dir, watch, json_out, print_studies, print_study, check_study)
